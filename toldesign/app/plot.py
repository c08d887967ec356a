"""Figures of feasible joint-tolerance domains (the paper's Figs. 9 and 10, exact), in the
project's figure style (`style`)."""

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..units import Written
from . import style

if TYPE_CHECKING:
    from ..synthesis.domain import Domain

__all__ = ["Curve", "draw"]


@dataclass
class Curve:
    """One domain on a figure: its boundary, and optionally points and a fill."""

    domain: "Domain"
    label: str
    filled: bool = False
    dashed: bool = False
    points: np.ndarray | None = None  # (K, 2) SI, e.g. the paper's ray-sweep points
    points_label: str = ""
    markers: dict = field(default_factory=dict)  # label -> (K, 2) extra marked points
    color: str | None = None


def draw(curves: list[Curve], units: tuple[Written, Written], title: str, path: Path,
         levels: tuple[tuple[float, str], ...] = (), field: str = "out") -> None:
    """Write the figure to `path` (.png or .svg): each axis in its display unit `units`
    (`style.TOLERANCE`: mm, mrad); `levels` are horizontal lines (y value SI, label), e.g.
    limits that do not depend on x. The legend sits below the axes, off the data."""
    style.check_target(path, field)
    fig, ax = style.figure(7.0, 5.6, field=field)
    ux, uy = units
    extent = np.max([c.domain.vertices.max(axis=0) for c in curves], axis=0)
    extent = np.array([ux.number(extent[0]), uy.number(extent[1])]) * 1.15
    for k, curve in enumerate(curves):
        boundary = _shown(curve.domain.boundary(), units)
        color = curve.color or style.PALETTE[k % len(style.PALETTE)]
        ax.plot(boundary[:, 0], boundary[:, 1], "--" if curve.dashed else "-", color=color,
                lw=1.8, label=curve.label)
        if curve.filled:
            region = np.vstack([[0, 0], boundary])
            ax.fill(region[:, 0], region[:, 1], color=color, alpha=0.25, lw=0)
            outside = np.vstack([boundary, [[0, extent[1]], [extent[0], extent[1]],
                                            [extent[0], 0]]])
            ax.fill(outside[:, 0], outside[:, 1], fill=False, hatch="//", color="0.6", lw=0,
                    label="infeasible")
        if curve.points is not None:
            p = _shown(curve.points, units)
            ax.plot(p[:, 0], p[:, 1], "o", color=color, ms=5, label=curve.points_label)
        for text, points in curve.markers.items():
            p = _shown(np.asarray(points), units)
            ax.plot(p[:, 0], p[:, 1], "x", color="k", ms=7, label=text)
    for k, (value, text) in enumerate(levels):
        ax.axhline(uy.number(value), color=style.PALETTE[(len(curves) + k) % 8], lw=1.2,
                   ls="-.", label=text)
    ax.set_xlim(0, extent[0])
    ax.set_ylim(0, extent[1])
    x, y = curves[0].domain.groups
    style.labels(ax, style.label(f"{x} tolerance", ux), style.label(f"{y} tolerance", uy))
    style.title(fig, title)
    style.legend(fig)
    ax.grid(alpha=0.3)
    style.save(fig, path, field)


def _shown(points: np.ndarray, units: tuple[Written, Written]) -> np.ndarray:
    """(K, 2) SI points in the axes' display units."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    return np.column_stack([units[0].number(points[:, 0]), units[1].number(points[:, 1])])
