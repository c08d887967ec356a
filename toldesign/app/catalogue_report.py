"""The CLI's table of a catalogue min-cost solve: the option each group takes, its tolerance
and price, the total beside the relaxation's bound, and the chosen tolerances' own check."""

from .report import fixed, quantity, table, where

__all__ = ["catalogue"]


def catalogue(problem, solution) -> str:
    """One row per group (its option, or its cost model), the total and the bound, how the
    optimum was proven, and each envelope's utilisation at the chosen tolerances."""
    setup, result = problem.allocation, solution.results[0]
    info = result.to_dict(problem.robot.joint_names, problem.envelopes)["catalogue"]
    rows = []
    for g, (name, joints) in enumerate(zip(setup.groups.names, setup.groups.members,
                                           strict=True)):
        unit = problem.robot.joints[joints[0]].unit
        choice = result.choices.get(name)
        per_joint = result.joint_costs[joints[0]]
        rows.append([name, ", ".join(problem.robot.joint_names[j] for j in joints),
                     choice.name if choice else f"{setup.costs[g].name} model",
                     quantity(result.group_tolerances[g], unit), f"{per_joint:.6g}",
                     f"{result.joint_costs[list(joints)].sum():.6g}",
                     result.at_bound.get(name, "")])
    lines = [table(["group", "joints", "choice", "tolerance", "price per joint", "group cost",
                    "process limit"], rows)]
    total = result.total_cost
    bound = result.relaxation_cost
    lines.append(f"total cost: {total:.6g}")
    if bound is None:
        lines.append("relaxation bound: its convex program failed; the optimum stands")
    else:
        lines.append(f"relaxation bound: {bound:.6g} (each catalogue group free between its "
                     f"options at their convex hull's price; no choice costs less): "
                     + ("the discrete optimum meets it (to the solver's 1e-7)"
                        if abs(total / bound - 1) < 1e-7 else
                        f"the discrete optimum is {(total / bound - 1) * 100:.2f} % above it"))
    sizes = " x ".join(str(len(c.options)) for c in setup.catalogues if c is not None)
    if info["method"] == "milp":
        how = ("mixed-integer linear program (HiGHS, zero gaps): per-component envelopes only, "
               f"linear in the choice; its rows grown to {info['working_set']:,} of the "
               f"{problem.size:,} configurations, every other one checked to hold")
    else:
        how = (f"exhaustive search with monotone pruning: {info['checks']} feasibility checks"
               + (f", {info['subproblems']} continuous programs" if info["subproblems"] else ""))
    lines.append(f"exact over {sizes} = {info['combinations']:,} combinations, by {how}")
    lines.append("")
    lines.append(table(["envelope", "utilisation", "worst at"],
                       [[f"[{e.envelope}] {problem.envelopes[e.envelope].label}",
                         fixed(e.utilisation),
                         f"{e.where.row or 'norm'} {where(problem, e.where.configuration)}"]
                        for e in result.envelopes]))
    verdict = "<= 1 at every sample: pass" if info["passed"] else "above 1: FAIL"
    lines.append(f"check: the chosen tolerances analysed directly reach utilisation "
                 f"{fixed(result.utilisation, 6)}, {verdict}")
    if result.certificate is not None:
        c = result.certificate
        lines.append(f"continuous groups certified ({c.solver}): KKT stationarity "
                     f"{c.stationarity:.1e}, complementarity {c.complementarity:.1e}")
    if solution.certified:
        c = solution.certified[0]
        worst = max(f.utilisation for f in c.sampled_overrun)
        lines.append(f"certified: {len(c.added)} configurations from the joint box added to "
                     f"the samples; the sampled choice reached utilisation {fixed(worst, 6)} "
                     f"between the samples (total cost {c.sampled.total_cost:.6g} sampled, "
                     f"{c.certified.total_cost:.6g} certified)")
    return "\n".join(lines)
