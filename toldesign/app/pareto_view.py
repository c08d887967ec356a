"""The cost trade-off curve for the command line: its table (`text`) and figure (`draw`)."""

from pathlib import Path

import numpy as np

from ..synthesis.pareto import ParetoCurve
from . import plot
from .report import quantity, table, where

__all__ = ["draw", "text"]

SHOWN = {"m": ("mm", 1e3), "rad": ("mrad", 1e3)}


def text(curve: ParetoCurve) -> str:
    """One row per size: total cost, the curve's slope, each group's tolerance, the most
    utilised envelope (row, where) and every envelope that binds; infeasible steps say why."""
    p = curve.problem
    setup = p.allocation
    unit, factor = SHOWN[curve.unit]
    swept = p.envelopes[curve.envelope]
    lines = [f"{p.title}\ncost trade-off of envelope [{curve.envelope}] {swept.label}, "
             f"its size (largest limit) swept; min-cost allocation, {curve.semantics} "
             f"semantics, {p.size:,} configurations; {len(curve.points)} sizes, "
             f"{curve.compilations} program{'s' if curve.compilations > 1 else ''} compiled"]
    group_units = [p.robot.joints[m[0]].unit for m in setup.groups.members]
    rows = []
    for point in curve.points:
        size = f"{point.size * factor:.6g} {unit}"
        if point.status != "optimal":
            rows.append([size, point.status, "", *[""] * len(group_units), point.message, "",
                         ""])
            continue
        active = point.active
        rows.append([size, f"{point.total_cost:.6g}", f"{point.slope / factor:.6g}",
                     *[quantity(v, u) for v, u in zip(point.group_tolerances, group_units,
                                                      strict=True)],
                     f"[{active.envelope}] {active.row or 'norm'} "
                     f"{where(p, active.configuration)}",
                     ", ".join(str(i) for i in point.binding) or "none", point.solver])
    lines.append(table(["size", "total cost", f"d cost / d size (per {unit})",
                        *setup.groups.names, "most utilised", "binding", "solver"], rows))
    lines.append("binding: the envelopes at utilisation 1 (within 1e-6); the slope is the "
                 "swept envelope's dual, the saving per unit of size at that point")
    return "\n".join(lines)


def draw(curve: ParetoCurve, out: Path) -> None:
    """Total cost against the size, each point marked by the envelope most utilised there
    (hollow where it is not at its limit: a process bound binds instead); infeasible sizes
    as crosses on the axis."""
    plot.check_target(out)
    import matplotlib.pyplot as plt  # check_target has made sure of it (Agg backend)

    p = curve.problem
    unit, factor = SHOWN[curve.unit]
    optimal = [q for q in curve.points if q.status == "optimal"]
    fig, ax = plt.subplots(figsize=(7, 5))
    if optimal:
        ax.plot([q.size * factor for q in optimal], [q.total_cost for q in optimal], "-",
                color="0.5", lw=1.2)
    for e in sorted({q.active.envelope for q in optimal}):
        for binding, fill in ((True, None), (False, "none")):
            chosen = [q for q in optimal
                      if q.active.envelope == e and (e in q.binding) == binding]
            if chosen:
                ax.plot([q.size * factor for q in chosen], [q.total_cost for q in chosen],
                        "o", color=f"C{e}", mfc=fill, ms=6,
                        label=f"[{e}] {p.envelopes[e].label}"
                              + ("" if binding else " (most utilised, below 1)"))
    failed = [q.size * factor for q in curve.points if q.status != "optimal"]
    if failed:
        ax.plot(failed, np.zeros(len(failed)), "x", color="k", ms=7, clip_on=False,
                label="infeasible or failed")
    ax.set_xlabel(f"size of envelope [{curve.envelope}] ({unit})", parse_math=False)
    ax.set_ylabel("minimum total cost")
    ax.set_title(f"{p.title}\ncost trade-off, {curve.semantics}", fontsize=10,
                 parse_math=False)  # a title is user text: a $ in it is no maths
    ax.grid(alpha=0.3)
    plot.legend(ax, fontsize=8)
    fig.tight_layout()
    plot.save(fig, out)
