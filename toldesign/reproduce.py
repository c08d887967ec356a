"""The paper's Tables I and II, recomputed in its reading and in the exact worst case."""

from dataclasses import dataclass

import numpy as np

from . import workspace
from .domain import feasible_domain
from .inverse import domain_allocator, solve_rays
from .plot import Curve
from .problem import Problem
from .scale import verify

# Table I (c = 1.0 mm pseudocube): k = k1/k2, dq_P* (m), dq_R* (rad), as printed.
TABLE_I = ((100, 0.00058, 0.00001), (10, 0.00058, 0.00006), (1, 0.00057, 0.00057),
           (0.1, 0.00042, 0.00420), (0.01, 0.00007, 0.00694), (0.001, 0.00001, 0.00707))
# Table II (pseudocone on z_t, revolute joints, k_j = 1): alpha_e (rad), dq_R* (rad).
TABLE_II = ((0.001745, 0.001234), (0.003490, 0.002468), (0.008725, 0.006170))
OVERRUN_SAMPLES = 400_000
OVERRUN_SEED = 20261213


@dataclass(frozen=True)
class TableOneRow:
    k: float
    paper: tuple[float, float]  # (dq_P, dq_R) as printed
    paper_reading: tuple[float, float]
    worst_case: tuple[float, float]
    paper_overrun: float  # largest worst-case utilisation of the printed tolerances


@dataclass(frozen=True)
class TableTwoRow:
    alpha_e: float
    paper: float
    paper_reading: float
    worst_case: float


def table_one(problem: Problem, overrun_samples: int = OVERRUN_SAMPLES) -> list[TableOneRow]:
    """Table I from `problem` (its groups: prismatic, revolute; its ratios: the table's k)."""
    ratios = [k for k, _, _ in TABLE_I]
    if problem.allocation.ratios != tuple(ratios):
        raise ValueError(f"{problem.name} does not sweep Table I's ratios {ratios}")
    paper = solve_rays(problem, "paper")
    exact = solve_rays(problem, "worst-case")
    fresh = workspace.Sampler(problem.robot.limits, overrun_samples, "random", OVERRUN_SEED)
    P = problem.allocation.groups.matrix(problem.robot.dof)
    rows = []
    for (k, dq_p, dq_r), ours, worst in zip(TABLE_I, paper, exact, strict=True):
        per_envelope, _, _ = verify(problem.robot, fresh, problem.envelopes,
                                    P @ np.array([dq_p, dq_r]), "worst-case")
        overrun = max(w.utilisation for w in per_envelope)
        rows.append(TableOneRow(k, (dq_p, dq_r), _pair(ours.group_tolerances),
                                _pair(worst.group_tolerances), overrun))
    return rows


def table_two(cones: list[Problem]) -> list[TableTwoRow]:
    """Table II from one pseudocone problem per printed alpha_e, in the table's order."""
    rows = []
    for (alpha_e, dq_r), problem in zip(TABLE_II, cones, strict=True):
        if [e.kind for e in problem.envelopes] != ["cone"] or not np.isclose(
                problem.envelopes[0].limits[0], alpha_e, rtol=1e-12):
            raise ValueError(f"{problem.name} is not Table II's cone alpha_e = {alpha_e}")
        (ours,), (worst,) = solve_rays(problem, "paper"), solve_rays(problem, "worst-case")
        rows.append(TableTwoRow(alpha_e, dq_r, float(ours.group_tolerances[0]),
                                float(worst.group_tolerances[0])))
    return rows


def _pair(values) -> tuple[float, float]:
    return float(values[0]), float(values[1])


def domain_curves(problem: Problem, label: str, color: str, filled: bool = False,
                  printed: bool = False) -> list[Curve]:
    """The exact worst-case domain with its ray-sweep points, and the paper-reading boundary."""
    curves = []
    for semantics in ("worst-case", "paper"):
        domain = feasible_domain(domain_allocator(problem, "prismatic", "revolute",
                                                  semantics=semantics))
        points = np.array([r.group_tolerances for r in solve_rays(problem, semantics)])
        paper = semantics == "paper"
        curves.append(Curve(
            domain, f"{label}, {'paper reading' if paper else 'exact worst case'}",
            filled=filled and not paper, dashed=paper, points=None if paper else points,
            points_label="" if paper else "ray sweep k1/k2 = 100 .. 0.001",
            markers={"Table I as printed": [(p, r) for _, p, r in TABLE_I]}
            if printed and paper else {}, color=color))
    return curves
