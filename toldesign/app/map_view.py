"""The utilisation map for the command line: its summary (`text`) and heat map (`draw`)."""

import math
from pathlib import Path

import numpy as np

from ..analysis.utilisation_map import UtilisationMap
from . import plot
from .report import fixed, table

__all__ = ["draw", "text"]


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
    j, i = m.worst_cell
    lines.append(f"worst cell: {fixed(values[j, i])} (envelope {m.envelope[j, i]}) at "
                 f"{m.x} = {coordinate(m.xs[i], ux)}, {m.y} = {coordinate(m.ys[j], uy)}; "
                 f"{int(np.sum(m.over.any(axis=0)))} of {values.size} cells over 1")
    if m.units is not None:
        blank = int(np.isnan(values).sum())
        lines.append("each cell the worst over every branch of its poses"
                     + (f"; {blank} cells unreachable (blank)" if blank else ""))
    return "\n".join(lines)


def draw(m: UtilisationMap, out: Path) -> None:
    """The worst utilisation as a heat map over the two joints, the contour 1 drawn (where
    an envelope starts to overrun), the worst cell marked."""
    plot.check_target(out)
    import matplotlib.pyplot as plt  # check_target has made sure of it (Agg backend)

    ux, uy = _unit(m, m.x), _unit(m, m.y)
    scale = {"m": (1e3, "mm"), "rad": (180 / math.pi, "deg")}
    (fx, sx), (fy, sy) = scale[ux], scale[uy]
    xs, ys, values = m.xs * fx, m.ys * fy, m.values
    fig, ax = plt.subplots(figsize=(7, 5.5))
    mesh = ax.pcolormesh(xs, ys, values, shading="nearest", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label="worst utilisation (error / allowed)")
    if np.nanmin(values) < 1 < np.nanmax(values):
        ax.contour(xs, ys, values, levels=[1.0], colors="r", linewidths=1.5)
        ax.plot([], [], "-", color="r", label="utilisation 1")
    j, i = m.worst_cell
    ax.plot(xs[i], ys[j], "*", color="w", mec="k", ms=14,
            label=f"worst: {fixed(values[j, i])}, envelope [{m.envelope[j, i]}]")
    # user text (the title, joint names) drawn as typed: no "$" read as mathtext
    ax.set_xlabel(f"{m.x} ({sx})", parse_math=False)
    ax.set_ylabel(f"{m.y} ({sy})", parse_math=False)
    held = ", ".join(f"{k} held" for k in m.held)
    drawn = f"{', '.join(m.sampled)} drawn ({m.samples_per_cell} per cell)" if m.sampled else ""
    ax.set_title(f"{m.problem.title}\nworst utilisation, {m.semantics}"
                 + (f"; {'; '.join(s for s in (held, drawn) if s)}" if held or drawn else ""),
                 fontsize=9, parse_math=False)
    plot.legend(ax, fontsize=8, loc="upper right")
    fig.tight_layout()
    plot.save(fig, out)
