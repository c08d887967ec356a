"""Geometric tolerance contributors through every analysis, each against its own reference.

The robot is the PUMA 560 (the bundled table and limits, written out here and held to the
bundled fk) with three link lengths as contributors: a2 (`q2.a`), a3 (`q3.a`) and d4
(`forearm`, a custom name). The encoders (q1..q6, rad) and the links (m) are two groups with
different cost models; the envelopes are a 0.5 mm sphere and a 5 mrad cone about z_t, on 400
Sobol samples. No reference uses the code under test beyond `robot.fk` and `robot.jacobian`
(whose contributor columns tests/test_geometric.py holds to finite differences of the
perturbed robots; test 5 here holds them to the perturbed robots' nonlinear errors):

- brute force (`BruteForce`, `euclidean_worst`): the worst-case utilisation of a sphere or
  cone as the largest ||J diag(s) t|| / R over every sign vector s of the box (joints and
  contributors alike), itself held to tests/helpers.py `brute_force` to 1e-12;
- optima (`GroupRequirements`, `slsqp`, `boundary`): in the two group tolerances g, t = P g,
  the requirements written here as quadratic forms ||B_k g||^2 = g' H_k g <= 1 (one per
  configuration and half of the sign vectors: s and -s give the same norm), optimised by
  scipy's SLSQP in log g from 6 starts (a working set of pieces grown until none is
  violated) and, apart, along the boundary g = d / max_k ||B_k d|| (every objective here is
  monotone, so its optimum lies there; a grid refined by minimize_scalar). At least three
  runs must agree to 1e-8 before the value is trusted; toldesign's objective must match it
  to 1e-6 relative (the certificate's own tolerance), its point to 1e-3 (a cost flat to
  first order along the boundary pins the point only to ~sqrt(1e-8));
- the cost models: the README's formulas, written out (`model_cost`, `model_slope`);
- bisection on the brute-force utilisation (nondecreasing in every tolerance) for the
  largest value one group can take beside another at its bound;
- nonlinear validation: the DH table rebuilt with each link length moved by +-t (8 plain
  robots, no contributors) at the joints moved by +-t (64 sign vectors), the errors measured
  here (position difference; the tilt of z_t as an atan2 of cross and dot products);
- statistics: normal errors drawn here with sigma = t / z_t for joints and contributors
  alike, through the Jacobian at the limiting configuration, counted (4 standard errors).

Tests, by the task's numbering:
1. certified min-cost: <= 1 + 1e-6 on 2e5 fresh configurations (the sampled answer overruns
   them), and the optimum of SLSQP / the boundary on the samples plus the added ones;
2. an active process limit on the links (min 10 um) or the encoders (max 0.2 mrad): met,
   reported, the other group at its bisected largest, the cost SLSQP's with the bound;
   every cost model on the links against SLSQP;
3. max-volume (weights 1 : 2) against SLSQP and the boundary;
4. the exact domain of encoders against links: vertices at utilisation 1, 1 % out infeasible,
   the radius along 200 directions; a contributor held (`--hold`) brackets it;
5. `Problem.validate` against the perturbed DH robots, 1e-9; nonlinear / linear within 1e-3;
6. a statistical ray: the exceedance at the limiting row (prism), E ||e||^2 and Markov
   (sphere), the gauge and the solve's own yield, by Monte Carlo;
7. a problem file: contributors (default and custom names) in groups, `fixed`, bounds, costs,
   `-t` and `--hold`, through solve / analyze / validate / domain --json against brute force
   and bisection; each bad contributor refused naming its field (loader and CLI, exit 2).
"""
import itertools
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import brute_force, reference_sample
from scipy.optimize import minimize, minimize_scalar
from scipy.stats import norm

import toldesign as td
from toldesign.app.cli import cli
from toldesign.errors import InputError
from toldesign.kinematics.robot import Geometric
from toldesign.model.allocation import build_allocation
from toldesign.model.bundled import resolve
from toldesign.model.semantics import Statistical

DEG = math.pi / 180
# The bundled PUMA 560 (problems/puma560.toml): rows (a, alpha, d, theta), tool, limits.
PUMA = [(0.0, 90 * DEG, 0.672, 0.0), (0.4318, 0.0, 0.0, 0.0),
        (0.0203, -90 * DEG, 0.15005, 0.0), (0.0, 90 * DEG, 0.4318, 0.0),
        (0.0, -90 * DEG, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)]
LIMITS = [(-160, 160), (-45, 225), (-225, 45), (-110, 170), (-100, 100), (-266, 266)]
JOINTS = [td.revolute(f"q{i + 1}", lo * DEG, hi * DEG) for i, (lo, hi) in enumerate(LIMITS)]
TOOL = [0.02, 0.0, 0.1]
LINKS = [Geometric("q2", "a"), Geometric("q3", "a"), Geometric("q4", "d", name="forearm")]
WHERE = {"a": 0, "alpha": 1, "d": 2, "theta": 3}  # a DH row's entries
ENCODERS = [f"q{i}" for i in range(1, 7)]
GROUPS = {"encoders": ENCODERS, "links": ["q2.a", "q3.a", "forearm"]}
COSTS = {"encoders": {"model": "reciprocal", "a": 100.0, "b": 0.02},  # b in cost x rad
         "links": {"model": "reciprocal-square", "a": 50.0, "b": 1e-8}}  # b in cost x m^2
SIZES = np.array([6, 3])  # joints per group: min-cost sums each joint's cost
SAMPLES = 400

RTOL = 1e-6  # toldesign's objective against the trusted reference (the certificate's 1e-6)
AGREE = 1e-8  # the two references must agree to this before they are trusted
OVERRUN = 1e-6  # utilisation an answer may reach above 1 (certify's own TOLERANCE)


def puma(geometric=(), table=PUMA):
    return td.Robot.from_dh(JOINTS, table, tool=TOOL, geometric=geometric, name="puma560")


@pytest.fixture(scope="module")
def problem():
    robot = puma(LINKS)
    return td.Problem(robot, td.Workspace.sobol(SAMPLES, seed=7),
                      [td.sphere("0.5 mm"), td.cone("z", "5 mrad")],
                      objective="min-cost", groups=GROUPS, costs=COSTS)


@pytest.fixture(scope="module")
def requirements(problem):
    """The worst-case requirements at the samples, in the group tolerances."""
    return GroupRequirements(problem.robot, problem.configurations, problem.envelopes, GROUPS)


def with_allocation(problem, **options):
    return problem.with_allocation(build_allocation(problem.robot, groups=GROUPS, **options))


def test_the_robot_is_the_bundled_puma():
    """The table written out here is the bundled one (its fk at 50 configurations, 1e-15)."""
    bundled = td.load_problem("puma560").robot
    Q = reference_sample(bundled.limits, 50, "random", seed=1)
    robot = puma(LINKS)
    assert robot.joint_names == ENCODERS + ["q2.a", "q3.a", "forearm"]
    np.testing.assert_allclose(robot.fk(np.hstack([Q, np.zeros((50, 3))])), bundled.fk(Q),
                               rtol=0, atol=1e-15)


# ---------------------------------------------------------------------------------------------
# The references


def euclidean_worst(J, t, limit, split=6):
    """Per configuration, max over every sign vector s of ||J diag(s) t|| / limit for a
    Euclidean envelope's rows J (M, r, N): brute force over the 2^N vertices (half of them:
    s and -s give the same norm), the sum written as e = a + b over the first `split`
    columns and the rest, ||e||^2 = ||a||^2 + ||b||^2 + 2 a.b, every pair of halves."""
    t = np.asarray(t, dtype=float)
    first = np.array([(1.0, *s) for s in itertools.product((1.0, -1.0), repeat=split - 1)])
    rest = np.array(list(itertools.product((1.0, -1.0), repeat=len(t) - split)))
    a = sum(J[:, :, j, None] * (first[:, j] * t[j]) for j in range(split))  # (M, r, 2^5)
    b = sum(J[:, :, split + j, None] * (rest[:, j] * t[split + j])
            for j in range(len(t) - split))  # (M, r, 2^(N - 6))
    r = J.shape[1]
    squares = (a * a).sum(axis=1)[:, :, None] + (b * b).sum(axis=1)[:, None, :]
    for i in range(r):
        squares += 2 * a[:, i, :, None] * b[:, i, None, :]
    return np.sqrt(np.maximum(squares, 0).max(axis=(1, 2))) / limit


class BruteForce:
    """The largest worst-case utilisation of tolerances t over Euclidean envelopes at the
    configurations Q, by brute-force vertex enumeration (`euclidean_worst`) on the rows of
    robot.jacobian (every joint and contributor), computed once."""

    def __init__(self, robot, Q, envelopes, chunk=4096):
        assert all(e.euclidean for e in envelopes)
        self.envelopes, self.chunk = list(envelopes), chunk
        self.rows = [robot.jacobian(Q, e.frame)[:, list(e.rows), :] for e in envelopes]

    def __call__(self, t, which=None):
        out = 0.0
        for i, (e, rows) in enumerate(zip(self.envelopes, self.rows, strict=True)):
            if which is not None and i != which:
                continue
            for start in range(0, len(rows), self.chunk):
                block = rows[start:start + self.chunk]
                out = max(out, float(euclidean_worst(block, t, e.limits[0]).max()))
        return out


class GroupRequirements:
    """The worst-case requirements at Q in the group tolerances g (G,), t = P g: gauges
    ||B_k g|| <= 1, kept as quadratic forms g' H_k g (H_k = B_k' B_k, (K, G, G)).

    A Euclidean envelope gives B_k = A diag(s) P per configuration and sign vector s (s_1 =
    +1), with A = rows / limit; a per-component row i gives |A_i| P."""

    def __init__(self, robot, Q, envelopes, groups):
        names = robot.joint_names
        N, G = robot.dof, len(groups)
        P = np.zeros((N, G))
        for g, members in enumerate(groups.values()):
            P[[names.index(j) for j in members], g] = 1.0
        signs = np.array([(1.0, *s) for s in itertools.product((1.0, -1.0), repeat=N - 1)])
        forms = []
        for e in envelopes:
            J = robot.jacobian(Q, e.frame)[:, list(e.rows), :]
            limits = np.asarray(e.limits, dtype=float)
            if e.euclidean:
                B = np.einsum("mrn,sn,ng->msrg", J / limits[0], signs, P).reshape(
                    -1, len(e.rows), G)
            else:
                B = (np.abs(J) / limits[None, :, None] @ P).reshape(-1, 1, G)
            forms.append(np.einsum("krg,krh->kgh", B, B))
        H = np.concatenate(forms)
        self.H = H[np.abs(H).max(axis=(1, 2)) > 0]
        self.G = G
        assert G == 2  # the forms as three arrays: g' H g = h11 g1^2 + 2 h12 g1 g2 + h22 g2^2
        self.h = (self.H[:, 0, 0].copy(), self.H[:, 0, 1].copy(), self.H[:, 1, 1].copy())
        self.alone = np.array([1 / self.utilisation(np.eye(G)[k]) for k in range(G)])

    def gauges(self, g, idx=slice(None)):
        h11, h12, h22 = (h[idx] for h in self.h)
        return np.sqrt(np.maximum(h11 * g[0] ** 2 + 2 * h12 * g[0] * g[1] + h22 * g[1] ** 2,
                                  0))

    def gauge_jacobian(self, g, idx=slice(None)):
        Hg = self.H[idx] @ g
        return Hg / np.maximum(self.gauges(g, idx), 1e-300)[:, None]

    def utilisation(self, g):
        return float(self.gauges(np.asarray(g, dtype=float)).max())

    def largest(self, g, k):
        """The largest g_k feasible with the other entries of g as given (bisection: the
        utilisation is nondecreasing in every g_k >= 0)."""
        lo, hi = 0.0, self.alone[k]
        for _ in range(200):
            mid = (lo + hi) / 2
            x = np.array(g, dtype=float)
            x[k] = mid
            lo, hi = (mid, hi) if self.utilisation(x) <= 1 else (lo, mid)
        return lo


def slsqp(R, fun, grad, lower, upper, starts=6, seed=0):
    """min fun(g) over log g in [log lower, log upper], the pieces in a working set; each run
    scaled onto the feasible set at the end. Returns [(fun(g), g)]."""
    rng = np.random.default_rng(seed)
    lu, uu = np.log(lower), np.log(upper)
    runs = []
    for _ in range(starts):
        u = rng.uniform(lu, uu)
        g0 = np.exp(u)
        u = np.log(np.clip(g0 / R.utilisation(g0) * 0.9, lower, upper))
        f0 = abs(fun(np.exp(u)))
        active = np.argsort(R.gauges(np.exp(u)))[::-1][:64]
        for _ in range(50):
            con = {"type": "ineq",
                   "fun": lambda u, idx=active: 1 - R.gauges(np.exp(u), idx),
                   "jac": lambda u, idx=active: -R.gauge_jacobian(np.exp(u), idx) * np.exp(u)}
            u = minimize(lambda u, f0=f0: fun(np.exp(u)) / f0, u,
                         jac=lambda u, f0=f0: grad(np.exp(u)) * np.exp(u) / f0, method="SLSQP",
                         bounds=list(zip(lu, uu, strict=True)), constraints=[con],
                         options={"maxiter": 500, "ftol": 1e-14}).x
            gauges = R.gauges(np.exp(u))
            violated = np.setdiff1d(np.flatnonzero(gauges > 1 + 1e-12), active)
            if not violated.size:
                break
            active = np.union1d(active, violated[np.argsort(gauges[violated])[::-1][:64]])
        g = np.exp(u)
        g = g / max(1.0, R.utilisation(g))
        runs.append((fun(g), g))
    return runs


def boundary(R, fun, lower=None, upper=None, points=401):
    """min fun(g) along the boundary g(theta) = d / max_k ||B_k d||, d = alone * (cos, sin),
    within the bounds (points outside them are skipped): a grid, refined about its best."""
    lower = np.zeros(2) if lower is None else lower
    upper = np.full(2, np.inf) if upper is None else upper
    alone = R.alone

    def point(theta):
        d = alone * np.array([np.cos(theta), np.sin(theta)])
        return d / R.utilisation(d)

    def score(theta):
        g = point(theta)
        inside = np.all(g >= lower * (1 - 1e-12)) and np.all(g <= upper * (1 + 1e-12))
        return fun(g) if inside else np.inf

    grid = np.linspace(1e-6, np.pi / 2 - 1e-6, points)
    values = np.array([score(theta) for theta in grid])
    i = int(np.argmin(values))
    best = minimize_scalar(score, method="bounded", bounds=(grid[max(i - 1, 0)],
                                                            grid[min(i + 1, points - 1)]),
                           options={"xatol": 1e-14})
    g = point(best.x)
    return [(fun(g), g)]


def trusted(runs, sense=+1):
    """The best of independent runs (minimised: sense +1), with at least three reaching it
    to AGREE relative, boundary search included."""
    values = np.array([v for v, _ in runs])
    i = int(np.argmin(sense * values))
    reached = int(np.sum(np.abs(values - values[i]) <= AGREE * abs(values[i])))
    assert reached >= 3, f"the references disagree: {sorted(values)}"
    return values[i], runs[i][1]


def model_cost(c, t):
    """The README's cost-tolerance models C(t), coefficients SI."""
    a, b, k = c.get("a", 0.0), c.get("b", 0.0), c.get("c", 0.0)
    return {"reciprocal": lambda: a + b / t, "reciprocal-square": lambda: a + b / t**2,
            "exponential": lambda: a + b * np.exp(-k * t), "power": lambda: a + b * t**-k,
            "michael-siddall": lambda: a * t**-b * np.exp(-k * t)}[c["model"]]()


def model_slope(c, t):
    """dC/dt of `model_cost`."""
    a, b, k = c.get("a", 0.0), c.get("b", 0.0), c.get("c", 0.0)
    return {"reciprocal": lambda: -b / t**2, "reciprocal-square": lambda: -2 * b / t**3,
            "exponential": lambda: -b * k * np.exp(-k * t),
            "power": lambda: -b * k * t ** (-k - 1),
            "michael-siddall": lambda: -a * t**-b * np.exp(-k * t) * (b / t + k)}[c["model"]]()


def group_cost(g, costs=COSTS):
    """The total: each group's model, once per joint (or contributor) of the group."""
    return float(sum(n * model_cost(costs[name], x)
                     for n, name, x in zip(SIZES, GROUPS, g, strict=True)))


def group_cost_gradient(g, costs=COSTS):
    return np.array([n * model_slope(costs[name], x)
                     for n, name, x in zip(SIZES, GROUPS, g, strict=True)])


def min_cost_reference(R, costs=COSTS, lower=None, upper=None):
    lo = R.alone * 1e-4 if lower is None else np.maximum(lower, R.alone * 1e-4)
    hi = R.alone if upper is None else np.minimum(upper, R.alone)
    runs = slsqp(R, lambda g: group_cost(g, costs), lambda g: group_cost_gradient(g, costs),
                 lo, hi)
    runs += boundary(R, lambda g: group_cost(g, costs), lower, upper)
    return trusted(runs)


def test_the_split_enumeration_is_the_plain_one(problem):
    """The reference's own check: euclidean_worst (every vertex, as two halves) equals
    helpers.brute_force (every vertex at once) at 300 configurations, 1e-12."""
    Q = problem.configurations[:300]
    t = np.r_[np.full(6, 2e-4), [3e-5, 1e-5, 4e-5]]
    for e in problem.envelopes:
        J = problem.robot.jacobian(Q, e.frame)
        np.testing.assert_allclose(euclidean_worst(J[:, list(e.rows), :], t, e.limits[0]),
                                   brute_force(e, J, t), rtol=1e-12, atol=0)


# ---------------------------------------------------------------------------------------------
# 1. Certified min-cost


@pytest.fixture(scope="module")
def certified(problem):
    solution = problem.solve(certify=True)
    [run] = solution.certified
    return run


@pytest.mark.slow
def test_certified_min_cost_holds_on_fresh_samples(problem, certified):
    """The certified encoder and link tolerances hold on 2e5 fresh random configurations by
    brute force over the 2^9 sign vertices (joints and links): <= 1 + 1e-6. The sampled
    answer overruns between the samples (so the certification is doing something)."""
    robot = problem.robot
    fresh = reference_sample(robot.limits, 200_000, "random", seed=20260101)
    assert np.all(fresh[:, 6:] == 0)  # the contributors are held at 0
    t = certified.certified.tolerances
    assert np.all(t[:6] == t[0]) and np.all(t[6:] == t[6]) and t[6] > 0
    worst = BruteForce(robot, fresh, problem.envelopes)
    assert worst(t) <= 1 + OVERRUN
    assert worst(certified.sampled.tolerances) > 1 + 1e-3
    for q in certified.added:  # the added configurations are joint configurations
        assert np.all(q[6:] == 0)
        assert np.all((q >= robot.limits[:, 0]) & (q <= robot.limits[:, 1]))


@pytest.mark.slow
def test_certified_min_cost_is_optimal_against_slsqp(problem, certified, requirements):
    """On the sampled configurations plus those the certification added, the certified cost
    is the optimum that SLSQP and a boundary search find in the two group tolerances."""
    Q = np.vstack([problem.configurations, certified.added])
    R = GroupRequirements(problem.robot, Q, problem.envelopes, GROUPS)
    value, g = min_cost_reference(R)
    ours = certified.certified
    assert ours.total_cost == pytest.approx(group_cost(ours.group_tolerances), rel=1e-12)
    assert R.utilisation(ours.group_tolerances) <= 1 + OVERRUN
    assert ours.total_cost == pytest.approx(value, rel=RTOL), (ours.group_tolerances, g)
    # where, loosely: the cost is flat to first order along the boundary (1e-8 ~ 1e-4 there)
    np.testing.assert_allclose(ours.group_tolerances, g, rtol=1e-3)
    # and the sampled answer is the optimum on the samples alone
    value0, _ = min_cost_reference(requirements)
    assert certified.sampled.total_cost == pytest.approx(value0, rel=RTOL)


# ---------------------------------------------------------------------------------------------
# 2. Cost models and process limits on a group of contributors (or of joints beside them)

CHEAP_LINKS = dict(COSTS, links={"model": "reciprocal-square", "a": 50.0, "b": 1e-10})


@pytest.mark.parametrize("links", [
    {"model": "reciprocal", "a": 1.0, "b": 1e-3},
    {"model": "reciprocal-square", "a": 50.0, "b": 1e-10},
    {"model": "exponential", "a": 10.0, "b": 40.0, "c": 3e4},  # c t ~ 1 at 30 um
    {"model": "power", "a": 0.0, "b": 1e-3, "c": 0.8},
    {"model": "michael-siddall", "a": 1e-2, "b": 0.5, "c": 2e4},
], ids=lambda c: c["model"])
@pytest.mark.slow
def test_every_cost_model_on_the_links_against_slsqp(problem, requirements, links):
    """Each of the README's cost models on the link lengths (coefficients in SI: per m),
    beside reciprocal encoders, on the samples: toldesign's total against SLSQP and the
    boundary search with the README's formulas, 1e-6 relative."""
    costs = dict(COSTS, links=links)
    result = with_allocation(problem, objective="min-cost", costs=costs).solve().results[0]
    value, g = min_cost_reference(requirements, costs)
    assert result.total_cost == pytest.approx(group_cost(result.group_tolerances, costs),
                                              rel=1e-12)
    assert requirements.utilisation(result.group_tolerances) <= 1 + OVERRUN
    assert result.total_cost == pytest.approx(value, rel=RTOL), (result.group_tolerances, g)
    np.testing.assert_allclose(result.group_tolerances, g, rtol=1e-3)


@pytest.mark.parametrize("group, key, limit", [("links", "min", 10e-6),  # links no finer
                                               ("encoders", "max", 0.2e-3)])  # no coarser
@pytest.mark.slow
def test_an_active_bound_binds_and_the_answer_is_the_bounded_optimum(problem, requirements,
                                                                     group, key, limit):
    """Cheap links: unbounded, they get 7.98 um and the encoders 0.2567 mrad. A bound that
    the unbounded optimum violates is met with equality (reported at_bound), the other group
    takes the largest value the envelopes leave it (bisection, brute-force gauges), and the
    cost is SLSQP's and the boundary search's with the bound."""
    k = list(GROUPS).index(group)
    free = with_allocation(problem, objective="min-cost", costs=CHEAP_LINKS).solve().results[0]
    violates = free.group_tolerances[k] < limit if key == "min" else \
        free.group_tolerances[k] > limit
    assert violates and free.at_bound == {}
    bounded = with_allocation(problem, objective="min-cost", costs=CHEAP_LINKS,
                              bounds={group: {key: limit}}).solve().results[0]
    assert bounded.at_bound == {group: "lower" if key == "min" else "upper"}
    g = bounded.group_tolerances
    assert g[k] == pytest.approx(limit, rel=1e-9)
    R = requirements
    assert g[1 - k] == pytest.approx(R.largest(g, 1 - k), rel=1e-6)
    lower, upper = np.zeros(2), np.full(2, np.inf)
    (lower if key == "min" else upper)[k] = limit
    value, reference = min_cost_reference(R, CHEAP_LINKS, lower, upper)
    assert reference[k] == pytest.approx(limit, rel=1e-6)
    assert bounded.total_cost == pytest.approx(value, rel=RTOL), (g, reference)
    np.testing.assert_allclose(g, reference, rtol=1e-6)  # on the bound: a point, not a curve
    assert R.utilisation(g) <= 1 + OVERRUN


# ---------------------------------------------------------------------------------------------
# 3. Max-volume


@pytest.mark.slow
def test_max_volume_with_a_group_of_contributors_against_slsqp(problem, requirements):
    """max sum_j w_j log t_j with w = 1 on the six encoders and 2 on the three links: the
    weighted geometric mean of the group tolerances (weights 6 and 6) against SLSQP and the
    boundary search, 1e-6 relative."""
    weights = {"encoders": 1.0, "links": 2.0}
    result = with_allocation(problem, objective="max-volume", weights=weights).solve().results[0]
    p = SIZES * np.array(list(weights.values()))

    def mean(g):
        return float(np.exp(np.sum(p * np.log(g)) / p.sum()))

    R = requirements
    runs = slsqp(R, lambda g: -np.sum(p * np.log(g)) / p.sum() + 100.0,
                 lambda g: -p / p.sum() / g, R.alone * 1e-4, R.alone)
    runs += boundary(R, lambda g: -np.sum(p * np.log(g)) / p.sum() + 100.0)
    value, reference = trusted([(mean(g), g) for _, g in runs], sense=-1)
    g = result.group_tolerances
    assert R.utilisation(g) <= 1 + OVERRUN
    assert mean(g) == pytest.approx(value, rel=RTOL), (g, reference)
    np.testing.assert_allclose(g, reference, rtol=1e-4)  # the optimum itself, loosely


# ---------------------------------------------------------------------------------------------
# 4. The exact domain of encoders against links


@pytest.mark.slow
def test_domain_of_encoders_against_links(problem, requirements):
    """`Problem.domain("encoders", "links")`: each boundary vertex has brute-force
    utilisation 1 (1e-9) and is infeasible 1 % further out; the axis intercepts are each
    group's own largest tolerance; along 200 random directions the domain's radius is
    1 / the brute-force utilisation of the direction (1e-9)."""
    robot, Q, envelopes = problem.robot, problem.configurations, problem.envelopes
    result = problem.domain("encoders", "links")
    V = result.domain.vertices
    assert (result.x, result.y) == ("encoders", "links") and len(V) >= 3

    def spread(v):
        return np.r_[np.full(6, v[0]), np.full(3, v[1])]

    worst = BruteForce(robot, Q, envelopes)
    for v in V:
        assert worst(spread(v)) == pytest.approx(1.0, rel=1e-9)
        assert worst(spread(v * 1.01)) > 1.0099
    R = requirements
    np.testing.assert_allclose(V[0], [R.alone[0], 0.0], rtol=1e-9, atol=0)
    np.testing.assert_allclose(V[-1], [0.0, R.alone[1]], rtol=1e-9, atol=0)
    rng = np.random.default_rng(5)
    for angle in rng.uniform(0, np.pi / 2, 200):
        d = R.alone * np.array([np.cos(angle), np.sin(angle)])
        d /= np.linalg.norm(d)
        assert result.domain.radius(d) == pytest.approx(
            1 / worst(spread(d)), rel=1e-9)


# ---------------------------------------------------------------------------------------------
# 5. Nonlinear validation through the perturbed robots


def tilt(R0, R1, axis=2):
    """The angle between the tool axis `axis` of R0 and of R1 (..., 3, 3)."""
    a, b = R0[..., :, axis], R1[..., :, axis]
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def test_validation_equals_the_perturbed_dh_robots(problem, monkeypatch):
    """`Problem.validate` with 10 urad on every encoder and 10 um on every link, on 150
    configurations (512 sign vertices each): the nonlinear utilisation of a sphere, a cone
    and a base-frame prism equals the largest over the vertices of the DH table rebuilt
    with each link length moved by its +-t (8 plain robots) at the joints moved by their +-t
    (64 sign vectors), measured here, to 1e-9 relative (the errors, ~1e-5 m, are differences
    of coordinates ~1 m: rounding ~1e-11 of them); the linearised one is brute force's; and
    nonlinear / linear is within 1e-3 of 1 (second order: ~t |H| / |J| ~ 1e-5)."""
    envelopes = [td.sphere("0.05 mm"), td.cone("z", "0.05 mrad"),
                 td.prism("0.03 mm", frame="base")]
    small = td.Problem(problem.robot, td.Workspace.sobol(150, seed=11), envelopes)
    Q = small.configurations
    t = np.r_[np.full(6, 10e-6), np.full(3, 10e-6)]
    validation = small.validate(t)
    monkeypatch.setenv("TOLDESIGN_NO_COMPILE", "1")  # 9 plain robots: the VM spares compiles
    plain = puma()
    desired = plain.fk(Q[:, :6])
    joint_signs = np.array(list(itertools.product((1.0, -1.0), repeat=6)))  # (64, 6)
    best = np.zeros(3)
    at = [None] * 3
    for link_signs in itertools.product((1.0, -1.0), repeat=3):
        table = [list(row) for row in PUMA]
        for g, s, tk in zip(LINKS, link_signs, t[6:], strict=True):
            table[int(g.joint[1:]) - 1][WHERE[g.parameter]] += s * tk
        moved = puma(table=table)
        dq = joint_signs * t[:6]
        actual = moved.fk((Q[:, None, :6] + dq[None]).reshape(-1, 6)).reshape(len(Q), 64, 4, 4)
        dp = actual[..., :3, 3] - desired[:, None, :3, 3]  # base frame
        R = desired[:, None, :3, :3]
        dp_tool = np.einsum("mji,mkj->mki", desired[:, :3, :3], dp)
        values = [np.linalg.norm(dp_tool, axis=-1) / 0.05e-3,
                  tilt(R, actual[..., :3, :3]) / 0.05e-3,
                  np.abs(dp).max(axis=-1) / 0.03e-3]
        for i, value in enumerate(values):
            m, k = np.unravel_index(np.argmax(value), value.shape)
            if value[m, k] > best[i]:
                best[i], at[i] = value[m, k], (m, np.r_[dq[k], np.array(link_signs) * t[6:]])
    J = {frame: problem.robot.jacobian(Q, frame) for frame in ("tool", "base")}
    for i, (e, r) in enumerate(zip(envelopes, validation.envelopes, strict=True)):
        assert r.nonlinear == pytest.approx(best[i], rel=1e-9), e.label
        linear = float(brute_force(e, J[e.frame], t).max())
        assert r.linear == pytest.approx(linear, rel=1e-12), e.label
        assert abs(r.ratio - 1) <= 1e-3, (e.label, r.ratio)
        assert r.linear > 0.1  # not vacuous: the links and joints fill a good part of it
        m, dq = at[i]
        assert r.configuration_index == m and r.at_vertex, e.label
        np.testing.assert_allclose(r.dq, dq, rtol=0, atol=1e-18)


# ---------------------------------------------------------------------------------------------
# 6. Statistical semantics


@pytest.mark.parametrize("envelope", [td.prism("0.5 mm", frame="base"), td.sphere("0.5 mm")],
                         ids=["prism", "sphere"])
def test_statistical_allocation_with_contributors_by_monte_carlo(problem, envelope):
    """A statistical ray (normal, z_t = 3, z_e = 2; encoders : links = 10 rad/m) over the
    encoders and links: with sigma_j = t_j / z_t for joints and links alike, 2e5 normal
    draws through the Jacobian at the limiting configuration. Prism: the limiting
    component's error exceeds its half-width with probability 2 (1 - Phi(z_e)) = 4.55 %,
    within 4 binomial standard errors. Sphere: E ||e||^2 = R^2 / z_e^2 (within 4 standard
    errors of the sample mean), and the exceedance is at most Markov's 1 / z_e^2. The gauge
    z_e ||A_i sigma|| (z_e ||A sigma||_F), from the Jacobians, is 1 there and at most 1 at
    every sample."""
    statistical = Statistical("normal", z_t=3.0, z_e=2.0)
    stat = td.Problem(problem.robot, problem.workspace, [envelope]).with_allocation(
        build_allocation(problem.robot, semantics="statistical", statistical=statistical,
                         groups=GROUPS, ratios=[10.0]))
    solution = stat.solve()
    (result,) = solution.results
    (report,) = solution.yields
    t = result.tolerances
    assert result.group_tolerances[0] == pytest.approx(10 * result.group_tolerances[1],
                                                       rel=1e-12)
    sigma = t / statistical.z_t
    J = problem.robot.jacobian(stat.configurations, envelope.frame)[:, list(envelope.rows), :]
    limits = np.asarray(envelope.limits)
    m = result.active.configuration
    if envelope.euclidean:
        gauge = statistical.z_e * np.sqrt(((J * sigma) ** 2).sum(axis=(1, 2))) / limits[0]
    else:
        gauge = (statistical.z_e * np.sqrt(((J * sigma) ** 2).sum(axis=2)) / limits).max(axis=1)
    assert gauge.max() == pytest.approx(1.0, rel=1e-6)
    assert gauge[m] == pytest.approx(1.0, rel=1e-6)
    n = 200_000
    e = np.random.default_rng(2026).normal(0.0, sigma, (n, len(t))) @ J[m].T  # (n, r)
    inside = (np.linalg.norm(e, axis=1) <= limits[0]) if envelope.euclidean else \
        np.all(np.abs(e) <= limits, axis=1)
    assert report.worst_configuration == m  # the report's own Monte Carlo, all at once
    share = inside.mean()
    assert report.worst.fraction == pytest.approx(
        share, abs=4 * np.sqrt(share * (1 - share) * (1 / n + 1 / report.worst.draws)))
    if envelope.euclidean:
        square = np.sum(e**2, axis=1)
        expected = limits[0] ** 2 / statistical.z_e**2
        assert square.mean() == pytest.approx(expected, abs=4 * square.std() / np.sqrt(n))
        outside = float(np.mean(square > limits[0] ** 2))
        assert outside <= 1 / statistical.z_e**2
    else:
        i = ["dx", "dy", "dz"].index(result.active.row)
        outside = float(np.mean(np.abs(e[:, i]) > limits[i]))
        p = 2 * (1 - norm.cdf(statistical.z_e))
        assert outside == pytest.approx(p, abs=4 * np.sqrt(p * (1 - p) / n))


# ---------------------------------------------------------------------------------------------
# 7. Problem files and the command line

FILE = """
extends = "{puma}"

[workspace]
samples = 300
method = "sobol"
seed = 3

[[envelopes]]
type = "sphere"
radius = "0.5 mm"

[[envelopes]]
type = "cone"
axis = "z"
angle = "5 mrad"

[[tolerances.geometric]]
joint = "q2"
parameter = "a"

[[tolerances.geometric]]
joint = "q3"
parameter = "a"

[[tolerances.geometric]]
joint = "q4"
parameter = "d"
name = "forearm"

[[tolerances.geometric]]
joint = "q2"
parameter = "alpha"
name = "shoulder_twist"

[allocation]
objective = "min-cost"
groups = {{ encoders = ["q1", "q2", "q3", "q4", "q5", "q6"], links = ["q2.a", "q3.a", "forearm"] }}
fixed = {{ shoulder_twist = "20 urad" }}

[allocation.costs]
encoders = {{ model = "reciprocal", a = 100.0, b = 0.02 }}
links = {{ model = "reciprocal-square", a = 50.0, b = 1e-10 }}

[allocation.bounds]
links = {{ min = "10 um", max = "1 mm" }}
"""
NAMES = ENCODERS + ["q2.a", "q3.a", "forearm", "shoulder_twist"]


def run(*args, code=0):
    result = CliRunner().invoke(cli, [str(a) for a in args])
    assert result.exit_code == code, result.output
    if code == 2:  # refused: one line on stderr
        assert result.stderr.startswith("toldesign: error: ") and \
            result.stderr.count("\n") == 1, result.stderr
        return result.stderr
    return json.loads(result.stdout) if "--json" in args else result.stdout


@pytest.fixture(scope="module")
def file(tmp_path_factory):
    path = tmp_path_factory.mktemp("geometric") / "links.toml"
    path.write_text(FILE.format(puma=resolve("puma560")))
    return path


@pytest.mark.slow
def test_a_file_names_contributors_in_groups_fixed_bounds_costs_and_the_cli(file):
    """`[[tolerances.geometric]]` with default and custom names, in groups, `fixed`, bounds
    and costs, and in `-t`. References: brute force on the file's Jacobians (every joint and
    contributor, the fixed twist included), the README's cost formulas, and bisection for
    the encoders' largest tolerance beside the links at their 10 um bound."""
    problem = td.load_problem(file)
    robot = problem.robot
    assert robot.joint_names == NAMES
    assert [j.geometric for j in robot.joints] == [False] * 6 + [True] * 4
    assert [j.type for j in robot.joints[6:]] == ["prismatic"] * 3 + ["revolute"]
    worst = BruteForce(robot, problem.configurations, problem.envelopes)

    data = run("solve", file, "--json")
    t = np.array([data["tolerances"][n] for n in NAMES])
    assert data["at_bound"] == {"links": "lower"}  # unbounded they would be 8 um
    np.testing.assert_allclose(t[6:], [10e-6, 10e-6, 10e-6, 20e-6], rtol=1e-9)
    g = t[0]
    assert np.all(t[:6] == g)
    assert data["total_cost"] == pytest.approx(6 * (100 + 0.02 / g) + 3 * (50 + 1e-10 / 1e-10),
                                               rel=1e-12)  # links: b / t^2 = 1e-10 / 1e-10
    assert worst(t) == pytest.approx(1.0, rel=1e-6)  # feasible and tight
    lo, hi = g * (1 - 1e-3), g * (1 + 1e-3)  # the encoders' largest, the rest as they are

    def feasible(x):
        return worst(np.r_[np.full(6, x), t[6:]]) <= 1

    assert feasible(lo) and not feasible(hi)
    for _ in range(25):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
    assert g == pytest.approx(lo, rel=1e-6)

    given = np.r_[1e-4, np.zeros(5), 0.0, 5e-6, 10e-6, 5 / 3600 * DEG]
    options = ["-t", "q1=0.1mrad", "-t", "q3.a=5um", "-t", "forearm=10um",
               "-t", "shoulder_twist=5arcsec", "--json"]
    data = run("analyze", file, *options)
    np.testing.assert_allclose([data["tolerances"][n] for n in NAMES], given, rtol=1e-12)
    for k, got in enumerate(data["envelopes"]):
        assert got["utilisation"] == pytest.approx(worst(given, k), rel=1e-9)
    data = run("validate", file, *options)
    for k, got in enumerate(data["envelopes"]):
        assert got["linear"] == pytest.approx(worst(given, k), rel=1e-9)
        assert got["ratio"] == pytest.approx(1.0, abs=1e-3)


@pytest.mark.slow
def test_a_held_contributor_brackets_the_domain(file):
    """`domain --hold shoulder_twist=10urad` (a twist held outside both groups; 40 samples:
    the bracketing bisects at every vertex): the inner polygon's vertices are boundary
    points (brute-force utilisation 1, to the bracketing's 1e-6) and the outer polygon's
    are not inside; without the hold the file's `fixed` 20 urad is held."""
    small = file.parent / "small.toml"
    small.write_text(f'extends = "{file.name}"\n[workspace]\nsamples = 40\nmethod = "sobol"\n'
                     'seed = 3\n')
    problem = td.load_problem(small)
    worst = BruteForce(problem.robot, problem.configurations, problem.envelopes)
    data = run("domain", small, "--x", "encoders", "--y", "links", "--hold",
               "shoulder_twist=10urad", "--json")
    assert data["held"] == dict.fromkeys(NAMES, 0.0) | {"shoulder_twist": pytest.approx(1e-5)}
    assert data["gap"] <= 1e-6 and data["outer"] is not None

    def at(v):
        return worst(np.r_[np.full(6, v[0]), np.full(3, v[1]), 10e-6])

    for v in data["vertices"]:
        assert 1 - 1e-6 <= at(v) <= 1 + 1e-9, v
    for v in data["outer"]:
        assert at(v) >= 1 - 1e-9, v
    from toldesign.synthesis.inverse import domain_allocator  # without --hold: `fixed`

    held = domain_allocator(problem, "encoders", "links").t0
    np.testing.assert_array_equal(held, np.r_[np.zeros(9), problem.allocation.fixed[9]])
    assert held[9] == pytest.approx(20e-6, rel=1e-12)


@pytest.mark.parametrize("change, field", [
    (('joint = "q2"\nparameter = "a"', 'joint = "q9"\nparameter = "a"'),
     "tolerances.geometric[0].joint"),
    (('parameter = "alpha"', 'parameter = "length"'), "tolerances.geometric[3].parameter"),
    (('name = "forearm"', 'name = "shoulder_twist"'), "tolerances.geometric[3]"),  # twice
    (('name = "forearm"', 'name = "q4"'), "tolerances.geometric[2]"),  # a joint's name
    (('joint = "q3"\nparameter = "a"', 'joint = "q2"\nparameter = "a"\nname = "again"'),
     "tolerances.geometric[1]"),  # one parameter twice
    (('name = "forearm"', 'name = "4th link"'), "tolerances.geometric[2].name"),
    (('min = "10 um"', 'min = "10 urad"'), "allocation.bounds.links.min"),  # a length's
    (('"q6"], links = ["q2.a", ', '"q6", "q2.a"], links = ['), "allocation.groups.encoders"),
])
def test_bad_contributors_are_named(tmp_path, change, field):
    """Each refused with the field named, by the loader and on the command line (exit 2,
    one line)."""
    text = FILE.format(puma=resolve("puma560"))
    assert change[0] in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(*change, 1))
    with pytest.raises(InputError) as caught:
        td.load_problem(path)
    assert caught.value.field.endswith(field), caught.value
    assert field in run("solve", path, code=2)


@pytest.mark.parametrize("assignment, named", [("q5.a=1um", "q5.a"),  # no such contributor
                                               ("forearm=5arcsec", "forearm"),  # a length
                                               ("shoulder_twist=1mm", "shoulder_twist")])
def test_a_bad_contributor_tolerance_on_the_command_line_is_named(file, assignment, named):
    for command in ("analyze", "validate"):
        assert named in run(command, file, "-t", assignment, code=2)


def test_listed_configurations_give_the_joints_only_in_python_too():
    """The same robot and configurations as a file would list them: (M, 6) for 6 joints
    and 3 contributors, which are held at 0."""
    robot = puma(LINKS)
    Q = reference_sample(robot.limits[:6], 5, "random", seed=2)
    problem = td.Problem(robot, td.Workspace.listed(Q), [td.sphere("0.5 mm")])
    np.testing.assert_array_equal(problem.configurations, np.hstack([Q, np.zeros((5, 3))]))
    full = np.hstack([Q, np.zeros((5, 3))])
    assert td.Problem(robot, td.Workspace.listed(full), [td.sphere("0.5 mm")]).size == 5
    full[2, 7] = 1e-6  # a contributor away from its nominal value: not held at 0
    with pytest.raises(InputError, match="must be 0") as caught:
        td.Problem(robot, td.Workspace.listed(full), [td.sphere("0.5 mm")])
    assert caught.value.field == "workspace.configurations"


REDUNDANT = """
extends = "{panda}"

[[envelopes]]
type = "sphere"
radius = "0.5 mm"

{contributors}
[workspace]
samples = 150
method = "sobol"
seed = 7

[allocation]
objective = "min-cost"
groups = {{ encoders = ["q1", "q2", "q3", "q4", "q5", "q6", "q7"], links = {links} }}
[allocation.costs]
encoders = {{ model = "reciprocal", a = 100.0, b = 0.02 }}
links = {{ model = "reciprocal", a = 50.0, b = 1e-3 }}
"""
PANDA_LINKS = [("q2", "d"), ("q3", "d"), ("q4", "a"), ("q5", "a"), ("q5", "d"), ("q7", "a")]


@pytest.mark.slow
def test_a_seven_joint_arm_with_six_contributors_on_a_sphere(tmp_path):
    """The issue's case: 13 contributors on one sphere, 2**12 sign vertices per
    configuration. The certified min-cost answer, by brute force over all 4096 vertices at
    the samples and the configurations certification added, is at most 1 + 1e-6 and 1 at
    the worst; `validate` takes all 2**13 box vertices."""
    contributors = "".join(f'[[tolerances.geometric]]\njoint = "{j}"\nparameter = "{p}"\n\n'
                           for j, p in PANDA_LINKS)
    links = json.dumps([f"{j}.{p}" for j, p in PANDA_LINKS])
    path = tmp_path / "panda.toml"
    path.write_text(REDUNDANT.format(panda=resolve("panda"), contributors=contributors,
                                     links=links))
    problem = td.load_problem(path)
    assert problem.robot.dof == 13 and len(problem.envelopes) == 1  # `extends` replaces them
    solution = problem.solve(certify=True)
    t = solution.results[0].tolerances
    Q = np.vstack([problem.configurations, solution.certified[0].added])
    J = problem.robot.jacobian(Q, "base")
    worst = brute_force(problem.envelopes[0], J, t)
    assert worst.max() == pytest.approx(1.0, abs=1e-6)
    validation = problem.validate(t)
    assert validation.envelopes[0].vertices == 2**13 and validation.envelopes[0].every_vertex
    assert abs(validation.envelopes[0].ratio - 1) < 1e-3  # t ~ 1e-5: second order ~1e-5
