"""Runs a problem's [allocation] (rays per ratio, or an optimum), and its 2-D domains."""

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from ..analysis.statistics import YieldReport, yield_report
from ..analysis.streaming import Progress
from ..errors import InputError
from ..kinematics import workspace
from ..model.groups import Groups
from ..model.semantics import Semantics, Statistical
from ..model.tolerances import tolerance_vector
from .allocator import Allocator, Ray, RayResult
from .scale import ScaleReport, Spread, solve_streaming

if TYPE_CHECKING:  # and imported where they run: a ray needs neither cvxpy nor scipy
    from ..model.problem import Problem
    from .certify import Certified
    from .domain import Domain
    from .objectives import OptimalResult

__all__ = ["DomainResult", "Solution", "allocator", "domain_allocator", "problem_domain",
           "solve_optimal", "solve_problem", "solve_rays"]


def allocator(problem: "Problem", semantics: Semantics | str | None = None,
              configurations: np.ndarray | None = None) -> Allocator:
    """The problem's envelopes over its configurations (or `configurations`), ready to solve."""
    setup = problem.allocation
    Q = problem.configurations if configurations is None else configurations
    return Allocator(problem.robot, Q, problem.envelopes, setup.groups,
                     problem.semantics(semantics), setup.fixed)


@dataclass(frozen=True)
class Solution:
    """A problem's allocation: one result per ratio (ray) or one optimum, and how it was had."""

    problem: "Problem"
    semantics: Semantics
    results: list["RayResult | OptimalResult"]
    certified: list["Certified"] | None = None  # with certify: sampled beside certified
    proved: list | None = None  # with prove: `proved_solve.Proved` per result
    scale: list[ScaleReport] | None = None  # streamed workspaces: screening and verification
    yields: list[YieldReport] | None = None  # statistical semantics: per result

    def to_dict(self) -> dict:
        """The solution in SI: one entry per result; a single optimum also at the top level."""
        p = self.problem
        names, envelopes = p.robot.joint_names, p.envelopes
        results = []
        for k, r in enumerate(self.results):
            entry = (r.to_dict(names, p.allocation.groups.names, envelopes)
                     if isinstance(r, RayResult) else r.to_dict(names, envelopes))
            if isinstance(r, RayResult) and p.locate(r.active.configuration) is not None:
                entry["active"] = {**entry["active"], "pose": p.locate(r.active.configuration)}
            if self.certified:
                entry["certification"] = self.certified[k].to_dict(names)
            if self.proved:
                entry["proved"] = self.proved[k].to_dict(names)
            if self.yields:
                entry["yield"] = self.yields[k].to_dict()
            results.append(entry)
        out = {"problem": p.name, "objective": p.allocation.objective,
               "semantics": str(self.semantics), "configurations": p.size,
               "results": results}
        if self.scale:
            out["scale"] = [s.to_dict() for s in self.scale]
        if p.allocation.objective != "ray":  # the single optimum, also at the top level
            out.update({k: v for k, v in results[0].items() if k != "objective"})
        return out


def solve_problem(problem: "Problem", semantics: Semantics | str | None = None,
                  certify: bool = False, progress: Progress | None = None,
                  spread: Spread | None = None, cross_check: bool = False,
                  prove: bool = False, budget: float = 60.0, gap: float = 1e-2) -> Solution:
    """Solve the problem's [allocation] over its workspace (what `Problem.solve` runs).

    The workspace is held in memory, or streamed when it is larger than
    workspace.IN_MEMORY; with `certify`, the answer holds over the continuous joint box (a
    task workspace's continuous cell, path or trajectory);
    under statistical semantics, each result comes with its yield.

    Along a ray t = t0 + P k s the answer is the largest s with every envelope piece
    ||U s + W|| <= 1 (a closed form, checked at every configuration: no envelope above
    1 + 1e-6, the one that stops it at 1 - 1e-6 or more; with `cross_check`, the convex
    program must match it too); min-cost minimises sum_j C_j(t_j) and max-volume maximises
    sum_j w_j log t_j, both subject to every envelope at every configuration.

    Parameters
    ----------
    problem : Problem
    semantics : Semantics or str, optional
        Default: the allocation's.
    certify : bool, default False
        Search the joint box between the samples (a task workspace: its task coordinates,
        `certify_task.TaskSearch`), re-solve until nothing overruns 1 + 1e-6.
    progress : callable, optional
        ``progress(stage, done, total)`` while streaming, and after each envelope's search
        in each round of a certification.
    spread : callable, optional
        A streamed workspace's passes run elsewhere on its parts (`scale.solve_streaming`;
        `app.distributed.on_cluster` spreads them over a Dask cluster), with the same answer.
    cross_check : bool, default False
        Also solve each ray as a convex program (cvxpy and Clarabel), which must agree with
        the closed form to 1e-6 (its s is then the result's ``scale``, ``cross_checked``
        True). Off by default: importing cvxpy alone takes longer than a 500-sample ray.
    prove : bool, default False
        Certify, then prove each answer over the whole joint and error boxes and shrink it
        until proved (`proved_solve`): worst-case semantics only. `budget` (seconds) and
        `gap` are each proof's.

    Returns
    -------
    Solution
        ``.results``: a `RayResult` per ratio or one `OptimalResult`, ``.tolerances`` (N,)
        SI each; ``.certified``, ``.scale``, ``.yields`` where they apply.

    Raises
    ------
    InputError, InfeasibleError, UnboundedError, SolverError
        `certify` on a streamed workspace; fixed tolerances or bounds that break an envelope;
        a joint that moves no envelope; a failed solve.

    Examples
    --------
    Table II, alpha_e = 1.745 mrad on z_t: equal revolute tolerances t tilt it by
    t sqrt(1 + sin^2 q5), q5 ~ 90 deg at worst, so t = alpha_e / sqrt 2 = 1.23390 mrad:

    >>> from toldesign import load_problem
    >>> solution = solve_problem(load_problem("benhabib1987-cone-0.1deg"))
    >>> round(float(solution.results[0].group_tolerances[0]) * 1e3, 4)  # mrad; Table II: 1.234
    1.2339
    """
    semantics = problem.semantics(semantics)
    if prove:
        if semantics.name != "worst-case":
            raise InputError("semantics", f"solve --prove proves worst-case allocations, not "
                                          f"{semantics}")
        if problem.task is not None:
            raise InputError("workspace", "solve --prove proves joint workspaces; a task-space "
                                          "one is certified (--certify), not proved")
        from .proved_solve import prove_solution

        solution = _solve(problem, semantics, True, progress, spread, cross_check)
        proved = prove_solution(problem, solution, budget, gap,
                                lambda p: _solve(p, semantics, True, None))
        return replace(solution, proved=proved)
    solution = _solve(problem, semantics, certify, progress, spread, cross_check)
    if not isinstance(semantics, Statistical):
        return solution
    # the first IN_MEMORY configurations of a streamed workspace are plenty for a yield
    Q = problem.leading(workspace.IN_MEMORY)
    yields = [yield_report(problem.robot, Q, problem.envelopes, r.tolerances, semantics)
              for r in solution.results]
    return replace(solution, yields=yields)


def _solve(problem: "Problem", semantics: Semantics, certify: bool,
           progress: Progress | None, spread: Spread | None = None,
           cross_check: bool = False) -> Solution:
    setup = problem.allocation
    solvers = _solvers(problem, cross_check, resume=certify)
    if certify:
        from .certify import certify as certify_box

        if problem.streamed:
            held = (f"{workspace.IN_MEMORY:,} samples" if problem.task is None else
                    f"{workspace.IN_MEMORY // problem.task.slots:,} poses (held at once)")
            raise InputError("certify", f"certify a workspace of at most {held}: the "
                                        "continuous search makes more samples unnecessary")
        search = _search(problem)
        runs = [certify_box(problem.robot, problem.configurations, problem.envelopes,
                            semantics, lambda Q, f=f: f(allocator(problem, semantics, Q)),
                            search=search, progress=_of_result(progress, k, len(solvers)))
                for k, f in enumerate(solvers)]
        return Solution(problem, semantics, [c.certified for c in runs], certified=runs)
    if problem.streamed:
        if setup.catalogues is not None:
            raise InputError("workspace.samples", f"a catalogue choice is solved over at most "
                                                  f"{workspace.IN_MEMORY:,} samples held at once")
        runs = solve_streaming(problem.robot, problem.sampler, problem.envelopes,
                               setup.groups, semantics, setup.fixed, solvers, progress,
                               spread=spread)
        return Solution(problem, semantics, [r for r, _ in runs], scale=[s for _, s in runs])
    solver = allocator(problem, semantics)
    return Solution(problem, semantics, [f(solver) for f in solvers])


def _search(problem: "Problem"):
    """What certification searches: the joint box, or a task workspace's own coordinates
    (its cell, path or trajectory through IK; listed poses are all there is)."""
    if problem.task is None:
        return None
    if problem.task.continuous is None:
        from .certify import worst_at_samples

        return worst_at_samples
    from .certify_task import TaskSearch

    return TaskSearch(problem.task)


def _of_result(progress: Progress | None, k: int, count: int) -> Progress | None:
    """`progress` with its stage naming result k of `count` (when there are several)."""
    if progress is None or count == 1:
        return progress
    return lambda stage, done, total: progress(f"result {k + 1} of {count}: {stage}", done,
                                               total)


def solve_rays(problem: "Problem", semantics: Semantics | str | None = None) -> list[RayResult]:
    """The allocation along every ratio k1/k2 of the problem, or along its weights (k = 1)."""
    if problem.allocation.objective != "ray":
        raise InputError("objective", f"{problem.allocation.objective!r} is not a ray: "
                                      "use solve_optimal")
    return solve_problem(problem, semantics).results


def solve_optimal(problem: "Problem", semantics: Semantics | str | None = None
                  ) -> "OptimalResult":
    """The problem's min-cost or max-volume allocation."""
    if problem.allocation.objective == "ray":
        raise InputError("objective", "'ray' is solved by solve_rays")
    return solve_problem(problem, semantics).results[0]


def _solvers(problem: "Problem", cross_check: bool = False, resume: bool = False
             ) -> list[Callable[[Allocator], "RayResult | OptimalResult"]]:
    """One solve per result: each ratio's ray, the weighted ray, or the optimum. With
    `resume` (certification's rounds, over configurations that only grow), each solve of an
    optimum starts where its last one ended (`objectives.Warm`)."""
    setup = problem.allocation
    if setup.objective == "ray":
        if setup.ratios is None:
            return [Ray(np.asarray(setup.weights, dtype=float), cross_check=cross_check)]
        return [Ray(np.array([r, 1.0]), ratio=r, cross_check=cross_check)
                for r in setup.ratios]
    from .catalogue import catalogue_min_cost
    from .objectives import Warm, max_volume, min_cost

    if setup.catalogues is not None:
        return [lambda a: catalogue_min_cost(a, list(setup.costs), list(setup.catalogues),
                                             setup.bounds)]
    warm = Warm() if resume else None
    if setup.objective == "min-cost":
        return [lambda a: min_cost(a, list(setup.costs), setup.bounds, warm=warm)]
    return [lambda a: max_volume(a, setup.weights, setup.bounds, warm=warm)]


def domain_allocator(problem: "Problem", x: str, y: str, held: np.ndarray | None = None,
                     semantics: Semantics | str | None = None) -> Allocator:
    """An allocator over groups `x` and `y`; every other joint at `held` (default: fixed, 0)."""
    setup = problem.allocation
    index = {}
    for axis, name in (("x", x), ("y", y)):
        if name not in setup.groups.names:
            raise InputError(axis, f"no group {name!r}; the groups are "
                                   f"{', '.join(setup.groups.names)}")
        index[axis] = setup.groups.names.index(name)
    if x == y:
        raise InputError("y", "choose two different groups")
    members = (setup.groups.members[index["x"]], setup.groups.members[index["y"]])
    t0 = setup.fixed.copy() if held is None else np.asarray(held, dtype=float).copy()
    for name, joints in zip((x, y), members, strict=True):
        for j in joints:
            if t0[j]:
                raise InputError(f"held {problem.robot.joint_names[j]}",
                                 f"this joint is in group {name!r}, on an axis of the domain")
    return Allocator(problem.robot, problem.configurations, problem.envelopes,
                     Groups((x, y), members), problem.semantics(semantics), t0)


@dataclass(frozen=True)
class DomainResult:
    """The exact feasible domain of two groups of a problem, and what it was computed with."""

    problem: "Problem"
    allocator: Allocator
    domain: "Domain"

    @property
    def x(self) -> str:
        return self.domain.groups[0]

    @property
    def y(self) -> str:
        return self.domain.groups[1]

    def to_dict(self) -> dict:
        p, d = self.problem, self.domain
        return {"problem": p.name, "x": self.x, "y": self.y,
                "semantics": str(self.allocator.semantics),
                "held": dict(zip(p.robot.joint_names, self.allocator.t0.tolist(), strict=True)),
                "vertices": d.vertices.tolist(),
                "outer": None if d.outer is None else d.outer.tolist(), "gap": d.gap,
                "pieces": [c.to_dict(p.envelopes) for c in d.pieces]}


def problem_domain(problem: "Problem", x: str, y: str, held=None,
                   semantics: Semantics | str | None = None) -> DomainResult:
    """The exact feasible domain of groups `x` and `y`: {(t_x, t_y) >= 0 : all envelopes hold}.

    Each envelope row (or Euclidean sign vertex) at each configuration is a gauge
    sqrt(v' G v) <= 1 on v = (t_x, t_y): a straight edge or an elliptic arc; the boundary is
    their upper envelope, with closed-form breakpoints. Other joints keep the allocation's
    fixed tolerances, except those `held` names (nonzero ones make the pieces affine: the
    boundary is then bracketed to a relative gap of 1e-6).

    Parameters
    ----------
    problem : Problem
    x, y : str
        Two different groups of the allocation.
    held : dict, optional
        {joint: quantity}, SI or with units, for joints outside the groups.
    semantics : Semantics or str, optional
        Default: the allocation's.

    Returns
    -------
    DomainResult
        ``.domain.vertices`` (P + 1, 2) SI, x intercept to y intercept; ``.domain.pieces``.

    Raises
    ------
    InputError
        An unknown group, x == y, an unknown held joint or unit, a held joint in a group.

    Examples
    --------
    The 2R arm: q1 alone meets the sphere at 1 mm / max sqrt(0.25 + 0.24 cos q2) (q2 = 7.89
    deg), q2 alone the 2 mrad triangle (the sphere would allow 3.33 mrad):

    >>> from toldesign import load_problem
    >>> d = problem_domain(load_problem("planar2r"), "q1", "q2").domain
    >>> [round(float(v) * 1e3, 4) for v in (d.vertices[0, 0], d.vertices[-1, 1])]  # mrad
    [1.4319, 2.0]
    >>> [(piece.kind, piece.envelope) for piece in d.pieces]  # sphere's arc, triangle's edge
    [('arc', 0), ('line', 1)]
    """
    t0 = problem.allocation.fixed.copy()
    if held:
        named = [problem.robot.joint_names.index(n) for n in held
                 if n in problem.robot.joint_names]
        t0[named] = tolerance_vector(problem.robot, held, field="held")[named]
    from .domain import feasible_domain

    solver = domain_allocator(problem, x, y, t0, semantics)
    return DomainResult(problem, solver, feasible_domain(solver))
