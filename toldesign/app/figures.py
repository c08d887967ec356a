"""Figures of feasible domains: one problem's (`domain --out`), and the paper's Figs. 9, 10."""

import tempfile
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..model.loader import load_problem
from ..model.problem import Problem
from ..synthesis.inverse import DomainResult, solve_rays
from . import plot, style
from .reproduce import TABLE_I, TableTwoRow

__all__ = ["domain_curves", "domain_title", "draw_domain", "prepare", "write"]


def draw_domain(result: DomainResult, out: Path) -> None:
    """The domain, filled, with the ray sweep of the problem's ratios if it has any; each
    axis in its group's tolerance unit (mm, mrad)."""
    p, solver = result.problem, result.allocator
    units = tuple(style.TOLERANCE[p.robot.joints[m[0]].quantity]
                  for m in solver.groups.members)
    ratios = p.allocation.ratios or ()
    points = np.array([solver.ray(np.array([r, 1.0])).group_tolerances for r in ratios])
    sweep = (f"ray sweep, k1/k2 = {ratios[0]:g} to {ratios[-1]:g} ([allocation].ratios)"
             if len(ratios) > 1 else f"ray k1/k2 = {ratios[0]:g}" if ratios else "")
    curve = plot.Curve(result.domain, f"feasible ({solver.semantics})", filled=True,
                       points=points if ratios else None, points_label=sweep)
    plot.draw([curve], units, domain_title(result), out)


def domain_title(result: DomainResult) -> str:
    """The domain figure's title (and the report's caption of it)."""
    return (f"{result.problem.title}: feasible domain of {result.x} and {result.y}, "
            f"{result.allocator.semantics} semantics")


def domain_curves(problem: Problem, label: str, color: str, filled: bool = False,
                  printed: bool = False) -> list[plot.Curve]:
    """The exact worst-case domain with its ray-sweep points, and the paper-reading boundary."""
    curves = []
    for semantics in ("worst-case", "paper"):
        domain = problem.domain("prismatic", "revolute", semantics=semantics).domain
        points = np.array([r.group_tolerances for r in solve_rays(problem, semantics)])
        paper = semantics == "paper"
        curves.append(plot.Curve(
            domain, f"{label}, {'paper reading' if paper else 'exact worst case'}",
            filled=filled and not paper, dashed=paper, points=None if paper else points,
            points_label="" if paper else "ray sweep k1/k2 = 100 .. 0.001",
            markers={"Table I as printed": [(p, r) for _, p, r in TABLE_I]}
            if printed and paper else {}, color=color))
    return curves


def prepare(folder: Path) -> None:
    """Make `folder` (if missing) and check that files can be written into it and that
    matplotlib is there, before anything is computed; refused naming `figures`."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError("figures", f"cannot make folder {str(folder)!r} "
                                    f"({exc.strerror or exc})") from None
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise InputError("figures", f"cannot write into folder {str(folder)!r} "
                                    f"({exc.strerror or exc})") from None
    style.check_target(folder / "fig9.png", "figures")


def write(folder: Path, table_two: list[TableTwoRow]) -> list[str]:
    """Figs. 9 and 10 as PNG and SVG into `folder` (made if missing); what was written."""
    prepare(folder)
    blue, green = style.PALETTE[0], style.PALETTE[2]
    nine = (domain_curves(load_problem("benhabib1987"), "c = 1.0 mm", blue, filled=True,
                          printed=True)
            + domain_curves(load_problem("benhabib1987-c05"), "c = 0.5 mm", green))
    cones = tuple((r.worst_case, f"cone alpha_e = {r.alpha_e * 1e3:.4g} mrad (Table II)")
                  for r in table_two)
    ten = domain_curves(load_problem("benhabib1987-fig10"),
                        "c = 1.0 mm and alpha_e = 8.725 mrad", blue, filled=True)
    units = (style.TOLERANCE["length"], style.TOLERANCE["angle"])
    for suffix in (".png", ".svg"):
        plot.draw(nine, units, "Fig. 9: feasible joint-tolerance domains, exact",
                  folder / f"fig9{suffix}", levels=cones, field="figures")
        plot.draw(ten, units, "Fig. 10: c = 1.0 mm and alpha_e = 0.008725 rad, exact",
                  folder / f"fig10{suffix}", field="figures")
    return [f"{folder}/fig9.png", "fig9.svg", "fig10.png", "fig10.svg"]
