"""Runs a problem's [allocation]: one ray per ratio (paper cases 1 and 2)."""

import numpy as np

from .allocation import Allocator, RayResult
from .envelopes import Semantics
from .problem import Problem


def allocator(problem: Problem, semantics: Semantics | None = None,
              configurations: np.ndarray | None = None) -> Allocator:
    setup = problem.allocation
    Q = problem.configurations if configurations is None else configurations
    return Allocator(problem.robot, Q, problem.envelopes, setup.groups,
                     semantics or setup.semantics, setup.fixed)


def solve_rays(problem: Problem, semantics: Semantics | None = None) -> list[RayResult]:
    """The allocation along every ratio k1/k2 of the problem, or k = 1 for all groups."""
    solver = allocator(problem, semantics)
    ratios = problem.allocation.ratios
    if ratios is None:
        return [solver.ray(np.ones(len(problem.allocation.groups.names)))]
    return [solver.ray(np.array([r, 1.0]), ratio=r) for r in ratios]
