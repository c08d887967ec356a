"""The cost trade-off curve: the minimum cost as one envelope's size sweeps.

An envelope's size s is its largest limit; scaling it to s scales every limit by the same
factor (a 1 x 1 x 2 mm prism at s = 4 mm is 2 x 2 x 4 mm). Its scaled rows are the
Jacobian's divided by the limits, and every piece of its constraint (a row, a sign vertex, a
norm) is homogeneous of degree 1 in them, so with lambda = s / s_ref

    g_ref(t) <= lambda    (g_ref: the envelope's utilisation at the reference size s_ref)

is the envelope at size s. The min-cost program (`objectives.min_cost`'s: minimise
sum_j C_j(t_j) subject to every envelope at every configuration and the process limits) is
built with lambda a cvxpy Parameter on the right-hand side: affine in the parameter, so
DPP, and cvxpy canonicalises it once and each step only refills the numbers before Clarabel
solves it again (Clarabel takes no warm start through cvxpy). The cost does not depend on
lambda. The program holds a working set of configurations (each envelope's worst along each
group and all together), shared by every step and only ever grown: after each solve the
answer is checked at every configuration in one vectorised pass, the violated ones join the
set and the program is compiled again (`compilations` counts it). A program over a subset
of the rows is a relaxation, so its optimum, feasible on every row, is the optimum.

Continuous cost models only: a catalogue allocation's optimum is a step function of the
size (a choice holds until an envelope breaks it), with no slope; it is refused, to be
solved at each size instead.

Each point is certified at its size (`certificate.certify_optimum`: feasibility at every row,
KKT to 1e-6); one that fails is solved again by `objectives.min_cost` (the cone program with
its renormalised objective, then IPOPT). The curve's slope there is the swept envelope's dual:
with y_i the multipliers of its constraints (objective in units of sigma),

    dC/ds = -sigma sum_i y_i / s_ref,

non-positive: a larger envelope relaxes every constraint, so the minimum cost never rises
as s grows. A step where even the fixed tolerances and lower bounds overrun is recorded as
infeasible, not raised (every step, when they overrun at the largest size); one that no
solver form certifies, as failed.
"""

import copy
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import cvxpy as cp
import numpy as np

from ..errors import InfeasibleError, InputError, SolverError, ToldesignError, UnboundedError
from ..model.envelopes import Envelope
from ..units import to_si
from .allocator import WORKING_SET_ROUNDS, Active, Allocator, solve
from .certificate import ACTIVE, certify_optimum
from .constraints import envelope_constraints
from .cost_expressions import cost_expression
from .objectives import _scales as alone_scales
from .objectives import min_cost

if TYPE_CHECKING:
    from ..model.problem import Problem

__all__ = ["MAX_STEPS", "ParetoCurve", "ParetoPoint", "envelope_size", "envelope_sizes",
           "pareto_curve", "sweep_sizes"]

MAX_STEPS = 200  # points of one sweep: each is a cone solve over every configuration
PARAMETRIC = "clarabel-parametric"  # the solver form of a point the one program solved


@dataclass(frozen=True)
class ParetoPoint:
    """The min-cost allocation with the swept envelope at one size."""

    size: float  # SI: the swept envelope's largest limit
    status: str  # "optimal" | "infeasible" | "failed"
    total_cost: float | None = None
    group_tolerances: np.ndarray | None = None  # (G,) SI
    tolerances: np.ndarray | None = None  # (N,) SI
    utilisations: np.ndarray | None = None  # (E,) each envelope's worst, at this size
    active: Active | None = None  # the most utilised envelope, its row and configuration
    binding: tuple[int, ...] = ()  # envelopes at utilisation >= 1 - ACTIVE
    slope: float | None = None  # d total_cost / d size, cost units per m or rad
    solver: str | None = None  # PARAMETRIC, or the fallback form that certified it
    message: str = ""  # why a point is infeasible or failed

    def to_dict(self, joint_names, group_names, envelopes) -> dict:
        def named(names, values):
            return None if values is None else dict(zip(names, values.tolist(), strict=True))

        return {"size": self.size, "status": self.status, "total_cost": self.total_cost,
                "group_tolerances": named(group_names, self.group_tolerances),
                "tolerances": named(joint_names, self.tolerances),
                "utilisations": (None if self.utilisations is None
                                 else self.utilisations.tolist()),
                "active": None if self.active is None else self.active.to_dict(envelopes),
                "binding": list(self.binding), "slope": self.slope, "solver": self.solver,
                "message": self.message}


@dataclass(frozen=True)
class ParetoCurve:
    """A problem's minimum cost at each size of one envelope (`pareto_curve`)."""

    problem: "Problem"
    envelope: int
    semantics: str
    points: list[ParetoPoint]
    compilations: int  # programs built: one, and one more each time the working set grew

    @property
    def unit(self) -> str:
        """The swept envelope's SI unit: "m" (prism, sphere) or "rad"."""
        return _unit(self.problem.envelopes[self.envelope])

    def to_dict(self) -> dict:
        p = self.problem
        names, groups = p.robot.joint_names, p.allocation.groups.names
        e = p.envelopes[self.envelope]
        return {"problem": p.name, "envelope": self.envelope, "label": e.label,
                "unit": self.unit, "nominal_size": envelope_size(e),
                "semantics": self.semantics, "configurations": p.size,
                "compilations": self.compilations,
                "points": [q.to_dict(names, groups, p.envelopes) for q in self.points]}


def envelope_size(envelope: Envelope) -> float:
    """An envelope's size: its largest limit, SI (m or rad)."""
    return float(max(envelope.limits))


def sweep_sizes(envelope: Envelope, start, stop, steps: int, log: bool = False) -> np.ndarray:
    """`steps` sizes from `start` to `stop` (quantities in the envelope's unit, "0.5 mm",
    "0.1 deg", or SI), evenly spaced, or geometrically with `log`; InputError naming
    `from`, `to` or `steps`."""
    ends = [_size(envelope, start, "from"), _size(envelope, stop, "to")]
    if not ends[0] < ends[1]:
        raise InputError("to", f"must be above the sweep's start, from ({ends[1]:g} <= "
                               f"{ends[0]:g} SI)")
    if isinstance(steps, bool) or not isinstance(steps, int) or not 2 <= steps <= MAX_STEPS:
        raise InputError("steps", f"must be an integer from 2 to {MAX_STEPS}, got {steps!r}")
    return (np.geomspace if log else np.linspace)(ends[0], ends[1], steps)


def envelope_sizes(problem: "Problem", envelope: int, start, stop, steps: int,
                   log: bool = False) -> np.ndarray:
    """`sweep_sizes` for the problem's envelope of index `envelope`; InputError naming
    `envelope` for an index out of range."""
    count = len(problem.envelopes)
    if isinstance(envelope, bool) or not isinstance(envelope, int) or not 0 <= envelope < count:
        raise InputError("envelope", f"no envelope {envelope!r}; the problem's are 0 to "
                                     f"{count - 1}")
    return sweep_sizes(problem.envelopes[envelope], start, stop, steps, log)


def pareto_curve(problem: "Problem", envelope: int, sizes, semantics=None) -> ParetoCurve:
    """The minimum cost of the problem's min-cost allocation with envelope `envelope` at
    each of `sizes` (its largest limit, SI or quantities; the others keep their ratios).

    One DPP program, min sum_j C_j(t_j) s.t. g_e(t) <= 1 for every other envelope e and
    g_ref(t) <= lambda = s / s_ref for the swept one, solved once per size; see the module.

    Raises
    ------
    InputError
        Not a min-cost allocation, or one with catalogues; an envelope index out of range; a
        size that is not a positive quantity of the envelope's kind; more than MAX_STEPS
        sizes.
    UnboundedError
        A group moves no envelope and has no upper bound (at every size alike).
    """
    from .inverse import allocator as problem_allocator

    setup = problem.allocation
    if setup.objective != "min-cost":
        raise InputError("objective", f"the cost trade-off needs objective = 'min-cost' in "
                                      f"[allocation], not {setup.objective!r}")
    if setup.catalogues is not None:
        raise InputError("allocation.catalogues", "the cost trade-off sweeps continuous cost "
                                                  "models; a catalogue's optimum is a step "
                                                  "function of the envelope's size, with no "
                                                  "slope: solve the problem at each size")
    if isinstance(envelope, bool) or not isinstance(envelope, int) or not (
            0 <= envelope < len(problem.envelopes)):
        raise InputError("envelope", f"no envelope {envelope!r}; the problem's are 0 to "
                                     f"{len(problem.envelopes) - 1}")
    swept = problem.envelopes[envelope]
    sizes = _sizes(swept, sizes)
    nominal = envelope_size(swept)
    s_ref = float(np.exp(np.mean(np.log(sizes))))  # the solver's variables near 1 mid-sweep
    # the allocator at the largest size: fixed tolerances and lower bounds that overrun there
    # overrun at every size (the utilisation falls as the envelope grows)
    try:
        base = problem_allocator(problem, semantics)
    except InfeasibleError:  # they overrun at the file's size: judged at each size below
        base = Allocator(problem.robot, problem.configurations, problem.envelopes,
                         setup.groups, problem.semantics(semantics)).with_groups(setup.groups,
                                                                                  setup.fixed)
    largest = resized(base, envelope, sizes.max() / nominal)
    reference = resized(largest, envelope, s_ref / sizes.max())
    if largest.utilisation(largest.t0 + largest.P @ setup.bounds.lower)[0] > 1:
        # the fixed tolerances and lower bounds overrun at the largest size, so at every one
        return ParetoCurve(problem, envelope, str(reference.semantics),
                           [ParetoPoint(float(s), "infeasible", message=_why_infeasible(
                               resized(reference, envelope, s / s_ref), setup.bounds))
                            for s in sizes], 0)
    free = [g for g in reference.unconstrained_groups() if not np.isfinite(setup.bounds.upper[g])]
    if free:
        raise reference.unbounded_error(free, "give them an upper bound in allocation.bounds, "
                                              "or an envelope they move")
    program = _Program(reference, envelope, list(setup.costs), setup.bounds, largest)
    points = [program.point(float(s), float(s / s_ref)) for s in sizes]
    return ParetoCurve(problem, envelope, str(reference.semantics), points,
                       program.compilations)


def resized(allocator: Allocator, envelope: int, factor: float) -> Allocator:
    """The allocator with envelope `envelope`'s limits scaled by `factor` (its rows and
    their magnitude divided by it); the Jacobians are not recomputed."""
    out = copy.copy(allocator)
    e = allocator.envelopes[envelope]
    limits = tuple(v * factor for v in e.limits)
    out.envelopes = [replace(e, limits=limits, label=f"{e.label} x {factor:.6g}")
                     if i == envelope else other for i, other in enumerate(allocator.envelopes)]
    out.rows = [A / factor if i == envelope else A for i, A in enumerate(allocator.rows)]
    out.gains = [g / factor if i == envelope else g for i, g in enumerate(allocator.gains)]
    out.gain = max(out.gains, default=0.0)
    return out


class _Program:
    """The min-cost program with the swept envelope's bound a Parameter, over a working set
    of configurations that only grows: compiled when the set grows, else re-solved."""

    def __init__(self, reference: Allocator, envelope: int, costs, bounds, largest: Allocator):
        self.reference, self.envelope, self.costs, self.bounds = reference, envelope, costs, bounds
        G = len(costs)
        self.group_sizes = np.array([len(m) for m in reference.groups.members])
        # d: each group's largest tolerance alone at the largest size (an upper bound's if
        # smaller), so that tau = t / d lies in (0, 1] at every size
        self.d = alone_scales(largest, bounds)
        self.tau = cp.Variable(G, nonneg=True)
        self.bound = cp.Parameter(nonneg=True, value=1.0)
        ref = np.clip(np.full(G, 0.5), bounds.lower / self.d, bounds.upper / self.d)
        self.sigma = self.slope_at(self.d * ref)  # the objective in units of its slope there
        if not (np.isfinite(self.sigma) and self.sigma > 0):
            raise SolverError(f"the costs' slope is {self.sigma:g} at tolerances "
                              f"{(self.d * ref).tolist()}")
        terms = [self.group_sizes[g] * (cost_expression(costs[g], self.tau[g], self.d[g], ref[g])
                                        - float(costs[g].value(self.d[g] * ref[g])))
                 for g in range(G)]
        # the objective in units of its slope at the last point (a Parameter: DPP), so that
        # the solver's tolerances mean the same at every size
        self.weight = cp.Parameter(nonneg=True, value=1.0 / self.sigma)
        self.objective = cp.Minimize(cp.sum(cp.hstack(terms)) * self.weight)
        lower, upper = bounds.lower / self.d, bounds.upper / self.d
        self.limits = []
        if np.any(lower > 0):
            self.limits.append(self.tau >= lower)
        if np.any(np.isfinite(upper)):
            finite = np.flatnonzero(np.isfinite(upper))
            self.limits.append(self.tau[finite] <= upper[finite])
        self.T = reference.P * self.d
        # the worst configuration of each envelope along each group and all together
        directions = [reference.t0 + self.T[:, g] for g in range(G)]
        directions.append(reference.t0 + self.T.sum(axis=1))
        self.working = [np.unique([int(np.argmax(e.utilisation(A, t, reference.semantics)[0]))
                                   for t in directions])
                        for e, A in zip(reference.envelopes, reference.rows, strict=True)]
        self.compilations = 0
        self._build()

    def _build(self) -> None:
        """The program over the working set (cvxpy compiles it at its next solve)."""
        r = self.reference
        per_envelope = [envelope_constraints(e, A[w], r.semantics, self.T, r.t0, self.tau,
                                             self.bound if i == self.envelope else 1.0)
                        for i, (e, A, w) in enumerate(zip(r.envelopes, r.rows, self.working,
                                                          strict=True))]
        self.swept = per_envelope[self.envelope]
        self.problem = cp.Problem(self.objective, sum(per_envelope, []) + self.limits)
        if not self.problem.is_dcp(dpp=True):  # else cvxpy would recompile at every step
            raise SolverError("the cost trade-off's program is not DPP")
        self.compilations += 1

    def gradient(self, x: np.ndarray) -> np.ndarray:
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):
            return np.array([self.group_sizes[g] * float(c.slope(x[g]))
                             for g, c in enumerate(self.costs)])

    def slope_at(self, x: np.ndarray) -> float:
        with np.errstate(over="ignore", invalid="ignore"):
            return float(np.sum(np.abs(x * self.gradient(x))))

    def point(self, size: float, factor: float) -> ParetoPoint:
        """The optimum at `size` (= factor s_ref): the one program's, certified, else
        `min_cost`'s; infeasible and failed steps recorded."""
        at = resized(self.reference, self.envelope, factor)
        self.bound.value = factor
        for _ in range(WORKING_SET_ROUNDS):
            try:
                solve(self.problem, "cost trade-off")
            except InfeasibleError:  # so is the program over every configuration
                return ParetoPoint(size, "infeasible",
                                   message=_why_infeasible(at, self.bounds))
            except (SolverError, UnboundedError):
                break  # the fallback below says why, if it fails too
            x = self.d * np.clip(self.tau.value, 0.0, None)
            if not at.grow(self.working, at.t0 + at.P @ x):  # every configuration holds
                certificate = certify_optimum(at, x, self.gradient(x), self.bounds,
                                              alone_scales(at, self.bounds), PARAMETRIC,
                                              zero_allowed=True)
                if not certificate.passed:
                    break
                duals = sum(float(np.sum(c.dual_value)) for c in self.swept)
                slope = -duals / self.weight.value / (size / factor)
                self.weight.value = 1.0 / self.slope_at(x) if self.slope_at(x) > 0 else 1.0
                return self._optimal(at, size, x, slope, PARAMETRIC)
            self._build()
        try:
            result = min_cost(at, self.costs, self.bounds)
        except InfeasibleError as exc:
            return ParetoPoint(size, "infeasible", message=str(exc))
        except ToldesignError as exc:
            return ParetoPoint(size, "failed", message=str(exc))
        saving = result.envelopes[self.envelope].saving_per_percent  # per 1 % of the size
        return self._optimal(at, size, result.group_tolerances, -100 * saving / size,
                             result.certificate.solver)

    def _optimal(self, at: Allocator, size: float, x: np.ndarray, slope: float,
                 solver: str) -> ParetoPoint:
        t = at.t0 + at.P @ x
        values, where = [], []
        for i, (e, A) in enumerate(zip(at.envelopes, at.rows, strict=True)):
            u, rows = e.utilisation(A, t, at.semantics)
            m = int(np.argmax(u))
            values.append(float(u[m]))
            where.append(at.active(i, int(rows[m]), m))
        values = np.array(values)
        cost = float(sum(self.group_sizes[g] * float(c.value(x[g]))
                         for g, c in enumerate(self.costs)))
        return ParetoPoint(size, "optimal", cost, x, t, values, where[int(np.argmax(values))],
                           tuple(int(i) for i in np.flatnonzero(values >= 1 - ACTIVE)),
                           slope, solver)


def _why_infeasible(at: Allocator, bounds) -> str:
    """The utilisation the fixed tolerances and lower bounds alone reach at this size."""
    worst, active = at.utilisation(at.t0 + at.P @ bounds.lower)
    return (f"the fixed tolerances and lower bounds alone reach utilisation {worst:.6g} of "
            f"envelope {active.envelope} at sample {active.configuration}")


def _sizes(envelope: Envelope, sizes) -> np.ndarray:
    """Sizes (SI or quantities) as an array, each checked; InputError naming `sizes[k]`."""
    values = list(sizes) if isinstance(sizes, list | tuple | np.ndarray) else [sizes]
    if not 1 <= len(values) <= MAX_STEPS:
        raise InputError("sizes", f"give 1 to {MAX_STEPS} sizes, got {len(values)}")
    return np.array([_size(envelope, v, f"sizes[{k}]") for k, v in enumerate(values)])


def _size(envelope: Envelope, value, field: str) -> float:
    """One envelope size in SI from a quantity of its kind; InputError naming `field`."""
    kind = "length" if _unit(envelope) == "m" else "angle"
    try:
        size = to_si(value, kind)
    except InputError as exc:
        raise InputError(field, exc.message) from None
    if not (np.isfinite(size) and 0 < size < 1e100):
        raise InputError(field, f"an envelope size must be a positive {kind} below 1e100 SI, "
                                f"got {value!r}")
    return float(size)


def _unit(envelope: Envelope) -> str:
    return "m" if envelope.kind in ("prism", "sphere") else "rad"
