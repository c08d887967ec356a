"""Cost-optimal (the paper's case 3) and maximum-volume allocations, as convex programs.

The variable is one tolerance per group, t = t0 + P (d * tau), with d the largest tolerance
each group could take alone, so the solver sees tau in (0, 1]. Every solution is checked
against the numeric utilisation at every configuration.

Certification solves the same program again and again over configurations it only appends
to: a `Warm` carries one solve's end to the next (its working sets, its optimum as the
objective's reference, the form that passed its certificate), so that each round compiles
one or two cone programs where it compiled four.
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

__all__ = ["EnvelopeShadow", "OptimalResult", "Warm", "max_volume", "min_cost"]

RENORMALISE = 6  # re-solves with the objective rescaled at the last solution
# ... until the solution moves less than this (|log| of each tau against the reference):
# the rescaling only conditions the solver (its answer is judged by its certificate), and a
# reference within 10 % of the optimum conditions it as well as one at it (measured: the
# re-solve then moves the PUMA's tolerances by 1e-7 relative, at the solver's accuracy).
SETTLED = 0.1


@dataclass
class Warm:
    """Where the last solve ended, for the next over the same configurations and more: its
    configurations Q (a later solve resumes only if its own begin with them, so that indices
    still name the same ones), each envelope's working set, the optimum's group tolerances x
    and the form whose answer passed its certificate ("clarabel", "ipopt-log", "ipopt").

    Resuming changes where the solve starts, not what it accepts: the working set still
    grows until every configuration is met, the objective is still rescaled until its
    reference sits at the optimum, and the answer must still pass its certificate."""

    Q: np.ndarray | None = None
    working: list[np.ndarray] | None = None
    x: np.ndarray | None = None
    form: str | None = None

    def applies(self, allocator: Allocator) -> bool:
        """Whether `allocator`'s configurations begin with the last solve's."""
        Q = allocator.Q
        return (self.x is not None and len(self.Q) <= len(Q)
                and np.array_equal(Q[:len(self.Q)], self.Q))

    def keep(self, allocator: Allocator, working, x: np.ndarray, form: str) -> None:
        self.Q, self.working, self.x, self.form = allocator.Q, working, x, form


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
             working_set: bool = True, warm: Warm | None = None) -> OptimalResult:
    """Minimise the sum over joints of C_g(t_g) subject to every envelope and the bounds.

    Solved as a cone program (Clarabel) with the objective in units of its slope; the answer
    must pass its certificate (`synthesis.certificate`: feasibility at every row, KKT to
    1e-6). One that does not is solved again in log variables (IPOPT); refused, with both
    certificates' residuals, if neither passes. With `warm` (updated in place), the solve
    starts where the last one over the leading configurations ended.
    """
    sizes = np.array([len(m) for m in allocator.groups.members])
    d, tau, limits = _program(allocator, bounds)
    last = warm if warm is not None and warm.applies(allocator) else Warm()
    working = _working(allocator, allocator.P * d, last) if working_set else None

    def gradient(x):  # grad f
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):
            return np.array([sizes[g] * float(costs[g].slope(x[g]))
                             for g in range(len(costs))])

    def slope_at(x):  # the objective's slope in log-scaled units, x * grad f, summed
        with np.errstate(over="ignore", invalid="ignore"):
            return float(np.sum(np.abs(x * gradient(x))))

    def cone_solve():
        ref = _start(bounds, d) if last.x is None else _resume(last.x, bounds, d)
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
                                                   "min-cost", working_set, working)
            found = np.clip(tau.value, 0.0, None)
            moved = np.abs(np.log(np.maximum(found, 1e-300) / ref))
            ref = np.maximum(found, 1e-12)
            if moved.max() < SETTLED:  # the objective's scale was set near the optimum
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
                                         gradient, d, bounds, True, last)
    if warm is not None:
        warm.keep(allocator, working, x, certificate.solver)
    result = _result("min-cost", allocator, x, bounds, certificate, savings)
    group_costs = np.array([float(costs[g].value(x[g])) for g in range(len(costs))])
    joint_costs = allocator.P @ group_costs
    return OptimalResult(**{**result.__dict__, "joint_costs": joint_costs,
                            "total_cost": float(joint_costs.sum())})


def max_volume(allocator: Allocator, weights: np.ndarray, bounds: Bounds,
               working_set: bool = True, warm: Warm | None = None) -> OptimalResult:
    """Maximise sum_j w_j log t_j: the largest (weighted) box of joint errors that fits.

    Solved as a weighted geometric mean (second-order cones), which has the same optimum and
    is robust where Clarabel's exponential cone is not; certified like `min_cost`, and solved
    again in log variables, where the objective is linear, when the certificate fails;
    `warm` as for `min_cost`.
    """
    sizes = np.array([len(m) for m in allocator.groups.members])
    p = np.asarray(weights, dtype=float) * sizes
    d, tau, limits = _program(allocator, bounds)
    last = warm if warm is not None and warm.applies(allocator) else Warm()
    working = _working(allocator, allocator.P * d, last) if working_set else None

    def cone_solve():
        with warnings.catch_warnings():  # cvxpy notes that geo_mean uses SOCs: the point
            warnings.simplefilter("ignore", UserWarning)
            objective = cp.Maximize(cp.geo_mean(tau, p=list(p)))
            allocator.solve_program(objective, tau, allocator.P * d, limits, "max-volume",
                                    working_set, working)
        return d * np.clip(tau.value, 0.0, None), None

    def log_objective(at):  # linear in the log variables: one scale fits everywhere
        return (lambda x: -sum(p[g] * ca.log(x[g] / d[g]) for g in range(len(p))) / p.sum(),
                1.0)

    def gradient(x):  # grad of -sum p log x
        with np.errstate(divide="ignore"):
            return -p / x

    x, certificate, _ = _certified(allocator, "max-volume", cone_solve, log_objective,
                                   gradient, d, bounds, False, last)
    if warm is not None:
        warm.keep(allocator, working, x, certificate.solver)
    return _result("max-volume", allocator, x, bounds, certificate, None)


FORMS = ("clarabel", "ipopt-log", "ipopt")  # the program's solver forms, in the order tried
_FORM_NAMES = {"clarabel": "the cone program", "ipopt-log": "IPOPT in log variables",
               "ipopt": "IPOPT in linear variables"}


def _certified(allocator, objective, cone_solve, log_objective, gradient, d, bounds,
               zero_allowed, last: Warm):
    """The first answer that passes its certificate: the cone program's, else IPOPT's in log
    variables, else IPOPT's in linear ones (each re-solved with the objective rescaled at its
    last answer, as the cone program is): (group tolerances, certificate, first-order saving
    per envelope loosened by 1 %). Resuming (`last`), the form that passed last is tried
    first, from the last optimum: a problem whose cone answer misses its certificate (costs
    flat over many orders of magnitude) goes to IPOPT at once in every later round."""
    tried = []
    order = sorted(FORMS, key=lambda form: form != last.form)  # stable: else as listed
    start = _start(bounds, d) * d if last.x is None else last.x
    for form in order:
        if form == "clarabel":
            try:
                x, savings = cone_solve()
            except (SolverError, InfeasibleError, UnboundedError) as exc:  # bounded, feasible
                tried.append(exc)
                continue
            certificate = certify_optimum(allocator, x, gradient(x), bounds, d, form,
                                          zero_allowed)
            if certificate.passed:
                return x, certificate, savings
            tried.append(certificate)
            start = x  # IPOPT from the cone's answer
            continue
        x, found = np.maximum(start, d * FLOOR), None
        for _ in range(RENORMALISE):
            builder, scale = log_objective(x)
            try:
                answer, multipliers = solve_in_logs(allocator, builder, d, bounds, x,
                                                    form == "ipopt-log")
            except SolverError as exc:
                found = exc
                break
            found = certify_optimum(allocator, answer, gradient(answer), bounds, d, form,
                                    zero_allowed)
            if found.passed:
                return answer, found, 0.02 * scale * multipliers
            moved = float(np.max(np.abs(np.log(np.maximum(answer, 1e-300) / x))))
            x = np.maximum(answer, d * FLOOR)
            if moved < 1e-6:
                break
        tried.append(found)
        start = _start(bounds, d) * d  # the next form from the middle of the box
    reasons = "; ".join(t.describe() if isinstance(t, Certificate) else str(t) for t in tried)
    forms = ", then ".join(_FORM_NAMES[form] for form in order)
    raise SolverError(f"no form of the {objective} program gives an answer that passes its "
                      f"certificate ({forms}): {reasons}")


def _working(allocator: Allocator, T: np.ndarray, last: Warm) -> list[np.ndarray]:
    """Each envelope's working set to start from: its seeds, and resuming, the last solve's
    set and the configurations that its optimum violates (certification's new ones)."""
    working = [allocator.seeds(i, T) for i in range(len(allocator.envelopes))]
    if last.working is not None:
        working = [np.union1d(w, old) for w, old in zip(working, last.working, strict=True)]
        allocator.grow(working, allocator.t0 + allocator.P @ last.x)
    return working


def _resume(x: np.ndarray, bounds: Bounds, d: np.ndarray) -> np.ndarray:
    """The objective's first reference when resuming: the last optimum, as tau, within the
    bounds (and off 0, as each later reference is)."""
    return np.maximum(np.clip(x / d, bounds.lower / d, bounds.upper / d), 1e-12)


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
