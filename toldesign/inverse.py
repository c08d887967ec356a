"""Runs a problem's [allocation]: rays per ratio (paper cases 1-2), and 2-D domains."""

import numpy as np

from .allocation import Allocator, Groups, RayResult
from .envelopes import Semantics
from .errors import InputError
from .objectives import OptimalResult, max_volume, min_cost
from .problem import Problem


def allocator(problem: Problem, semantics: Semantics | None = None,
              configurations: np.ndarray | None = None) -> Allocator:
    setup = problem.allocation
    Q = problem.configurations if configurations is None else configurations
    return Allocator(problem.robot, Q, problem.envelopes, setup.groups,
                     semantics or setup.semantics, setup.fixed)


def solve_rays(problem: Problem, semantics: Semantics | None = None) -> list[RayResult]:
    """The allocation along every ratio k1/k2 of the problem, or along its weights (k = 1)."""
    solver = allocator(problem, semantics)
    ratios = problem.allocation.ratios
    if ratios is None:
        return [solver.ray(problem.allocation.weights)]
    return [solver.ray(np.array([r, 1.0]), ratio=r) for r in ratios]


def solve_optimal(problem: Problem, semantics: Semantics | None = None) -> OptimalResult:
    """The problem's min-cost or max-volume allocation."""
    setup = problem.allocation
    solver = allocator(problem, semantics)
    if setup.objective == "min-cost":
        return min_cost(solver, list(setup.costs), setup.bounds)
    if setup.objective == "max-volume":
        return max_volume(solver, setup.weights, setup.bounds)
    raise ValueError(f"objective {setup.objective!r} is solved by solve_rays")


def domain_allocator(problem: Problem, x: str, y: str, held: np.ndarray | None = None,
                     semantics: Semantics | None = None) -> Allocator:
    """An allocator over groups `x` and `y`; every other joint at `held` (default: fixed, 0)."""
    setup = problem.allocation
    index = {}
    for axis, name in (("--x", x), ("--y", y)):
        if name not in setup.groups.names:
            raise InputError(axis, f"no group {name!r}; the groups are "
                                   f"{', '.join(setup.groups.names)}")
        index[axis] = setup.groups.names.index(name)
    if x == y:
        raise InputError("--y", "choose two different groups")
    members = (setup.groups.members[index["--x"]], setup.groups.members[index["--y"]])
    t0 = setup.fixed.copy() if held is None else np.asarray(held, dtype=float).copy()
    for name, joints in zip((x, y), members, strict=True):
        for j in joints:
            if t0[j]:
                raise InputError(f"--hold {problem.robot.joint_names[j]}",
                                 f"this joint is in group {name!r}, on an axis of the domain")
    return Allocator(problem.robot, problem.configurations, problem.envelopes,
                     Groups((x, y), members), semantics or setup.semantics, t0)
