"""Cost-optimal (the paper's case 3) and maximum-volume allocations, as convex programs.

The variable is one tolerance per group, t = t0 + P (d * tau), with d the largest tolerance
each group could take alone, so the solver sees tau in (0, 1]. Every solution is checked
against the numeric utilisation at every configuration.
"""

import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from ..errors import InfeasibleError, InputError, SolverError
from ..model.costs import CostModel
from ..model.groups import Bounds
from .allocator import AGREEMENT, Active, Allocator
from .cost_expressions import cost_expression

__all__ = ["EnvelopeShadow", "OptimalResult", "max_volume", "min_cost"]

ACTIVE = 1e-6  # relative: a constraint within this of its limit is active
RENORMALISE = 6  # re-solves with the objective rescaled at the last solution


@dataclass(frozen=True)
class EnvelopeShadow:
    envelope: int
    utilisation: float
    where: Active
    saving_per_percent: float  # first-order saving if the envelope is loosened by 1 %

    def to_dict(self, envelopes) -> dict:
        return {"index": self.envelope, "utilisation": self.utilisation,
                "active": self.where.to_dict(envelopes),
                "saving_per_percent": self.saving_per_percent}


@dataclass(frozen=True)
class OptimalResult:
    objective: str
    tolerances: np.ndarray  # (N,) SI
    group_tolerances: np.ndarray  # (G,) SI
    joint_costs: np.ndarray | None  # (N,), min-cost only
    total_cost: float | None
    utilisation: float
    envelopes: list[EnvelopeShadow]
    at_bound: dict[str, str]  # group -> "lower" | "upper" for process limits that bind

    def to_dict(self, joint_names, envelopes) -> dict:
        def by_joint(values):
            return dict(zip(joint_names, np.asarray(values).tolist(), strict=True))

        return {"objective": self.objective,
                "costs": None if self.joint_costs is None else by_joint(self.joint_costs),
                "total_cost": self.total_cost, "at_bound": self.at_bound,
                "envelopes": [e.to_dict(envelopes) for e in self.envelopes],
                "tolerances": by_joint(self.tolerances), "utilisation": self.utilisation}


def min_cost(allocator: Allocator, costs: list[CostModel], bounds: Bounds,
             working_set: bool = True) -> OptimalResult:
    """Minimise the sum over joints of C_g(t_g) subject to every envelope and the bounds."""
    sizes = np.array([len(m) for m in allocator.groups.members])
    d, tau, limits = _program(allocator, bounds)
    ref = _start(bounds, d)

    def total(x):
        with np.errstate(over="ignore", under="ignore"):  # judged as inf or 0 below
            return sum(sizes[g] * float(costs[g].value(d[g] * x[g])) for g in range(len(costs)))

    for _ in range(RENORMALISE):  # the solver sees the objective in units of its optimum
        reference = abs(total(ref))
        if not np.isfinite(reference) or reference == 0:
            raise InputError("allocation.costs", f"the costs are {reference:g} at tolerances "
                             f"{_listing(d * ref)}: rescale their coefficients")
        terms = [sizes[g] * cost_expression(costs[g], tau[g], d[g], ref[g])
                 for g in range(len(costs))]
        objective = cp.Minimize(cp.sum(cp.hstack(terms)) / reference)
        per_envelope = allocator.solve_program(objective, tau, allocator.P * d, limits,
                                               "min-cost", working_set)
        found = np.maximum(tau.value, 1e-300)
        if abs(total(found)) >= 0.5 * reference:
            break
        ref = found
    result = _result("min-cost", allocator, d, tau, bounds, per_envelope, reference)
    if not result.at_bound and max(e.utilisation for e in result.envelopes) < 1 - ACTIVE:
        raise SolverError("no envelope and no process limit is active at the min-cost "
                          "solution, so it is not the optimum (every cost falls as tolerances "
                          "loosen): the costs are too flat or too steep for the solver here; "
                          "rescale their coefficients")
    group_costs = np.array([float(costs[g].value(result.group_tolerances[g]))
                            for g in range(len(costs))])
    joint_costs = allocator.P @ group_costs
    return OptimalResult(**{**result.__dict__, "joint_costs": joint_costs,
                            "total_cost": float(joint_costs.sum())})


def max_volume(allocator: Allocator, weights: np.ndarray, bounds: Bounds,
               working_set: bool = True) -> OptimalResult:
    """Maximise sum_j w_j log t_j: the largest (weighted) box of joint errors that fits.

    Solved as a weighted geometric mean (second-order cones), which has the same optimum and
    is robust where Clarabel's exponential cone is not.
    """
    sizes = np.array([len(m) for m in allocator.groups.members])
    d, tau, limits = _program(allocator, bounds)
    with warnings.catch_warnings():  # cvxpy notes that geo_mean uses SOCs: that is the point
        warnings.simplefilter("ignore", UserWarning)
        objective = cp.Maximize(cp.geo_mean(tau, p=list(weights * sizes)))
        per_envelope = allocator.solve_program(objective, tau, allocator.P * d, limits,
                                               "max-volume", working_set)
    return _result("max-volume", allocator, d, tau, bounds, per_envelope, None)


def _program(allocator: Allocator, bounds: Bounds):
    """Scales d, the scaled variable tau, and its process-limit constraints."""
    _check_bounds(allocator, bounds)
    d = _scales(allocator, bounds)
    tau = cp.Variable(len(d), nonneg=True)
    constraints = []
    lower, upper = bounds.lower / d, bounds.upper / d
    if np.any(lower > 0):
        constraints.append(tau >= lower)
    finite = np.isfinite(upper)
    if np.any(finite):
        constraints.append(tau[np.flatnonzero(finite)] <= upper[finite])
    return d, tau, constraints


def _scales(allocator: Allocator, bounds: Bounds) -> np.ndarray:
    """The largest tolerance of each group alone (or its upper bound, if that is smaller)."""
    d = np.empty(len(allocator.groups.names))
    free = set(allocator.unconstrained_groups())
    for g in range(len(d)):
        alone = np.inf if g in free else allocator.closed_form_ray(np.eye(len(d))[g])[0]
        d[g] = min(alone, bounds.upper[g])
    return d


def _start(bounds: Bounds, d: np.ndarray) -> np.ndarray:
    """A representative tau for normalising the objective: half way, within the bounds."""
    return np.clip(0.5 * np.ones(len(d)), bounds.lower / d, bounds.upper / d)


def _result(objective, allocator, d, tau, bounds, per_envelope, cost_unit) -> OptimalResult:
    group_t = d * np.maximum(tau.value, 0.0)
    t = allocator.t0 + allocator.P @ group_t
    shadows = []
    worst = 0.0
    for i, (envelope, A) in enumerate(zip(allocator.envelopes, allocator.rows, strict=True)):
        values, rows = envelope.utilisation(A, t, allocator.semantics)
        m = int(np.argmax(values))
        worst = max(worst, float(values[m]))
        dual = sum(float(np.sum(c.dual_value)) for c in per_envelope[i])
        saving = 0.01 * dual * cost_unit if cost_unit is not None else 0.0
        shadows.append(EnvelopeShadow(i, float(values[m]),
                                      allocator.active(i, int(rows[m]), m), saving))
    if worst > 1 + AGREEMENT:
        raise SolverError(f"the {objective} solution overruns an envelope (utilisation "
                          f"{worst:.9g}); the solver's accuracy is not enough here")
    at_bound = {}
    for g, name in enumerate(allocator.groups.names):
        if bounds.lower[g] > 0 and group_t[g] <= bounds.lower[g] * (1 + ACTIVE):
            at_bound[name] = "lower"
        elif np.isfinite(bounds.upper[g]) and group_t[g] >= bounds.upper[g] * (1 - ACTIVE):
            at_bound[name] = "upper"
    return OptimalResult(objective, t, group_t, None, None, worst, shadows, at_bound)


def _check_bounds(allocator: Allocator, bounds: Bounds) -> None:
    free = [g for g in allocator.unconstrained_groups() if not np.isfinite(bounds.upper[g])]
    if free:
        raise allocator.unbounded_error(free, "give them an upper bound in allocation.bounds, "
                                              "or an envelope they move")
    t_min = allocator.t0 + allocator.P @ bounds.lower
    worst, active = allocator.utilisation(t_min)
    if worst <= 1:
        return
    envelope = allocator.envelopes[active.envelope]
    A = allocator.rows[active.envelope][[active.configuration]]
    shares = []
    for j in np.flatnonzero(t_min):
        alone = np.zeros_like(t_min)
        alone[j] = t_min[j]
        shares.append((envelope.utilisation(A, alone, allocator.semantics)[0][0], j))
    names = [f"{allocator.robot.joint_names[j]} ({share:.3g})"
             for share, j in sorted(shares, reverse=True)[:3]]
    raise InfeasibleError(
        f"the lower bounds alone overrun envelope {active.envelope} ({envelope.label}): "
        f"utilisation {worst:.4g} at sample {active.configuration}; the largest shares are "
        f"{', '.join(names)}. Lower those bounds or loosen the envelope")


def _listing(t: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.3g}" for v in t) + "]"
