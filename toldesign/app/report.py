"""Human-readable numbers and tables for the CLI: lengths in mm, angles in mrad.

One function per result: `problem`, `analysis`, `solution`, `validation`, `domain`,
`reproduction`; each takes the result object (whose `to_dict()` is the JSON form).
"""

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

from .printable import printable

if TYPE_CHECKING:  # annotations only: `toldesign list` prints a table without numpy
    from ..analysis.direct import Analysis
    from ..analysis.validate import Validation
    from ..model.problem import Problem
    from .reproduce import Reproduction

__all__ = ["analysis", "angle", "domain", "fixed", "length", "limit", "percent", "problem",
           "quantity", "reproduction", "solution", "table", "validation"]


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
    """Columns aligned under a rule of dashes; each cell on one line, its control characters
    escaped (`printable`), so that a name from the file cannot break the layout."""
    cells = [[printable(str(h)) for h in headers]] + [[printable(str(c)) for c in row]
                                                       for row in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(headers))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
             for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def problem(p: "Problem") -> str:
    """The robot, its joints, the workspace, envelopes and allocation (`toldesign show`)."""
    lines = [f"{p.title}\n  robot: {p.robot.name}  ({p.robot.source or 'no source given'})",
             f"  chain: {p.robot.ets}\n",
             table(("joint", "type", "lower", "upper"),
                   [(j.name, f"geometric {j.quantity}", "-", "-") if j.geometric else
                    (j.name, j.type, limit(j.lower, j.unit), limit(j.upper, j.unit))
                    for j in p.robot.joints])]
    w = p.workspace
    if p.task is not None:
        from . import task_text

        lines.append("\n" + task_text.workspace(p) + "\nenvelopes:")
    else:
        where = (f"{len(w.configurations)} listed configurations" if w.configurations
                 is not None else f"{p.size:,} {w.method} samples, seed {w.seed}")
        lines.append(f"\nworkspace: {where}\nenvelopes:")
    lines += [f"  [{i}] {e.label}" for i, e in enumerate(p.envelopes)]
    a = p.allocation
    groups = "; ".join(f"{name} = {', '.join(p.robot.joint_names[j] for j in joints)}"
                       for name, joints in zip(a.groups.names, a.groups.members, strict=True))
    lines.append(f"allocation: {a.objective}, {a.semantics} semantics; groups: {groups}")
    if a.ratios:
        lines.append(f"  ratios k1/k2: {', '.join(f'{r:g}' for r in a.ratios)}")
    return "\n".join(lines)


def _tolerance_line(p: "Problem", t) -> str:
    return "tolerances: " + ", ".join(f"{j.name} = {quantity(v, j.unit)}"
                                      for j, v in zip(p.robot.joints, t, strict=True))


def analysis(a: "Analysis") -> str:
    """Each envelope's worst error, its limit and utilisation, pass or FAIL, and where; for a
    robot with geometric contributors, also how much of that error comes from the joints
    and how much from the geometry (so that the table of a robot without them is as it was)."""
    p = a.problem
    split = any(j.geometric for j in p.robot.joints)
    rows = []
    for r in a.envelopes:
        show_value = length if r.envelope.rows[0] < 3 else angle
        row = [r.index, r.envelope.label, r.row or "norm", show_value(r.error),
               show_value(r.allowed), fixed(r.utilisation), "pass" if r.passed else "FAIL",
               r.configuration_index]
        if split:
            row += [percent(r.contributions.joints), percent(r.contributions.geometry)]
        rows.append(row)
    headers = ["#", "envelope", "component", "worst error", "allowed", "utilisation", "",
               "at sample"] + (["from joints", "from geometry"] if split else [])
    lines = [f"{p.title}: direct analysis, {a.semantics} semantics, {p.size:,} {p.size_unit}",
             _tolerance_line(p, a.tolerances), table(headers, rows)]
    from . import task_text

    for r in a.envelopes:  # a task workspace: where on the cell each worst lies
        place = task_text.located(p, r.configuration_index)
        if place:
            lines.append(f"[{r.index}] worst at sample {r.configuration_index}: {place}")
    return "\n".join(lines)


def fixed(value: float, digits: int = 4) -> str:
    """A utilisation or ratio with `digits` decimals, in scientific notation past 1e6 (a
    1e200 m tool must not print 200 digits): 0.9956 -> "0.9956", 1e200 -> "1.0000e+200"."""
    return f"{value:.{digits}f}" if not abs(value) >= 1e6 else f"{value:.{digits}e}"


def percent(share: float) -> str:
    """A share as a percentage, one decimal: 0.4567 -> "45.7 %"."""
    return f"{share * 100:.1f} %"


def validation(v: "Validation") -> str:
    """Each envelope's nonlinear and linearised worst utilisation, and the joint error."""
    p, t = v.problem, v.tolerances
    extra = f", {v.uniform_samples} uniform samples each" if v.uniform_samples else ""
    first = v.envelopes[0]
    vertices = (f"{first.vertices} sign vertices" if first.every_vertex else
                f"{first.vertices} first-order worst sign vertices")
    rows = []
    for r in v.envelopes:
        signs = "".join("0" if x == 0 else "+" if x > 0 else "-" for x in r.dq)
        ratio = "-" if math.isnan(r.ratio) else fixed(r.ratio, 6)  # no error, or unresolved
        rows.append((r.index, r.envelope.label, fixed(r.nonlinear), fixed(r.linear),
                     ratio, "pass" if r.passed else "FAIL",
                     r.configuration_index, signs if r.at_vertex else "uniform sample"))
    return "\n".join([
        f"{p.title}: nonlinear validation, {len(p.configurations):,} configurations x "
        f"{vertices}{extra}",
        _tolerance_line(p, t),
        table(("#", "envelope", "nonlinear", "linearised", "ratio", "", "at sample",
               "worst dq"), rows)])


def domain(d) -> str:
    """The boundary's pieces, counter-clockwise from the x axis, each with what limits it."""
    p, solver, result = d.problem, d.allocator, d.domain
    ux, uy = (p.robot.joints[m[0]].unit for m in solver.groups.members)
    lines = [f"{p.title}\nfeasible domain of {d.x} and {d.y}, {solver.semantics} semantics, "
             f"{len(p.configurations)} configurations; boundary counter-clockwise from the "
             f"{d.x} axis"]
    rows = [(k, quantity(c.start[0], ux), quantity(c.start[1], uy), quantity(c.end[0], ux),
             quantity(c.end[1], uy), c.kind, f"[{c.envelope}] {c.row or 'norm'}",
             c.configuration) for k, c in enumerate(result.pieces)]
    lines.append(table(("#", f"from {d.x}", f"from {d.y}", f"to {d.x}", f"to {d.y}", "piece",
                        "envelope", "at sample"), rows))
    if result.outer is not None:
        lines.append(f"held tolerances make the Euclidean pieces affine: the boundary is "
                     f"bracketed between an inner and an outer polygon of "
                     f"{len(result.vertices)} vertices, within a relative gap of "
                     f"{result.gap:.2g}")
    return "\n".join(lines)


def reproduction(r: "Reproduction") -> str:
    """Tables I and II beside the paper's printed values, with what the overrun means."""
    table_one, table_two, overrun_samples = r.table_one, r.table_two, r.overrun_samples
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


def solution(solution) -> str:
    """A solved [allocation]: its table, and what certification, streaming and the
    statistical yield add."""
    problem = solution.problem
    setup = problem.allocation
    lines = [problem.title, f"{setup.objective} allocation, {solution.semantics} semantics, "
                            f"{problem.size:,} {problem.size_unit}"]
    if setup.objective == "ray":
        lines.append(rays(problem, solution))
    elif setup.catalogues is not None:  # a choice of discrete options
        from .catalogue_report import catalogue

        lines.append(catalogue(problem, solution))
    else:
        lines.append(optimal(problem, solution.results[0],
                             solution.certified[0].sampled if solution.certified else None))
        if solution.certified:
            c = solution.certified[0]
            lines.append(_certified_sentence(c, problem))
    if solution.scale:
        first, passes = solution.scale[0], [s.rounds for s in solution.scale]
        if first.method == "one-pass":
            which = "the ray" if len(solution.scale) == 1 else f"all {len(solution.scale)} rays"
            lines.append(f"streamed {first.configurations:,} {first.unit} in chunks, one "
                         f"pass for {which}: each scale exact at every configuration; the "
                         f"programs held the {first.candidates:,} that set the scales or came "
                         "first")
        else:
            lines.append(f"streamed {first.configurations:,} {first.unit} in chunks: "
                         f"{first.candidates:,} candidates after one screening pass; every "
                         f"configuration verified at each answer ({min(passes)} to "
                         f"{max(passes)} verification passes)")
    for k, proved in enumerate(solution.proved or []):
        lines.append(_proved_sentence(problem, solution, k, proved))
    yields = solution.yields or []
    for k, y in enumerate(yields):
        where = f" (k1/k2 = {solution.results[k].ratio:g})" if len(yields) > 1 else ""
        lines.append(yield_sentence(y, problem.envelopes) + where)
    return "\n".join(lines)


def rays(problem, solution) -> str:
    """One row per ratio: the group tolerances and the envelope, row and sample limiting them;
    with certification, the sampled answer beside the certified one."""
    groups = problem.allocation.groups
    units = ["mm" if problem.robot.joints[m[0]].unit == "m" else "mrad" for m in groups.members]
    ratios = problem.allocation.ratios is not None
    headers = (["k1/k2"] if ratios else []) + [f"{n} ({u})" for n, u in zip(groups.names, units,
                                                                           strict=True)]
    if solution.certified:
        headers = (headers[:1] if ratios else []) + [
            f"{h} {kind}" for h in headers[1 if ratios else 0:] for kind in ("sampled",
                                                                             "certified")]
        headers += ["sampled tolerances' worst in the "
                    + ("box" if problem.task is None else problem.workspace.kind)]
    rows = []
    for k, r in enumerate(solution.results):
        row = [f"{r.ratio:g}"] if r.ratio is not None else []
        if solution.certified:
            c = solution.certified[k]
            for sampled, certified in zip(c.sampled.group_tolerances, r.group_tolerances,
                                          strict=True):
                row += [f"{sampled * 1e3:.6g}", f"{certified * 1e3:.6g}"]
            row.append(fixed(max(f.utilisation for f in c.sampled_overrun), 6))
        else:
            row += [f"{v * 1e3:.6g}" for v in r.group_tolerances]
        a = r.active
        rows.append(row + [f"[{a.envelope}] {a.row or 'norm'} "
                           f"{where(problem, a.configuration)}"])
    text = table(headers + ["limited by"], rows)
    if solution.certified:
        added = sum(len(c.added) for c in solution.certified)
        space = _searched(problem)
        short = space.split()[-1]  # "box", "cell", "path", ...
        text += (f"\ncertified: no configuration found in the {space} overruns the certified "
                 f"tolerances by more than 1e-6 ({added} {short} configurations added to the "
                 f"samples). \"worst in the {short}\" is how far the sampled answer overruns "
                 "between the samples.")
    from . import task_text

    for r in solution.results:  # a task workspace: where the limit lies
        place = task_text.located(problem, r.active.configuration)
        if place:
            ratio = f" (k1/k2 = {r.ratio:g})" if r.ratio is not None else ""
            text += f"\nlimited at sample {r.active.configuration}{ratio}: {place}"
    return text


def _searched(problem) -> str:
    """What certification searched: the joint box, or a task workspace's kind."""
    return "joint box" if problem.task is None else problem.workspace.kind


def _certified_sentence(c, problem=None) -> str:
    worst = max(f.utilisation for f in c.sampled_overrun)
    space = "joint box" if problem is None else _searched(problem)
    return (f"certified: {len(c.added)} configurations from the {space} added to the samples; "
            f"the sampled answer reached utilisation {fixed(worst, 6)} between the samples"
            + (f" (total cost {c.sampled.total_cost:.6g} sampled, {c.certified.total_cost:.6g}"
               " certified)" if c.sampled.total_cost is not None else ""))


def _proved_sentence(problem, solution, k, proved) -> str:
    """The price of the proof: sampled -> certified -> proved cost, or tolerances."""
    c = solution.certified[k]
    uppers = ", ".join(f"[{e.index}] {e.upper:.6f}" for e in proved.proof.envelopes)
    shrunk = ", ".join(f"{(1 - f) * 100:.2f} %" for f in proved.shrink)
    if proved.total_cost is not None:
        price = (f"total cost {c.sampled.total_cost:.6g} sampled -> "
                 f"{c.certified.total_cost:.6g} certified -> {proved.total_cost:.6g} proved "
                 f"({(proved.total_cost / c.certified.total_cost - 1) * 100:+.2f} %)")
    else:
        price = "tolerances " + "; ".join(
            f"{j.name} {quantity(a, j.unit)} -> {quantity(b, j.unit)} -> {quantity(x, j.unit)}"
            for j, a, b, x in zip(problem.robot.joints, c.sampled.tolerances,
                                  c.certified.tolerances, proved.tolerances, strict=True)
            if b > 0)
        price = "sampled -> certified -> proved " + price
    return (f"proved ({proved.rounds} round{'s' if proved.rounds > 1 else ''}, envelopes "
            f"shrunk by {shrunk}): every envelope at most 1 over the whole joint box and "
            f"error box (upper bounds {uppers}); {price}")


def yield_sentence(y, envelopes) -> str:
    w, a = y.workspace, y.worst
    guarantees = []
    if any(not e.euclidean for e in envelopes):
        guarantees.append(f"each per-component limit holds with probability >= "
                          f"{y.predicted_component:.4%} (normal errors)")
    if any(e.euclidean for e in envelopes):
        guarantees.append(f"each Euclidean limit with >= {y.predicted_euclidean:.2%} "
                          "(Markov's bound)")
    return (f"yield, {y.statistical}: at every configuration {' and '.join(guarantees)}; "
            f"Monte Carlo, all envelopes at once: {w.fraction:.4%} [{w.low:.4%}, "
            f"{w.high:.4%}] over the workspace, {a.fraction:.4%} [{a.low:.4%}, {a.high:.4%}] "
            f"at the worst sample ({a.draws:,} draws each, 95 % intervals)")


def where(problem, configuration: int) -> str:
    """"at sample m", or "at box configuration k" for one that certification added (a
    task workspace's: "at cell configuration k")."""
    if problem.task is not None and problem.task.streamed:  # numbered chunk by chunk
        return f"at configuration {configuration}"
    if configuration < problem.size:
        return f"at sample {configuration}"
    space = "box" if problem.task is None else problem.workspace.kind
    return f"at {space} configuration {configuration - problem.size}"


def optimal(problem, result, sampled=None) -> str:
    """A min-cost or max-volume allocation: tolerances, costs, and what limits them; with
    `sampled` (certification), the sampled answer's tolerances beside."""
    setup = problem.allocation
    lines = []
    rows = []
    grouped = any(len(m) > 1 for m in setup.groups.members)
    for g, (name, joints) in enumerate(zip(setup.groups.names, setup.groups.members,
                                           strict=True)):
        unit = problem.robot.joints[joints[0]].unit
        row = [name, ", ".join(problem.robot.joint_names[j] for j in joints),
               quantity(result.group_tolerances[g], unit)]
        if sampled is not None:
            row.insert(2, quantity(sampled.group_tolerances[g], unit))
        if setup.costs is not None:
            row += [setup.costs[g].name, f"{result.joint_costs[joints[0]]:.6g}"]
            if grouped:
                row.append(f"{result.joint_costs[list(joints)].sum():.6g}")
        row.append(result.at_bound.get(name, ""))
        rows.append(row)
    headers = ["group", "joints", "tolerance"]
    if sampled is not None:
        headers = ["group", "joints", "sampled", "certified"]
    if setup.costs is not None:
        headers += ["cost model", "cost per joint"] + (["group cost"] if grouped else [])
    lines.append(table(headers + ["process limit"], rows))
    if result.total_cost is not None:
        lines.append(f"total cost: {result.total_cost:.6g}")
    lines.append("")
    envelope_rows = []
    for e in result.envelopes:
        at = f"{e.where.row or 'norm'} {where(problem, e.where.configuration)}"
        envelope_rows.append([f"[{e.envelope}] {problem.envelopes[e.envelope].label}",
                              fixed(e.utilisation), at,
                              "active" if e.utilisation >= 1 - 1e-6 else "slack"]
                             + ([f"{e.saving_per_percent:.4g}"] if setup.costs else []))
    lines.append(table(["envelope", "utilisation", "worst at", ""]
                       + (["first-order saving if loosened 1 %"] if setup.costs else []),
                       envelope_rows))
    c = result.certificate
    lines.append(f"optimum certified ({c.solver}): at every row, utilisation - 1 = "
                 f"{c.feasibility:.1e}; KKT stationarity {c.stationarity:.1e}, "
                 f"complementarity {c.complementarity:.1e} (each <= {c.to_dict()['tolerance']:g}); "
                 f"{c.active_pieces} active piece{'' if c.active_pieces == 1 else 's'}")
    return "\n".join(lines)
