"""Cost-optimal (the paper's case 3) and maximum-volume allocations, as convex programs.

The variable is one tolerance per group, t = t0 + P (d * tau), with d the largest tolerance
each group could take alone, so the solver sees tau in (0, 1]. Every solution is checked
against the numeric utilisation at every configuration.
"""

import warnings
from dataclasses import dataclass

import casadi as ca
import cvxpy as cp
import numpy as np

from ..errors import InfeasibleError, SolverError, UnboundedError, doubt
from ..model.costs import CostModel
from ..model.groups import Bounds
from .allocator import Active, Allocator
from .certificate import ACTIVE, Certificate, certify_optimum
from .cost_expressions import casadi_cost_change, cost_expression
from .log_program import FLOOR, solve_in_logs

__all__ = ["EnvelopeShadow", "OptimalResult", "max_volume", "min_cost"]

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
    certificate: Certificate  # its proof: feasibility and KKT residuals, and the solver

    def to_dict(self, joint_names, envelopes) -> dict:
        def by_joint(values):
            return dict(zip(joint_names, np.asarray(values).tolist(), strict=True))

        return {"objective": self.objective,
                "costs": None if self.joint_costs is None else by_joint(self.joint_costs),
                "total_cost": self.total_cost, "at_bound": self.at_bound,
                "envelopes": [e.to_dict(envelopes) for e in self.envelopes],
                "tolerances": by_joint(self.tolerances), "utilisation": self.utilisation,
                "certificate": self.certificate.to_dict()}


def min_cost(allocator: Allocator, costs: list[CostModel], bounds: Bounds,
             working_set: bool = True) -> OptimalResult:
    """Minimise the sum over joints of C_g(t_g) subject to every envelope and the bounds.

    Solved as a cone program (Clarabel) with the objective in units of its slope; the answer
    must pass its certificate (`synthesis.certificate`: feasibility at every row, KKT to
    1e-6). One that does not is solved again in log variables (IPOPT); refused, with both
    certificates' residuals, if neither passes.
    """
    sizes = np.array([len(m) for m in allocator.groups.members])
    d, tau, limits = _program(allocator, bounds)

    def gradient(x):  # grad f
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):
            return np.array([sizes[g] * float(costs[g].slope(x[g]))
                             for g in range(len(costs))])

    def slope_at(x):  # the objective's slope in log-scaled units, x * grad f, summed
        with np.errstate(over="ignore", invalid="ignore"):
            return float(np.sum(np.abs(x * gradient(x))))

    def cone_solve():
        ref = _start(bounds, d)
        for _ in range(RENORMALISE):  # the solver sees the objective in units of its slope
            slope = slope_at(d * ref)
            if not np.isfinite(slope) or slope == 0:
                raise SolverError(f"the costs' slope is {slope:g} at tolerances "
                                  f"{_listing(d * ref)}")
            terms = [sizes[g] * (cost_expression(costs[g], tau[g], d[g], ref[g])
                                 - float(costs[g].value(d[g] * ref[g])))
                     for g in range(len(costs))]
            objective = cp.Minimize(cp.sum(cp.hstack(terms)) / slope)
            per_envelope = allocator.solve_program(objective, tau, allocator.P * d, limits,
                                                   "min-cost", working_set)
            found = np.clip(tau.value, 0.0, None)
            moved = np.abs(np.log(np.maximum(found, 1e-300) / ref))
            ref = np.maximum(found, 1e-12)
            if moved.max() < 1e-3:  # the objective's scale was set where the optimum is
                break
        return d * found, 0.01 * slope * _duals(per_envelope)

    def log_objective(at):
        """The objective less its value at `at`, in units of its slope there."""
        scale = slope_at(at)
        if not (np.isfinite(scale) and scale > 0):
            scale = abs(_total(costs, sizes, at)) or 1.0

        def objective(x):
            return sum(sizes[g] * casadi_cost_change(costs[g], x[g], float(at[g]), scale)
                       for g in range(len(costs)))

        return objective, scale

    x, certificate, savings = _certified(allocator, "min-cost", cone_solve, log_objective,
                                         gradient, d, bounds, zero_allowed=True)
    result = _result("min-cost", allocator, x, bounds, certificate, savings)
    group_costs = np.array([float(costs[g].value(x[g])) for g in range(len(costs))])
    joint_costs = allocator.P @ group_costs
    return OptimalResult(**{**result.__dict__, "joint_costs": joint_costs,
                            "total_cost": float(joint_costs.sum())})


def max_volume(allocator: Allocator, weights: np.ndarray, bounds: Bounds,
               working_set: bool = True) -> OptimalResult:
    """Maximise sum_j w_j log t_j: the largest (weighted) box of joint errors that fits.

    Solved as a weighted geometric mean (second-order cones), which has the same optimum and
    is robust where Clarabel's exponential cone is not; certified like `min_cost`, and solved
    again in log variables, where the objective is linear, when the certificate fails.
    """
    sizes = np.array([len(m) for m in allocator.groups.members])
    p = np.asarray(weights, dtype=float) * sizes
    d, tau, limits = _program(allocator, bounds)

    def cone_solve():
        with warnings.catch_warnings():  # cvxpy notes that geo_mean uses SOCs: the point
            warnings.simplefilter("ignore", UserWarning)
            objective = cp.Maximize(cp.geo_mean(tau, p=list(p)))
            allocator.solve_program(objective, tau, allocator.P * d, limits, "max-volume",
                                    working_set)
        return d * np.clip(tau.value, 0.0, None), None

    def log_objective(at):  # linear in the log variables: one scale fits everywhere
        return (lambda x: -sum(p[g] * ca.log(x[g] / d[g]) for g in range(len(p))) / p.sum(),
                1.0)

    def gradient(x):  # grad of -sum p log x
        with np.errstate(divide="ignore"):
            return -p / x

    x, certificate, _ = _certified(allocator, "max-volume", cone_solve, log_objective,
                                   gradient, d, bounds, zero_allowed=False)
    return _result("max-volume", allocator, x, bounds, certificate, None)


def _certified(allocator, objective, cone_solve, log_objective, gradient, d, bounds,
               zero_allowed):
    """The first answer that passes its certificate: the cone program's, else IPOPT's in log
    variables, else IPOPT's in linear ones (each re-solved with the objective rescaled at its
    last answer, as the cone program is): (group tolerances, certificate, first-order saving
    per envelope loosened by 1 %)."""
    tried = []
    start = _start(bounds, d) * d
    try:
        x, savings = cone_solve()
        certificate = certify_optimum(allocator, x, gradient(x), bounds, d, "clarabel",
                                      zero_allowed)
        if certificate.passed:
            return x, certificate, savings
        tried.append(certificate)
        start = x
    except (SolverError, InfeasibleError, UnboundedError) as exc:  # bounded and feasible
        tried.append(exc)
    for logs, name in ((True, "ipopt-log"), (False, "ipopt")):
        x, last = np.maximum(start, d * FLOOR), None
        for _ in range(RENORMALISE):
            builder, scale = log_objective(x)
            try:
                found, multipliers = solve_in_logs(allocator, builder, d, bounds, x, logs)
            except SolverError as exc:
                last = exc
                break
            last = certify_optimum(allocator, found, gradient(found), bounds, d, name,
                                   zero_allowed)
            if last.passed:
                return found, last, 0.02 * scale * multipliers
            moved = float(np.max(np.abs(np.log(np.maximum(found, 1e-300) / x))))
            x = np.maximum(found, d * FLOOR)
            if moved < 1e-6:
                break
        tried.append(last)
        start = _start(bounds, d) * d  # the next form from the middle of the box
    reasons = "; ".join(t.describe() if isinstance(t, Certificate) else str(t) for t in tried)
    raise SolverError(f"no form of the {objective} program gives an answer that passes its "
                      f"certificate (the cone program, then IPOPT in log and in linear "
                      f"variables): {reasons}")


def _duals(per_envelope) -> np.ndarray:
    """Per envelope, the sum of its constraints' duals."""
    return np.array([sum(float(np.sum(c.dual_value)) for c in constraints)
                     for constraints in per_envelope])


def _total(costs, sizes, x) -> float:
    with np.errstate(over="ignore", under="ignore"):
        total = sum(sizes[g] * float(costs[g].value(x[g])) for g in range(len(costs)))
    return total if np.isfinite(total) else 0.0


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


def _result(objective, allocator, group_t, bounds, certificate, savings) -> OptimalResult:
    """The result at group tolerances `group_t`; `savings` per envelope (min-cost) or None."""
    t = allocator.t0 + allocator.P @ group_t
    shadows = []
    worst = 0.0
    for i, (envelope, A) in enumerate(zip(allocator.envelopes, allocator.rows, strict=True)):
        values, rows = envelope.utilisation(A, t, allocator.semantics)
        m = int(np.argmax(values))
        worst = max(worst, float(values[m]))
        saving = float(savings[i]) if savings is not None else 0.0
        shadows.append(EnvelopeShadow(i, float(values[m]),
                                      allocator.active(i, int(rows[m]), m), saving))
    at_bound = {}
    for g, name in enumerate(allocator.groups.names):
        if bounds.lower[g] > 0 and group_t[g] <= bounds.lower[g] * (1 + ACTIVE):
            at_bound[name] = "lower"
        elif np.isfinite(bounds.upper[g]) and group_t[g] >= bounds.upper[g] * (1 - ACTIVE):
            at_bound[name] = "upper"
    if len(at_bound) == len(group_t) and set(at_bound.values()) == {"upper"} \
            and worst < 1 - ACTIVE:
        doubt("envelopes", f"no envelope limits the {objective} optimum: every group's "
                           f"tolerance is on its upper bound (allocation.bounds), and the "
                           f"envelopes are used at most {worst:.3g} of the way; are their sizes "
                           f"in the unit meant? (a bare number is SI: 0.1 is 0.1 m)")
    return OptimalResult(objective, t, group_t, None, None, worst, shadows, at_bound,
                         certificate)


def _check_bounds(allocator: Allocator, bounds: Bounds) -> None:
    """Refuse a group that moves no envelope and has no upper bound, note one that has one
    (it sits on it, whatever the envelopes), and refuse lower bounds that alone overrun."""
    free = allocator.unconstrained_groups()
    unbounded = [g for g in free if not np.isfinite(bounds.upper[g])]
    if unbounded:
        raise allocator.unbounded_error(unbounded, "give them an upper bound in "
                                                   "allocation.bounds, or an envelope they move")
    for g in free:
        name = allocator.groups.names[g]
        joints = ", ".join(allocator.robot.joint_names[j] for j in allocator.groups.members[g])
        doubt(f"allocation.bounds.{name}", f"joints {joints} move no envelope at any sampled "
                                           f"configuration, so group {name!r} sits on this "
                                           "upper bound, which alone sets its tolerance; add "
                                           "an envelope they move, or hold them at "
                                           "allocation.fixed")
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
