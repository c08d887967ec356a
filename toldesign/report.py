"""Human-readable numbers and tables for the CLI: lengths in mm, angles in mrad."""

import math
from collections.abc import Sequence


def length(value: float) -> str:
    return f"{value * 1e3:.6g} mm"


def angle(value: float) -> str:
    return f"{value * 1e3:.6g} mrad"


def quantity(value: float, unit: str) -> str:
    """A joint quantity in SI `unit` ("m" or "rad"), shown in mm or mrad."""
    return length(value) if unit == "m" else angle(value)


def limit(value: float, unit: str) -> str:
    """A joint limit: metres for prismatic joints, degrees for revolute ones."""
    return f"{value:.6g} m" if unit == "m" else f"{value * 180 / math.pi:.6g} deg"


def table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    cells = [[str(h) for h in headers]] + [[str(c) for c in row] for row in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(headers))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
             for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def reproduction(table_one, table_two, overrun_samples: int) -> str:
    """Tables I and II beside the paper's printed values, with what the overrun means."""
    one = table(
        ("k = k1/k2", "dq_P paper", "paper reading", "worst case", "dq_R paper",
         "paper reading", "worst case", "paper overrun"),
        [(f"{r.k:g}", *(f"{v * 1e3:.5f}" for v in (r.paper[0], r.paper_reading[0],
                                                   r.worst_case[0])),
          *(f"{v * 1e3:.5f}" for v in (r.paper[1], r.paper_reading[1], r.worst_case[1])),
          f"{r.paper_overrun:.3f}") for r in table_one])
    two = table(
        ("alpha_e (mrad)", "dq_R paper", "paper reading", "worst case"),
        [(f"{r.alpha_e * 1e3:.4f}", *(f"{v * 1e3:.4f}" for v in
                                     (r.paper, r.paper_reading, r.worst_case))) for r in table_two])
    worst = max(table_one, key=lambda r: r.paper_overrun)
    return "\n".join([
        "Benhabib, Fenton & Goldenberg (1987), reproduced on 500 random configurations "
        "(seed 1987)",
        "",
        "Table I: joint tolerances for a pseudocube c = 1.0 mm in the tool frame "
        "(dq_P in mm, dq_R in mrad)",
        one,
        "",
        f"paper overrun: the largest utilisation (error / allowed) that the paper's printed "
        f"tolerances reach when the joint errors take their worst signs, over "
        f"{overrun_samples:,} fresh random configurations. At k = {worst.k:g} it is "
        f"{worst.paper_overrun:.3f}: the tool point leaves the 1.0 mm cube by up to "
        f"{(worst.paper_overrun - 1) * 100:.0f} %. The paper's eq. (17) adds the joint errors "
        "with their signs, which is not a bound; the worst-case column is.",
        "",
        "Table II: revolute tolerances for a pseudocone alpha_e on the approach vector z_t "
        "(mrad)",
        two,
    ])


def optimal(problem, result, semantics: str) -> str:
    """A min-cost or max-volume allocation: tolerances, costs, and what limits them."""
    setup = problem.allocation
    lines = [problem.title, f"{result.objective} allocation, {semantics} semantics, "
                            f"{len(problem.configurations)} configurations"]
    rows = []
    grouped = any(len(m) > 1 for m in setup.groups.members)
    for g, (name, joints) in enumerate(zip(setup.groups.names, setup.groups.members,
                                           strict=True)):
        unit = problem.robot.joints[joints[0]].unit
        row = [name, ", ".join(problem.robot.joint_names[j] for j in joints),
               quantity(result.group_tolerances[g], unit)]
        if setup.costs is not None:
            row += [setup.costs[g].model, f"{result.joint_costs[joints[0]]:.6g}"]
            if grouped:
                row.append(f"{result.joint_costs[list(joints)].sum():.6g}")
        row.append(result.at_bound.get(name, ""))
        rows.append(row)
    headers = ["group", "joints", "tolerance"]
    if setup.costs is not None:
        headers += ["cost model", "cost per joint"] + (["group cost"] if grouped else [])
    lines.append(table(headers + ["process limit"], rows))
    if result.total_cost is not None:
        lines.append(f"total cost: {result.total_cost:.6g}")
    lines.append("")
    envelope_rows = []
    for e in result.envelopes:
        where = f"{e.where.row or 'norm'} at sample {e.where.configuration}"
        envelope_rows.append([f"[{e.envelope}] {problem.envelopes[e.envelope].label}",
                              f"{e.utilisation:.4f}", where,
                              "active" if e.utilisation >= 1 - 1e-6 else "slack"]
                             + ([f"{e.saving_per_percent:.4g}"] if setup.costs else []))
    lines.append(table(["envelope", "utilisation", "worst at", ""]
                       + (["saving if loosened 1 %"] if setup.costs else []), envelope_rows))
    return "\n".join(lines)
