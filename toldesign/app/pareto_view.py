"""The cost trade-off curve for the command line: its table (`text`) and figure (`draw`)."""

from pathlib import Path

import numpy as np

from ..synthesis.pareto import ParetoCurve
from ..units import Written
from . import style
from .report import quantity, table, where

__all__ = ["draw", "size_unit", "text", "title"]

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


def size_unit(curve: ParetoCurve) -> Written:
    """The unit the swept size is drawn in: as the envelope's largest limit was written,
    else mm or mrad."""
    e = curve.problem.envelopes[curve.envelope]
    kind = "length" if curve.unit == "m" else "angle"
    if e.written is not None:
        written = e.written[int(np.argmax([w.si for w in e.written]))]
        if not written.bare:
            return written
    return style.TOLERANCE[kind]


def title(curve: ParetoCurve) -> str:
    """The trade-off figure's title."""
    p = curve.problem
    return (f"{p.title}: minimum total cost against the size of envelope [{curve.envelope}] "
            f"{p.envelopes[curve.envelope].label}, {curve.semantics} semantics")


def draw(curve: ParetoCurve, out: Path, log: bool = False) -> None:
    """Total cost against the size, each point marked by the envelope most utilised there
    (hollow where it is not at its limit: a process bound binds instead); infeasible sizes
    as crosses along the bottom of the axes. Log axes with `log` (sizes spaced
    geometrically), or where the values span more than two decades."""
    style.check_target(out)
    from matplotlib.transforms import blended_transform_factory

    p = curve.problem
    unit = size_unit(curve)
    optimal = [q for q in curve.points if q.status == "optimal"]
    fig, ax = style.figure(7.0, 5.0)
    sizes = [unit.number(q.size) for q in optimal]
    costs = [q.total_cost for q in optimal]
    if optimal:
        ax.plot(sizes, costs, "-", color="0.5", lw=1.2)
    for k, e in enumerate(sorted({q.active.envelope for q in optimal})):
        color = style.PALETTE[k % len(style.PALETTE)]
        for binding, fill in ((True, None), (False, "none")):
            chosen = [q for q in optimal
                      if q.active.envelope == e and (e in q.binding) == binding]
            if chosen:
                ax.plot([unit.number(q.size) for q in chosen], [q.total_cost for q in chosen],
                        "o", color=color, mfc=fill, ms=6,
                        label=f"most utilised: [{e}] {p.envelopes[e].label}"
                              + ("" if binding else " (below 1)"))
    failed = [unit.number(q.size) for q in curve.points if q.status != "optimal"]
    if failed:  # on the bottom of the axes, whatever its scale
        ax.plot(failed, np.zeros(len(failed)), "x", color="k", ms=7, clip_on=False,
                transform=blended_transform_factory(ax.transData, ax.transAxes),
                label="infeasible or failed")
    everywhere = sizes + failed
    if style.logarithmic(everywhere, log):
        style.log_scale(ax, "x", everywhere)
    if style.logarithmic(costs, log):
        style.log_scale(ax, "y", costs)
    style.labels(ax, style.label(f"size of envelope [{curve.envelope}]", unit),
                 style.label("minimum total cost", p.allocation.cost_unit))
    style.title(fig, title(curve))
    ax.grid(alpha=0.3, which="both")
    style.legend(fig)
    style.save(fig, out)
