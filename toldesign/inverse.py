"""Runs a problem's [allocation] (rays per ratio, or an optimum), and sets up 2-D domains."""

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from . import workspace
from .allocation import Allocator, Groups, RayResult
from .certify import Certified
from .certify import certify as certify_box
from .envelopes import Semantics, Statistical
from .errors import InputError
from .objectives import OptimalResult, max_volume, min_cost
from .problem import Problem
from .scale import Progress, ScaleReport, solve_streaming
from .statistics import YieldReport, yield_report


def allocator(problem: Problem, semantics: Semantics | None = None,
              configurations: np.ndarray | None = None) -> Allocator:
    setup = problem.allocation
    Q = problem.configurations if configurations is None else configurations
    return Allocator(problem.robot, Q, problem.envelopes, setup.groups,
                     problem.semantics(semantics), setup.fixed)


@dataclass(frozen=True)
class Solution:
    """A problem's allocation: one result per ratio (ray) or one optimum, and how it was had."""

    semantics: Semantics
    results: list[RayResult | OptimalResult]
    certified: list[Certified] | None = None  # with --certify: sampled beside certified
    scale: list[ScaleReport] | None = None  # streamed workspaces: screening and verification
    yields: list[YieldReport] | None = None  # statistical semantics: per result


def solve_problem(problem: Problem, semantics: Semantics | None = None,
                  certify: bool = False, progress: Progress | None = None) -> Solution:
    """Solve the problem's [allocation] over its workspace: held in memory, or streamed when
    it is larger than workspace.IN_MEMORY; with `certify`, over the continuous joint box;
    under statistical semantics, with each result's yield."""
    solution = _solve(problem, problem.semantics(semantics), certify, progress)
    if not isinstance(solution.semantics, Statistical):
        return solution
    # the first IN_MEMORY configurations of a streamed workspace are plenty for a yield
    Q = (problem.with_samples(workspace.IN_MEMORY).configurations if problem.streamed
         else problem.configurations)
    yields = [yield_report(problem.robot, Q, problem.envelopes, r.tolerances,
                           solution.semantics) for r in solution.results]
    return replace(solution, yields=yields)


def _solve(problem: Problem, semantics: Semantics, certify: bool,
           progress: Progress | None) -> Solution:
    setup = problem.allocation
    solvers = _solvers(problem)
    if certify:
        if problem.streamed:
            raise InputError("--certify", f"certify a workspace of at most "
                                          f"{workspace.IN_MEMORY:,} samples: the continuous "
                                          "search makes more samples unnecessary")
        runs = [certify_box(problem.robot, problem.configurations, problem.envelopes,
                            semantics, lambda Q, f=f: f(allocator(problem, semantics, Q)))
                for f in solvers]
        return Solution(semantics, [c.certified for c in runs], certified=runs)
    if problem.streamed:
        runs = solve_streaming(problem.robot, problem.sampler, problem.envelopes,
                               setup.groups, semantics, setup.fixed, solvers, progress)
        return Solution(semantics, [r for r, _ in runs], scale=[s for _, s in runs])
    solver = allocator(problem, semantics)
    return Solution(semantics, [f(solver) for f in solvers])


def solve_rays(problem: Problem, semantics: Semantics | None = None) -> list[RayResult]:
    """The allocation along every ratio k1/k2 of the problem, or along its weights (k = 1)."""
    if problem.allocation.objective != "ray":
        raise ValueError(f"objective {problem.allocation.objective!r} is not a ray")
    return solve_problem(problem, semantics).results


def solve_optimal(problem: Problem, semantics: Semantics | None = None) -> OptimalResult:
    """The problem's min-cost or max-volume allocation."""
    if problem.allocation.objective == "ray":
        raise ValueError("objective 'ray' is solved by solve_rays")
    return solve_problem(problem, semantics).results[0]


def _solvers(problem: Problem) -> list[Callable[[Allocator], RayResult | OptimalResult]]:
    """One solve per result: each ratio's ray, the weighted ray, or the optimum."""
    setup = problem.allocation
    if setup.objective == "min-cost":
        return [lambda a: min_cost(a, list(setup.costs), setup.bounds)]
    if setup.objective == "max-volume":
        return [lambda a: max_volume(a, setup.weights, setup.bounds)]
    if setup.ratios is None:
        return [lambda a: a.ray(setup.weights)]
    return [lambda a, r=r: a.ray(np.array([r, 1.0]), ratio=r) for r in setup.ratios]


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
                     Groups((x, y), members), problem.semantics(semantics), t0)
