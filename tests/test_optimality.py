"""Optimality of min-cost and max-volume against independent solvers (issue 10).

Every allocation is held against a reference that shares no code with toldesign's programs:

- the worst-case requirements are built here from `robot.jacobian` and the envelopes'
  definitions (README, "Semantics"): a row i of a per-component envelope (prism, pyramid,
  triangle) is sum_j |A_ij| t_j <= 1 with A = rows / limits; a Euclidean one (sphere, cone)
  is ||A diag(s) t|| <= 1 at every sign vector s (half of them: s and -s give the same norm);
- the costs are the README's formulas, written out here with their derivatives;
- the optimum is searched by scipy's SLSQP in log variables u = log t from 20 starts inside
  the feasible set, on a working set of pieces (solve, check every piece, add the violated,
  repeat), the objective divided by its value at the start; for 2 joints also by a boundary
  search (every cost falls as tolerances loosen, so the optimum is on the boundary: along the
  direction (e^(rho/2), e^(-rho/2)) the largest feasible point is that direction over its
  largest gauge; a grid in rho, refined by minimize_scalar), axis intercepts included; for
  nearly flat exponential costs on per-component envelopes by scipy's linprog;
- every reference point is scaled onto the feasible set (the requirements are homogeneous)
  and checked by brute force over all 2^N sign vertices (tests/helpers.py).

Each test asserts that toldesign's answer is feasible by brute force (utilisation <= 1 + 1e-6)
and never worse than the reference (objective within 1e-6 relative); and, where the reference
is trusted to be the optimum, no better either. Trusted: every problem here is convex (convex
decreasing costs, or a concave log-volume, over a convex set), so a reference that at least
three independent runs (SLSQP starts, the boundary search) reach to 1e-8 relative is the
optimum; a linear program solved by HiGHS is trusted as such.

Many of these fail on the code of issue 10 (refusals, lopsided optima missed): that is what
they are for; the failure messages give toldesign's value, the reference's and the gap.
"""

import itertools
from dataclasses import dataclass
from functools import cache, cached_property

import numpy as np
import pytest
from helpers import brute_force
from scipy.optimize import linprog, minimize, minimize_scalar

import toldesign as td
from toldesign.errors import ToldesignError
from toldesign.model.costs import cost_model
from toldesign.model.groups import Bounds, Groups
from toldesign.synthesis.allocator import Allocator
from toldesign.synthesis.objectives import max_volume, min_cost

RTOL = 1e-6  # the objective, relative: never worse; and no better where the reference is trusted
OVERRUN = 1e-6  # the utilisation toldesign's answer may reach above 1
AGREE = 1e-8  # runs within this of the best (relative) count as reaching it
STARTS = 20
FTOL = 1e-12  # SLSQP's, on the objective scaled to ~1 (tighter only lengthens line searches)
DEEP = 50.0  # the SLSQP box in u: [log t_alone - 50, log t_alone] (e^-50 ~ 2e-22: ~0)


# ---------------------------------------------------------------------------------------------
# The worst-case requirements, from the Jacobians


class Requirements:
    """The worst-case requirements at configurations Q as pieces B (K, r, N): ||B_k t|| <= 1
    for t >= 0. A per-component row is a piece with one non-zero row |A_i| (r padded with
    zeros: the norm of a non-negative scalar is itself); a Euclidean envelope gives a piece
    A diag(s) per configuration and sign vector s with s_1 = +1."""

    def __init__(self, robot, Q, envelopes):
        N = robot.dof
        signs = np.array([(1.0, *s) for s in itertools.product((1.0, -1.0), repeat=N - 1)])
        euclidean, rows = [], []
        for e in envelopes:
            J = robot.jacobian(Q, e.frame)[:, list(e.rows), :]
            limits = np.asarray(e.limits, dtype=float)
            if e.euclidean:
                A = J / limits[0]
                euclidean.append((A[:, None] * signs[None, :, None, :]).reshape(-1, len(e.rows), N))
            else:
                rows.append((np.abs(J) / limits[None, :, None]).reshape(-1, N))
        self.per_component = not euclidean
        self.rows = np.concatenate(rows) if rows else np.zeros((0, N))
        r = max([1] + [p.shape[1] for p in euclidean])
        pieces = [np.pad(p, ((0, 0), (0, r - p.shape[1]), (0, 0))) for p in euclidean]
        pieces.append(np.pad(self.rows[:, None, :], ((0, 0), (0, r - 1), (0, 0))))
        B = np.concatenate(pieces)
        self.B = B[np.abs(B).max(axis=(1, 2)) > 0]  # rows no joint moves limit nothing
        self.N = N

    def gauges(self, t, idx=slice(None)):
        return np.linalg.norm(self.B[idx] @ t, axis=1)

    def gauge_jacobian(self, t, idx=slice(None)):
        B = self.B[idx]
        e = B @ t
        norm = np.linalg.norm(e, axis=1)
        return np.einsum("kr,krn->kn", e / np.maximum(norm, 1e-300)[:, None], B)

    def utilisation(self, t):
        return float(self.gauges(np.asarray(t, dtype=float)).max())

    def worst(self, t, count):
        return np.argsort(self.gauges(t))[::-1][:count]

    @cached_property
    def alone(self):
        """The largest tolerance of each joint with the others exact."""
        return np.array([1 / self.utilisation(np.eye(self.N)[j]) for j in range(self.N)])


@dataclass
class Setup:
    name: str
    robot: object
    Q: np.ndarray
    envelopes: list

    @cached_property
    def allocator(self):
        return Allocator(self.robot, self.Q, self.envelopes, Groups.each_joint(self.robot))

    @cached_property
    def requirements(self):
        return Requirements(self.robot, self.Q, self.envelopes)

    @cached_property
    def _jacobians(self):
        return {frame: self.robot.jacobian(self.Q, frame) for frame in ("base", "tool")}

    def brute_force(self, t):
        """The largest utilisation over every envelope, configuration and sign vertex."""
        return max(float(brute_force(e, self._jacobians[e.frame], t).max())
                   for e in self.envelopes)


def _configurations(robot, count, seed):
    lo, hi = robot.limits[:, 0], robot.limits[:, 1]
    return lo + (hi - lo) * np.random.default_rng(seed).random((count, robot.dof))


def _deg(lo, hi):
    return f"{lo} deg", f"{hi} deg"


@cache
def setup(name):
    """The robots: built here from ETS strings, or the bundled PUMA 560 and Stanford arm."""
    if name.startswith("planar2r"):
        robot = td.Robot.from_ets("rz(q1) tx(0.4 m) rz(q2) tx(0.3 m)",
                                  [td.revolute("q1", *_deg(-180, 180)),
                                   td.revolute("q2", *_deg(-150, 150))])
        return Setup(name, robot, _configurations(robot, 200, 0), [td.sphere("1 mm")])
    if name == "planar3r":
        robot = td.Robot.from_ets("rz(q1) tx(0.4 m) rz(q2) tx(0.3 m) rz(q3) tx(0.1 m)",
                                  [td.revolute("q1", *_deg(-180, 180)),
                                   td.revolute("q2", *_deg(-150, 150)),
                                   td.revolute("q3", *_deg(-150, 150))])
        return Setup(name, robot, _configurations(robot, 200, 3),
                     [td.prism("1 mm", frame="base"), td.triangle("z", "2 mrad")])
    if name.startswith("arm4"):
        robot = td.Robot.from_ets(
            "rz(q1) tz(q2) tx(0.25 m) ry(q3) tx(0.3 m) rx(q4) tz(0.08 m) ty(0.03 m)",
            [td.revolute("q1", *_deg(-170, 170)), td.prismatic("q2", "0.1 m", "0.5 m"),
             td.revolute("q3", *_deg(-120, 120)), td.revolute("q4", *_deg(-170, 170))])
        if name == "arm4-per-component":
            envelopes = [td.prism(["0.5 mm", "0.5 mm", "1 mm"]), td.pyramid("z", ["2 mrad",
                                                                                 "3 mrad"])]
        else:
            envelopes = [td.prism(["0.5 mm", "0.5 mm", "1 mm"]), td.cone("z", "3 mrad")]
        return Setup(name, robot, _configurations(robot, 200, 4), envelopes)
    if name in ("puma560", "stanford"):
        problem = td.load_problem(name)
        count = 300 if name == "puma560" else 200
        return Setup(name, problem.robot, _configurations(problem.robot, count, 5),
                     problem.envelopes)
    raise ValueError(name)


# ---------------------------------------------------------------------------------------------
# The README's cost models, and the references


def cost_value(model, a, b, c, t):
    t = np.asarray(t, dtype=float)
    with np.errstate(over="ignore", divide="ignore", under="ignore", invalid="ignore"):
        if model == "reciprocal":
            return a + b / t
        if model == "reciprocal-square":
            return a + b / t**2
        if model == "exponential":
            return a + b * np.exp(-c * t)
        if model == "power":
            return a + b * t**-c
        if model == "michael-siddall":
            return a * t**-b * np.exp(-c * t)
    raise ValueError(model)


def cost_slope(model, a, b, c, t):
    """t dC/dt: the derivative of the cost with respect to u = log t."""
    t = np.asarray(t, dtype=float)
    with np.errstate(over="ignore", divide="ignore", under="ignore", invalid="ignore"):
        if model == "reciprocal":
            return -b / t
        if model == "reciprocal-square":
            return -2 * b / t**2
        if model == "exponential":
            return -b * c * t * np.exp(-c * t)
        if model == "power":
            return -b * c * t**-c
        if model == "michael-siddall":
            return -(b + c * t) * a * t**-b * np.exp(-c * t)
    raise ValueError(model)


def total_cost(costs, t):
    return float(sum(cost_value(*k, x) for k, x in zip(costs, t, strict=True)))


@dataclass
class Reference:
    value: float  # the objective (a cost to minimise, or a volume or saving to maximise)
    t: np.ndarray
    trusted: bool
    runs: int  # how many independent runs reached the value


def _starts(R, count, seed):
    """Random points strictly inside the feasible set: a direction spread over e^(+-3) of
    each joint's alone tolerance, scaled to 0.3 to 0.95 of the way to the boundary."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        d = R.alone * np.exp(rng.uniform(-3, 3, R.N))
        out.append(d / R.utilisation(d) * rng.uniform(0.3, 0.95))
    return out


def slsqp_runs(R, fun, slope, lower_u, upper_u, seed=0, starts=STARTS, grow=32):
    """Minimise fun(t) over u = log t from each start, with the requirements' pieces in a
    working set; every run ends scaled onto the feasible set. Returns [(fun(t), t)]."""
    points = _starts(R, starts, seed)
    active = np.unique(np.concatenate([R.worst(t, 4) for t in points]
                                      + [R.worst(np.exp(upper_u), 4)]))
    runs = []
    for t0 in points:
        f0 = abs(fun(t0))
        u = np.log(t0)
        for _ in range(40):
            idx = active
            constraint = {"type": "ineq",
                          "fun": lambda u, idx=idx: 1 - R.gauges(np.exp(u), idx),
                          "jac": lambda u, idx=idx: -R.gauge_jacobian(np.exp(u), idx)
                          * np.exp(u)}
            u = minimize(lambda u, f0=f0: fun(np.exp(u)) / f0, u,
                         jac=lambda u, f0=f0: slope(np.exp(u)) / f0, method="SLSQP",
                         bounds=list(zip(lower_u, upper_u, strict=True)),
                         constraints=[constraint], options={"maxiter": 500, "ftol": FTOL}).x
            g = R.gauges(np.exp(u))
            violated = np.setdiff1d(np.flatnonzero(g > 1 + 1e-12), active)
            if not violated.size:
                break
            active = np.union1d(active, violated[np.argsort(g[violated])[::-1][:grow]])
        t = np.exp(u)
        t = t / max(1.0, R.utilisation(t))
        runs.append((fun(t), t))
    return runs


def boundary_runs(R, score, points=4001, span=60.0):
    """2 joints: minimise score(t) along the boundary, t = d / g(d), d = (e^(rho/2),
    e^(-rho/2)), on a grid of rho in [-60, 60] (ratios up to e^60 ~ 1e26), refined by a
    bounded scalar minimisation about the best grid point; and at the two axis intercepts."""
    assert R.N == 2

    def point(rho):
        d = np.array([np.exp(rho / 2), np.exp(-rho / 2)])
        return d / R.utilisation(d)

    grid = np.linspace(-span, span, points)
    values = np.array([score(point(rho)) for rho in grid])
    i = int(np.argmin(values))
    best = minimize_scalar(lambda rho: score(point(rho)), method="bounded",
                           bounds=(grid[max(i - 1, 0)], grid[min(i + 1, points - 1)]),
                           options={"xatol": 1e-12})
    candidates = [point(best.x), np.array([R.alone[0], 0.0]), np.array([0.0, R.alone[1]])]
    return [(score(t), t) for t in candidates]


def _best(runs, sense):
    """The reference from independent runs [(value, t)] to minimise (sense +1) or maximise
    (-1): the best value, trusted when at least three runs reach it to AGREE relative."""
    values = np.array([v for v, _ in runs])
    finite = np.isfinite(values)
    i = int(np.argmin(np.where(finite, sense * values, np.inf)))
    best = values[i]
    reached = int(np.sum(finite & (np.abs(values - best) <= AGREE * abs(best))))
    return Reference(float(best), runs[i][1], reached >= 3, reached)


def min_cost_reference(s, costs):
    R = s.requirements
    lower_u, upper_u = np.log(R.alone) - DEEP, np.log(R.alone)
    runs = slsqp_runs(R, lambda t: total_cost(costs, t),
                      lambda t: np.array([cost_slope(*k, x) for k, x in zip(costs, t,
                                                                             strict=True)]),
                      lower_u, upper_u)
    if R.N == 2:
        with np.errstate(divide="ignore"):
            runs += [(float(np.exp(v)), t) for v, t in
                     boundary_runs(R, lambda t: np.log(total_cost(costs, t)))]
    return _best(runs, +1)


def geometric_mean(weights, t):
    """The weighted geometric mean of t: max-volume's objective on a scale where a relative
    change of 1e-6 is one of 1e-6 in every tolerance at once (0 when a tolerance is 0)."""
    with np.errstate(divide="ignore"):
        return float(np.exp(np.sum(weights * np.log(t)) / np.sum(weights)))


def max_volume_reference(s, weights):
    R = s.requirements
    w = np.asarray(weights, dtype=float) / np.sum(weights)
    runs = slsqp_runs(R, lambda t: -np.sum(w * np.log(t)) + 100.0, lambda t: -w,
                      np.log(R.alone) - DEEP, np.log(R.alone))  # + 100: |objective| >> 0
    if R.N == 2:
        with np.errstate(divide="ignore"):
            runs += boundary_runs(R, lambda t: -np.sum(w * np.log(t)) + 100.0)
    return _best([(geometric_mean(w, t), t) for _, t in runs], -1)


# ---------------------------------------------------------------------------------------------
# toldesign, and the judgement


def ours_min_cost(s, costs, reference, bounds=None):
    models = [cost_model(*k, f"q{j + 1}") for j, k in enumerate(costs)]
    try:
        return min_cost(s.allocator, models, bounds or Bounds.none(s.robot.dof))
    except ToldesignError as exc:
        pytest.fail(f"min_cost refused: {type(exc).__name__}: {exc}; the reference costs "
                    f"{reference.value:.9g} at t = {_listing(reference.t)}")


def ours_max_volume(s, weights, reference):
    try:
        return max_volume(s.allocator, np.asarray(weights, dtype=float),
                          Bounds.none(s.robot.dof))
    except ToldesignError as exc:
        pytest.fail(f"max_volume refused: {type(exc).__name__}: {exc}; the reference's "
                    f"weighted geometric mean is {reference.value:.9g} at "
                    f"t = {_listing(reference.t)}")


def _listing(t):
    return "[" + ", ".join(f"{x:.6g}" for x in t) + "]"


def judge(s, reference, ours_value, ours_t, sense, what):
    """Feasibility of both answers by brute force, then ours never worse than the reference
    (sense +1: minimised, -1: maximised) and, if the reference is trusted, no better."""
    assert s.brute_force(reference.t) <= 1 + 1e-9, "the reference point is infeasible"
    worst = s.brute_force(ours_t)
    gap = sense * (ours_value - reference.value) / abs(reference.value)
    detail = (f"{what}: toldesign {ours_value:.10g} at t = {_listing(ours_t)}, reference "
              f"{reference.value:.10g} at t = {_listing(reference.t)} ({reference.runs} runs, "
              f"{'trusted' if reference.trusted else 'not trusted'}); toldesign worse by "
              f"{gap:.3g} relative")
    assert worst <= 1 + OVERRUN, f"toldesign's answer overruns: utilisation {worst:.9g}"
    assert gap <= RTOL, detail
    if reference.trusted:
        assert gap >= -RTOL, "better than the trusted reference: " + detail


def judge_min_cost(s, costs, bounds=None):
    reference = min_cost_reference(s, costs)
    result = ours_min_cost(s, costs, reference, bounds)
    judge(s, reference, total_cost(costs, result.tolerances), result.tolerances, +1,
          "total cost")
    return result, reference


def judge_max_volume(s, weights):
    reference = max_volume_reference(s, weights)
    result = ours_max_volume(s, weights, reference)
    w = np.asarray(weights, dtype=float)
    judge(s, reference, geometric_mean(w, result.tolerances), result.tolerances, -1,
          "weighted geometric mean")
    return result, reference


# ---------------------------------------------------------------------------------------------
# The reference itself, where toldesign is right today


def test_reference_reproduces_the_readme_puma_cost():
    """The README's worked example (puma560-cost: 2000 Sobol samples, reciprocal costs,
    bounds 1 arcsec .. 1 deg) costs 2182.78 as printed; the reference finds that too."""
    problem = td.load_problem("puma560-cost")
    s = Setup("puma560-cost", problem.robot, problem.configurations, problem.envelopes)
    costs = ([("reciprocal", 400.0, 0.060, 0.0)] * 2 + [("reciprocal", 300.0, 0.040, 0.0)]
             + [("reciprocal", 150.0, 0.015, 0.0)] * 3)
    arcsec, deg = np.pi / 180 / 3600, np.pi / 180
    R = s.requirements
    runs = slsqp_runs(R, lambda t: total_cost(costs, t),
                      lambda t: np.array([cost_slope(*k, x) for k, x in zip(costs, t,
                                                                             strict=True)]),
                      np.log(np.full(6, arcsec)), np.log(np.minimum(deg, R.alone)), starts=6)
    reference = _best(runs, +1)
    assert reference.value == pytest.approx(2182.78, abs=0.005)
    result = ours_min_cost(s, costs, reference, Bounds(np.full(6, arcsec), np.full(6, deg)))
    judge(s, reference, total_cost(costs, result.tolerances), result.tolerances, +1,
          "total cost")


def test_reference_boundary_search_agrees_with_slsqp_on_the_planar_arm():
    """For 2 joints the boundary search and SLSQP are two references; they must agree."""
    s = setup("planar2r")
    costs = [("reciprocal", 1.0, 1e-3, 0.0), ("power", 0.0, 2e-3, 0.7)]
    R = s.requirements
    slsqp = _best(slsqp_runs(R, lambda t: total_cost(costs, t),
                             lambda t: np.array([cost_slope(*k, x) for k, x in zip(costs, t,
                                                                                    strict=True)]),
                             np.log(R.alone) - DEEP, np.log(R.alone)), +1)
    boundary = min(v for v, _ in boundary_runs(R, lambda t: total_cost(costs, t)))
    assert slsqp.trusted
    assert boundary == pytest.approx(slsqp.value, rel=1e-9)


# ---------------------------------------------------------------------------------------------
# min-cost: every model, on the planar 2R, the 4-joint arm and the PUMA 560

MODELS = ("reciprocal", "reciprocal-square", "exponential", "power", "michael-siddall")


def model_costs(model, alone):
    """One model on every joint, its coefficients different on each (exponential and
    Michael-Siddall: c t_alone from 0.5 to 3)."""
    out = []
    for j, t in enumerate(alone):
        f = 1.0 + j
        out.append({
            "reciprocal": (model, 0.5 * f, 1e-3 * f, 0.0),
            "reciprocal-square": (model, 0.2 * f, 1e-6 * f, 0.0),
            "exponential": (model, 0.1 * f, 1.0 * f, (0.5 + 0.5 * j) / t),
            "power": (model, 0.0, 1e-3 * f, (0.5, 1.5, 0.8, 2.0, 1.2, 0.6)[j]),
            "michael-siddall": (model, f, (0.3, 1.0, 0.6, 1.5, 0.5, 0.8)[j], (0.5 + 0.5 * j) / t),
        }[model])
    return out


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("robot", ["planar2r", "arm4", "puma560"])
@pytest.mark.slow
def test_min_cost_every_model(robot, model):
    s = setup(robot)
    judge_min_cost(s, model_costs(model, s.requirements.alone))


# Coefficients over many orders of magnitude: per joint (model, a, b, k), where k is c t_alone
# for the exponential and Michael-Siddall models (c = k / t_alone) and c itself for power.
WIDE = {
    "b=1e-6": [("reciprocal", 0, 1e-6, 0), ("reciprocal-square", 0, 1e-6, 0),
               ("exponential", 0, 1e-6, 1.0), ("power", 0, 1e-6, 1.0),
               ("michael-siddall", 1e-6, 0.5, 1.0), ("reciprocal", 0, 1e-6, 0)],
    "b=1e3": [("reciprocal", 0, 1e3, 0), ("reciprocal-square", 0, 1e3, 0),
              ("exponential", 0, 1e3, 1.0), ("power", 0, 1e3, 1.0),
              ("michael-siddall", 1e3, 0.5, 1.0), ("reciprocal", 0, 1e3, 0)],
    "b from 1e-6 to 1e3": [("reciprocal", 0, 1e-6, 0), ("power", 0, 1e3, 0.5),
                           ("reciprocal-square", 0, 1e-3, 0), ("exponential", 0, 1.0, 2.0),
                           ("michael-siddall", 1e2, 0.2, 1.0), ("reciprocal", 0, 1e-1, 0)],
    "exponential c t_alone from 1e-3 to 1e3": "exponential",
    "michael-siddall c t_alone from 1e-3 to 1e3": "michael-siddall",
}


def wide_costs(which, alone):
    N = len(alone)
    spec = WIDE[which]
    if isinstance(spec, str):
        k = np.geomspace(1e-3, 1e3, N)
        if spec == "exponential":
            return [("exponential", 0.0, 1.0 + j, k[j] / alone[j]) for j in range(N)]
        return [("michael-siddall", 1.0 + j, 0.2, k[j] / alone[j]) for j in range(N)]
    out = []
    for j in range(N):
        model, a, b, k = spec[j]
        c = k / alone[j] if model in ("exponential", "michael-siddall") else k
        out.append((model, float(a), float(b), float(c)))
    return out


@pytest.mark.parametrize("which", list(WIDE))
@pytest.mark.parametrize("robot", ["planar2r", "planar3r", "arm4", "stanford"])
@pytest.mark.slow
def test_min_cost_coefficients_over_many_orders(robot, which):
    s = setup(robot)
    judge_min_cost(s, wide_costs(which, s.requirements.alone))


# ---------------------------------------------------------------------------------------------
# The issue's reported cases


@pytest.mark.parametrize("c", [1e6, 1e5])
def test_issue_lopsided_michael_siddall_on_the_planar_arm(c):
    """Issue 10 (a): planar 2R, 1 mm sphere, 200 random samples; q1 Michael-Siddall a = 1,
    b = 0.001, c; q2 power a = 0, b = 1, c = 0.5. Reported: toldesign 24.18 (q1 0.696 mrad,
    q2 1.710 mrad) for c = 1e6, while q1 = 4.6 urad, q2 = 3.3225 mrad is feasible and costs
    17.36; 22 % too dear for c = 1e5."""
    s = setup("planar2r")
    costs = [("michael-siddall", 1.0, 0.001, c), ("power", 0.0, 1.0, 0.5)]
    if c == 1e6:  # the issue's point, feasible on these samples too
        point = np.array([4.6e-6, 3.3225e-3])
        assert s.brute_force(point) <= 1
        assert total_cost(costs, point) == pytest.approx(17.36, abs=0.005)
    judge_min_cost(s, costs)


def test_issue_flat_exponential_is_solved_on_the_planar_arm():
    """Issue 10 (d) on a Euclidean envelope: exponential costs with c = 1e-9 (nearly flat).
    The saving sum_j b_j (1 - exp(-c t_j)) = b c t (1 - ~1e-12) is what depends on t (the
    total cost is a + b to 1e-12): its maximum against SLSQP and the boundary search."""
    s = setup("planar2r")
    b, c = np.array([1.0, 2.5]), 1e-9
    reference = _saving_reference(s, b, c)
    result = ours_min_cost(s, [("exponential", 0.0, float(bj), c) for bj in b], reference)
    judge(s, reference, _saving(b, c, result.tolerances), result.tolerances, -1,
          "saving b (1 - exp(-c t))")


@pytest.mark.parametrize("robot", ["planar3r", "arm4-per-component"])
def test_issue_flat_exponential_is_solved_against_linprog(robot):
    """Issue 10 (d) on per-component envelopes: with c = 1e-9 the program is the linear
    program max sum_j b_j c t_j subject to sum_j |A_ij| t_j <= 1 (to ~1e-12 relative),
    solved by HiGHS on the same rows."""
    s = setup(robot)
    R = s.requirements
    assert R.per_component
    b, c = 1.0 + np.arange(R.N) * 0.7, 1e-9
    lp = linprog(-b * c, A_ub=R.rows, b_ub=np.ones(len(R.rows)), bounds=[(0, None)] * R.N,
                 method="highs", options={"primal_feasibility_tolerance": 1e-10,
                                          "dual_feasibility_tolerance": 1e-10})
    assert lp.status == 0
    t = lp.x / max(1.0, R.utilisation(lp.x))
    reference = Reference(_saving(b, c, t), t, True, 1)
    result = ours_min_cost(s, [("exponential", 0.0, float(bj), c) for bj in b], reference)
    judge(s, reference, _saving(b, c, result.tolerances), result.tolerances, -1,
          "saving b (1 - exp(-c t))")


def _saving(b, c, t):
    return float(np.sum(b * -np.expm1(-c * np.asarray(t))))


def _saving_reference(s, b, c):
    R = s.requirements
    runs = slsqp_runs(R, lambda t: -_saving(b, c, t), lambda t: -b * c * t,
                      np.log(R.alone) - DEEP, np.log(R.alone))
    if R.N == 2:
        runs += boundary_runs(R, lambda t: -_saving(b, c, t))
    return _best([(_saving(b, c, t), t) for _, t in runs], -1)


# ---------------------------------------------------------------------------------------------
# max-volume across lopsided weights


MAX_VOLUME = [
    ("planar2r", (1.0, 1.0)),
    ("planar2r", (1.0, 2000.0)),  # issue 10 (c): the low-weight tolerance off by a factor 2
    ("planar2r", (1.0, 3000.0)),  # issue 10 (c): refused as unbounded
    ("planar2r", (3000.0, 1.0)),
    ("planar3r", (1.0, 1.0, 1.0)),
    ("planar3r", (1.0, 100.0, 0.01)),
    ("arm4", (1.0, 1.0, 1.0, 1.0)),
    ("arm4", (1000.0, 1.0, 1.0, 0.001)),
    ("puma560", (1.0,) * 6),
    ("stanford", (1.0,) * 6),
    ("stanford", (1.0, 1.0, 100.0, 1.0, 1.0, 0.01)),
]


@pytest.mark.parametrize("robot, weights", MAX_VOLUME)
@pytest.mark.slow
def test_max_volume_lopsided_weights(robot, weights):
    judge_max_volume(setup(robot), weights)


@pytest.mark.slow
def test_issue_puma_max_volume_leaves_no_joint_at_zero():
    """Issue 10 (b): PUMA 560 (bundled, tool as in problems/puma560.toml), weights q1 = 100,
    q6 = 0.01, the others 1. Reported: q6 = 0 although there is room for it. Every weight is
    positive, so the optimum has every tolerance positive (log 0 = -inf)."""
    s = setup("puma560")
    weights = (100.0, 1.0, 1.0, 1.0, 1.0, 0.01)
    result, reference = judge_max_volume(s, weights)
    assert np.all(reference.t > 0)
    assert np.all(result.tolerances > 0), _listing(result.tolerances)
