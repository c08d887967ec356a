"""The utilisation map for the command line: its summary (`text`) and heat map (`draw`)."""

import math
from pathlib import Path

import numpy as np

from ..analysis.direct import PASS_SLACK
from ..analysis.utilisation_map import UtilisationMap
from ..units import Written, unit_of
from . import style
from .report import fixed, table

__all__ = ["axis_unit", "draw", "layers", "text", "title"]


def coordinate(value: float, unit: str) -> str:
    """A joint coordinate: degrees for revolute joints, mm for prismatic ones (rounded to
    1e-9 of those, so that a grid point at 0 reads 0, not 2.5e-14)."""
    if unit == "m":
        return f"{round(value * 1e3, 9) + 0.0:.6g} mm"
    return f"{round(value * 180 / math.pi, 9) + 0.0:.6g} deg"


def _unit(m: UtilisationMap, name: str) -> str:
    if m.units is not None:  # a cell's task coordinates
        return m.units[name]
    robot = m.problem.robot
    return robot.joints[robot.joint_names.index(name)].unit


def text(m: UtilisationMap) -> str:
    """Each envelope's worst cell and how many cells overrun; the worst cell of all."""
    p = m.problem
    ux, uy = _unit(m, m.x), _unit(m, m.y)
    values = m.values
    ny, nx = values.shape
    others = [f"{name} = {coordinate(v, _unit(m, name))}" for name, v in m.held.items()]
    if m.sampled:
        others.append(f"{', '.join(m.sampled)} drawn, {m.samples_per_cell} per cell "
                      f"(seed {m.seed}; each cell the worst of its draws)")
    lines = [f"{p.title}\nutilisation map over {m.x} ({coordinate(m.xs[0], ux)} to "
             f"{coordinate(m.xs[-1], ux)}) and {m.y} ({coordinate(m.ys[0], uy)} to "
             f"{coordinate(m.ys[-1], uy)}), {nx} x {ny} cells, {m.semantics} semantics",
             ("other task coordinates: " if m.units is not None else "other joints: ")
             + ("; ".join(others) or "none")]
    rows = []
    for e, layer in enumerate(m.per_envelope):
        j, i = np.unravel_index(int(np.argmax(np.nan_to_num(layer, nan=-np.inf))), layer.shape)
        rows.append([f"[{e}] {p.envelopes[e].label}", fixed(layer[j, i]),
                     coordinate(m.xs[i], ux), coordinate(m.ys[j], uy),
                     f"{int(np.sum(m.over[e]))}", f"{int(np.sum(m.envelope == e))}"])
    lines.append(table(["envelope", "worst", f"at {m.x}", f"at {m.y}", "cells over 1",
                        "cells where worst"], rows))
    for e in layers(m)[1]:
        lines.append(f"[{e}] {p.envelopes[e].label}: {fixed(_value(m, e))} in every cell "
                     f"(constant over {m.x} and {m.y})")
    j, i = m.worst_cell
    lines.append(f"worst cell: {fixed(values[j, i])} (envelope {m.envelope[j, i]}) at "
                 f"{m.x} = {coordinate(m.xs[i], ux)}, {m.y} = {coordinate(m.ys[j], uy)}; "
                 f"{int(np.sum(m.over.any(axis=0)))} of {values.size} cells over 1")
    if m.units is not None:
        blank = int(np.isnan(values).sum())
        lines.append("each cell the worst over every branch of its poses"
                     + (f"; {blank} cells unreachable (blank)" if blank else ""))
    return "\n".join(lines)


def layers(m: UtilisationMap) -> tuple[list[int | None], list[int]]:
    """Which maps to draw, and which envelopes are constant over the grid (said in words,
    not drawn): one envelope alone, or constants only, make one map of the worst (None);
    else one map per envelope that varies, so that none hides another."""
    constants = [e for e, layer in enumerate(m.per_envelope) if style.constant(layer)]
    varying = [e for e in range(len(m.per_envelope)) if e not in constants]
    if len(m.per_envelope) == 1 or not varying:
        return [None], constants if len(m.per_envelope) > 1 else []
    return varying, constants


def title(m: UtilisationMap) -> str:
    """The map figure's title (and the report's caption of it): what is drawn, and each
    constant envelope's value."""
    held = ", ".join(f"{k} held" for k in m.held)
    drawn = f"{', '.join(m.sampled)} drawn ({m.samples_per_cell} per cell)" if m.sampled else ""
    others = "; ".join(s for s in (held, drawn) if s)
    shown, constants = layers(m)
    said = "; ".join(f"[{e}] {m.problem.envelopes[e].label}: {fixed(_value(m, e))} in "
                     "every cell" for e in constants)
    return (f"{m.problem.title}: worst utilisation over {m.x} and {m.y}, {m.semantics} "
            f"semantics" + (f"; {others}" if others else "")
            + (f". Constant, not drawn: {said}" if said and shown != [None] else ""))


def _value(m: UtilisationMap, e: int) -> float:
    return float(np.nanmax(m.per_envelope[e]))


def _crosses(values: np.ndarray) -> bool:
    """Whether some cell overruns (as `UtilisationMap.over` counts) and some does not: a
    contour of 1 to draw, not one of rounding about 1."""
    return bool(np.nanmin(values) < 1 < np.nanmax(values) - PASS_SLACK)


def axis_unit(m: UtilisationMap, name: str) -> Written:
    """The unit an axis of the map is drawn in: as the joint's limits were written (deg,
    mm, m), else degrees or millimetres (a task coordinate's too)."""
    unit = _unit(m, name)
    kind = "length" if unit == "m" else "angle"
    if m.units is None:
        robot = m.problem.robot
        written = robot.joints[robot.joint_names.index(name)].written
        if written is not None and not written[1].bare:
            return written[1]
    return unit_of("mm" if kind == "length" else "deg", kind)


def draw(m: UtilisationMap, out: Path) -> None:
    """The worst utilisation as heat maps over the two joints (one per envelope that varies,
    `layers`), the contour 1 drawn (where an envelope starts to overrun), each map's worst
    cell marked; a constant map is drawn flat, its value written on it."""
    style.check_target(out)
    shown, _ = layers(m)
    ux, uy = axis_unit(m, m.x), axis_unit(m, m.y)
    xs, ys = ux.number(m.xs), uy.number(m.ys)
    cols = min(len(shown), 2)
    rows = -(-len(shown) // cols)
    fig, axes = style.figure(7.0 if cols == 1 else 10.0, 5.4 if rows == 1 else 4.2 * rows + 1,
                             rows, cols, squeeze=False)
    for ax, e in zip(axes.ravel(), shown, strict=False):
        values = m.values if e is None else m.per_envelope[e]
        mesh = ax.pcolormesh(xs, ys, values, shading="nearest", cmap=style.MAP)
        bar = fig.colorbar(mesh, ax=ax)
        bar.set_label(style.label("utilisation" if e is None else f"[{e}] utilisation",
                                  "error / allowed, dimensionless"), fontsize=style.FONT)
        if style.constant(values):
            ax.text(0.5, 0.5, f"{fixed(float(np.nanmax(values)))} in every cell",
                    transform=ax.transAxes, ha="center", va="center", fontsize=style.FONT + 1,
                    bbox={"facecolor": "white", "edgecolor": "0.5"}, parse_math=False)
        elif _crosses(values):
            ax.contour(xs, ys, values, levels=[1.0], colors=style.PALETTE[3], linewidths=1.5)
        j, i = np.unravel_index(int(np.argmax(np.nan_to_num(values, nan=-np.inf))),
                                values.shape)
        which = m.envelope[j, i] if e is None else e
        ax.plot(xs[i], ys[j], "*", color="w", mec="k", ms=13,
                label=f"worst cell: {fixed(values[j, i])}, envelope [{which}]"
                      if len(shown) == 1 else "worst cell of each map")
        style.labels(ax, style.label(m.x, ux), style.label(m.y, uy))
        if e is not None:
            style.title(fig, f"[{e}] {m.problem.envelopes[e].label}", ax=ax,
                        size=style.FONT)
    for ax in axes.ravel()[len(shown):]:
        ax.set_visible(False)
    extra = []
    if any(_crosses(v) for v in ([m.values] if shown == [None] else m.per_envelope[shown])):
        from matplotlib.lines import Line2D

        extra.append((Line2D([], [], color=style.PALETTE[3], lw=1.5), "utilisation 1"))
    style.title(fig, title(m))
    style.legend(fig, extra=extra)
    style.save(fig, out)
