"""Figures of feasible joint-tolerance domains (the paper's Figs. 9 and 10, exact).

Matplotlib is an optional dependency (the `plot` extra), imported when a figure
is drawn.
"""

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError, install_hint
from .printable import printable

if TYPE_CHECKING:
    from ..synthesis.domain import Domain

__all__ = ["Curve", "check_target", "draw", "legend", "save"]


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


def _pyplot(field: str):
    try:
        import matplotlib
    except ImportError:
        raise InputError(field, f"figures need matplotlib: {install_hint('plot')}") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw(curves: list[Curve], units: tuple[str, str], title: str, path: Path,
         levels: tuple[tuple[float, str], ...] = (), field: str = "out") -> None:
    """Write the figure to `path` (.png or .svg): axes in mm / mrad; `levels` are horizontal
    lines (y value SI, label), e.g. limits that do not depend on x."""
    check_target(path, field)
    plt = _pyplot(field)
    factor = np.array([1e3, 1e3])  # m -> mm, rad -> mrad
    shown = {"m": "mm", "rad": "mrad"}
    fig, ax = plt.subplots(figsize=(7, 5.5))
    extent = np.max([c.domain.vertices.max(axis=0) for c in curves], axis=0) * factor * 1.15
    for k, curve in enumerate(curves):
        boundary = curve.domain.boundary() * factor
        color = curve.color or f"C{k}"
        style = "--" if curve.dashed else "-"
        ax.plot(boundary[:, 0], boundary[:, 1], style, color=color, lw=1.8, label=curve.label)
        if curve.filled:
            region = np.vstack([[0, 0], boundary])
            ax.fill(region[:, 0], region[:, 1], color=color, alpha=0.25, lw=0)
            outside = np.vstack([boundary, [[0, extent[1]], [extent[0], extent[1]],
                                            [extent[0], 0]]])
            ax.fill(outside[:, 0], outside[:, 1], fill=False, hatch="//", color="0.6", lw=0,
                    label="infeasible")
        if curve.points is not None:
            p = curve.points * factor
            ax.plot(p[:, 0], p[:, 1], "o", color=color, ms=5, label=curve.points_label)
        for label, points in curve.markers.items():
            p = np.asarray(points) * factor
            ax.plot(p[:, 0], p[:, 1], "x", color="k", ms=7, label=label)
    for k, (value, label) in enumerate(levels):
        ax.axhline(value * factor[1], color=f"C{5 + k}", lw=1.2, ls="-.", label=label)
    ax.set_xlim(0, extent[0])
    ax.set_ylim(0, extent[1])
    # user text (titles, group names, labels) is drawn as typed: a "$" is no mathtext
    ax.set_xlabel(f"{curves[0].domain.groups[0]} tolerance ({shown[units[0]]})",
                  parse_math=False)
    ax.set_ylabel(f"{curves[0].domain.groups[1]} tolerance ({shown[units[1]]})",
                  parse_math=False)
    ax.set_title(title, fontsize=10, parse_math=False)
    legend(ax, fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save(fig, path, field)


def legend(ax, **kwargs):
    """`ax.legend(**kwargs)` with its labels drawn as typed: they hold user text (titles,
    joint names), in which matplotlib would read a "$" as the start of mathtext."""
    made = ax.legend(**kwargs)
    for text in made.get_texts():
        text.set_parse_math(False)
    return made


def save(fig, path: Path, field: str = "out") -> None:
    """Write a finished figure to `path` and close it; InputError naming `field` if the
    file cannot be written. An SVG's control characters (from user text in its labels) are
    escaped (`printable`): XML admits none."""
    plt = _pyplot(field)
    try:
        fig.savefig(path, dpi=130)
        if path.suffix == ".svg":
            path.write_text(printable(path.read_text(encoding="utf-8"), keep="\t\n\r"),
                            encoding="utf-8")
    except OSError as exc:
        raise InputError(field, f"cannot write {str(path)!r} ({exc.strerror or exc})") from None
    finally:
        plt.close(fig)


def check_target(path: Path, field: str = "out") -> None:
    """Refuse, before anything is computed, a figure that cannot be written: a suffix
    other than .png or .svg, a missing folder, no matplotlib."""
    if path.suffix not in (".png", ".svg"):
        raise InputError(field, f"write a .png or .svg file, not {path.name!r}")
    if not path.parent.is_dir():
        raise InputError(field, f"no folder {str(path.parent)!r} to write {path.name!r} into")
    _pyplot(field)
