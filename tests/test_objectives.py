"""Cost-optimal and maximum-volume allocations against a general solver and KKT conditions.

References: scipy's SLSQP from many starts on the same requirements, written here from the
robot's Jacobians by enumerating sign vertices (no cvxpy, no envelope code); KKT
stationarity recovered by non-negative least squares on the active pieces, in scaled units
(each tolerance divided by its optimum, the cost by its optimum); brute-force vertex
enumeration for feasibility; a closed-form boundary search where the optimum lies on an
axis; re-solving with a loosened envelope for the dual values; and docs/costs.md's cost
formulas, written out here.
"""

import itertools

import cvxpy as cp
import numpy as np
import pytest
from helpers import brute_force, random_configurations
from scipy.optimize import brentq, minimize, minimize_scalar, nnls

from toldesign.errors import InfeasibleError, InputError, UnboundedError
from toldesign.model import envelopes as env
from toldesign.model.costs import MODELS, Reciprocal, cost_model
from toldesign.model.groups import Bounds, Groups
from toldesign.synthesis.allocator import Allocator
from toldesign.synthesis.cost_expressions import cost_expression
from toldesign.synthesis.objectives import max_volume, min_cost


def sign_vertex_pieces(allocator):
    """The worst-case requirements at the allocator's configurations as maps B (M, K, r, N)
    whose norm ||B t|| must stay <= 1 for t >= 0, from robot.jacobian alone: a row i of a
    per-component envelope is max over signs s of |J_i (s * t)| / c_i = |J_i| t / c_i (one
    piece per row); a Euclidean one is ||J (s * t)|| / R at every sign vector s, half of them
    (s and -s give the same norm)."""
    assert str(allocator.semantics) == "worst-case"
    N = allocator.robot.dof
    signs = np.array([(1.0, *s) for s in itertools.product((1.0, -1.0), repeat=N - 1)])
    out = []
    for envelope in allocator.envelopes:
        J = allocator.robot.jacobian(allocator.Q, envelope.frame)[:, list(envelope.rows), :]
        limits = np.asarray(envelope.limits)
        if envelope.euclidean:
            out.append(J[:, None, :, :] * signs[None, :, None, :] / limits[0])
        else:
            out.append((np.abs(J) / limits[None, :, None])[:, :, None, :])
    return out


def pieces_and_gradients(allocator, T, pieces):
    """Every piece's gauge at group tolerances T, and its gradient with respect to T."""
    t = allocator.t0 + allocator.P @ T
    values, grads = [], []
    for B in pieces:
        e = B @ t  # (M, K, r)
        norm = np.linalg.norm(e, axis=-1)
        grad_t = np.einsum("mkr,mkrn->mkn", e / np.maximum(norm, 1e-300)[..., None], B)
        values.append(norm.ravel())
        grads.append((grad_t @ allocator.P).reshape(-1, len(T)))
    return np.concatenate(values), np.concatenate(grads)


def slsqp_best(allocator, objective, unit, starts, bounds):
    """Best SLSQP minimum of objective(T) over x = T / unit, from each start x0."""
    pieces = sign_vertex_pieces(allocator)

    def gauges(x):
        return 1 - pieces_and_gradients(allocator, x * unit, pieces)[0]

    def jacobian(x):
        return -pieces_and_gradients(allocator, x * unit, pieces)[1] * unit

    best = None
    for x0 in starts:
        f0 = abs(objective(x0 * unit))  # SLSQP stops early on objectives of 1e5
        res = minimize(lambda x, f0=f0: objective(x * unit) / f0, x0, method="SLSQP",
                       bounds=[(lo / u, hi / u) for (lo, hi), u in zip(bounds, unit, strict=True)],
                       constraints=[{"type": "ineq", "fun": gauges, "jac": jacobian}],
                       options={"maxiter": 1000, "ftol": 1e-15})
        res.fun *= f0
        if res.success and (best is None or res.fun < best.fun):
            best = res
    return best


@pytest.fixture(scope="module")
def small(problems):
    """The paper's robot with a cube and a cone, two groups, 120 configurations."""
    problem = problems["benhabib1987-fig10"]
    Q = random_configurations(problem.robot, 120, seed=6)
    groups = Groups(("prismatic", "revolute"), ((0, 1, 2), (3, 4, 5)))
    return Allocator(problem.robot, Q, problem.envelopes, groups)


@pytest.fixture(scope="module")
def stanford(problems):
    """Per-joint allocation of the Stanford arm: sphere, pyramid, triangle; 80 samples."""
    problem = problems["stanford"]
    Q = random_configurations(problem.robot, 80, seed=2)
    return Allocator(problem.robot, Q, problem.envelopes, Groups.each_joint(problem.robot))


def _costs(count, rng):
    models = ["reciprocal", "reciprocal-square", "exponential", "power", "michael-siddall"]
    out = []
    for g in range(count):
        model = models[g % len(models)]
        c = {"exponential": 300.0, "power": 1.5, "michael-siddall": 100.0}.get(model, 0.0)
        b = {"michael-siddall": 0.5}.get(model, rng.uniform(1e-4, 1e-3))
        a = 1.0 if model == "michael-siddall" else rng.uniform(0, 5)
        out.append(cost_model(model, a, b, c, "test"))
    return out


@pytest.mark.parametrize("which", ["small", "stanford"])
@pytest.mark.slow
def test_min_cost_never_worse_than_slsqp_and_kkt(request, which):
    allocator = request.getfixturevalue(which)
    G = len(allocator.groups.names)
    costs = _costs(G, np.random.default_rng(G))
    sizes = np.array([len(m) for m in allocator.groups.members])
    bounds = Bounds(np.full(G, 1e-6), np.full(G, 0.05))
    result = min_cost(allocator, costs, bounds)
    T = result.group_tolerances

    def total(T):
        return sum(sizes[g] * float(costs[g].value(T[g])) for g in range(G))

    # Starts spread over the box each group could take alone (closed-form rays).
    alone = np.array([allocator.closed_form_ray(np.eye(G)[g])[0] for g in range(G)])
    rng = np.random.default_rng(0)
    starts = [rng.uniform(0.01, 1.0 / G, G) for _ in range(12)]
    best = slsqp_best(allocator, total, alone, starts, list(zip(bounds.lower, bounds.upper,
                                                                strict=True)))
    assert best is not None
    assert result.total_cost <= best.fun * (1 + 1e-8)  # Clarabel's gap tolerance is 1e-8
    assert result.total_cost == pytest.approx(best.fun, rel=1e-5)  # SLSQP gets there too

    # KKT in scaled units (x = T / T* = 1, cost / cost*): multipliers >= 0 on the pieces
    # within 1e-3 of their limit and on the bounds, by NNLS; then stationarity and
    # complementary slackness (sum of multiplier * slack) must both be below 1e-6.
    grad_f = np.array([sizes[g] * (costs[g].value(T[g] * (1 + 1e-7)) - costs[g].value(
        T[g] * (1 - 1e-7))) / (2e-7) for g in range(G)]) / result.total_cost
    values, grads = pieces_and_gradients(allocator, T, sign_vertex_pieces(allocator))
    near = values > 1 - 1e-3
    lower_slack, upper_slack = 1 - bounds.lower / T, T / bounds.upper - 1
    normals = np.vstack([grads[near] * T, -np.eye(G), np.eye(G)])
    slack = np.concatenate([1 - values[near], lower_slack, -upper_slack])
    keep = slack < 1e-3
    multipliers, stationarity = nnls(normals[keep].T, -grad_f)
    assert stationarity < 1e-6 * np.linalg.norm(grad_f)
    assert multipliers @ slack[keep] < 1e-6 * np.linalg.norm(grad_f)
    # feasible at every configuration, by brute force, to the 1e-6 the solution may overrun
    worst = max(brute_force(e, allocator.robot.jacobian(allocator.Q, e.frame),
                            result.tolerances).max() for e in allocator.envelopes)
    assert worst <= 1 + 1e-6


def test_max_volume_against_slsqp(small):
    bounds = Bounds(np.zeros(2), np.full(2, np.inf))
    result = max_volume(small, np.array([1.0, 1.0]), bounds)
    T = result.group_tolerances
    sizes = np.array([3, 3])
    best = slsqp_best(small, lambda x: -np.sum(sizes * np.log(x)), T,
                      [np.array(s) for s in ([0.1, 0.1], [0.3, 0.3], [0.5, 0.05], [0.05, 0.5])],
                      [(1e-12 * t, np.inf) for t in T])
    ours = np.sum(sizes * np.log(T))
    assert ours >= -best.fun - 1e-8  # sum of logs: 1e-8 is a volume within 1e-8 relative
    assert ours == pytest.approx(-best.fun, abs=1e-6)


def test_marginal_saving_matches_a_loosened_resolve(small, problems):
    costs = [cost_model("reciprocal", 1.0, 1e-4, 0, "a"), cost_model("reciprocal", 1, 1e-3, 0,
                                                                    "b")]
    bounds = Bounds(np.zeros(2), np.full(2, np.inf))
    base = min_cost(small, costs, bounds)
    for e, shadow in enumerate(base.envelopes):
        loosened = list(small.envelopes)
        original = loosened[e]
        loosened[e] = env.Envelope(original.kind, original.frame, original.rows,
                                   tuple(x * 1.01 for x in original.limits), original.euclidean)
        again = Allocator(small.robot, small.Q, loosened, small.groups)
        saving = base.total_cost - min_cost(again, costs, bounds).total_cost
        if shadow.utilisation < 1 - 1e-6:  # a slack envelope saves nothing
            assert abs(saving) < 1e-7 * base.total_cost and abs(shadow.saving_per_percent) < 1e-6
        else:  # first order: the second-order term is ~1 % of the first here
            assert shadow.saving_per_percent == pytest.approx(saving, rel=0.02)
            assert saving > 0


# The cost models as docs/costs.md states them, C(t) with t in m or rad, written out here.
COST_FORMULAS = {
    "reciprocal": lambda t, a, b, c: a + b / t,
    "reciprocal-square": lambda t, a, b, c: a + b / t**2,
    "exponential": lambda t, a, b, c: a + b * np.exp(-c * t),
    "power": lambda t, a, b, c: a + b * t**-c,
    "michael-siddall": lambda t, a, b, c: a * t**-b * np.exp(-c * t),
}


def _coefficients(model):
    c = {"exponential": 200.0, "power": 1.3, "michael-siddall": 50.0}.get(model, 0.0)
    b = 0.7 if model == "michael-siddall" else 2e-3
    return 3.0, b, c


def _convex_and_decreasing(v):
    """Second differences of values on a uniform grid >= 0 up to rounding (~4 eps |v|, so
    -1e-12 |v| is allowed; the true ones are >= 1.6e-10 |v| on these grids, the smallest for
    the nearly flat exponential at d = 1e-4) and first differences < 0."""
    second = v[2:] - 2 * v[1:-1] + v[:-2]
    return bool(np.all(second >= -1e-12 * np.abs(v[1:-1])) and np.all(np.diff(v) < 0))


@pytest.mark.parametrize("model", MODELS)
def test_cost_values_are_the_documented_formulas(model):
    # The same formula evaluated the same way: 1e-14 relative is a few ulps at most.
    a, b, c = _coefficients(model)
    cost = cost_model(model, a, b, c, "x")
    t = np.geomspace(1e-4, 1e-2, 200)
    np.testing.assert_allclose(cost.value(t), COST_FORMULAS[model](t, a, b, c), rtol=1e-14)
    assert _convex_and_decreasing(cost.value(np.linspace(1e-4, 1e-2, 400)))


@pytest.mark.parametrize("model", MODELS)
def test_cost_expression_is_the_formula_and_convex(model):
    # The cvxpy expression of C(d tau), against the docs' formula at d tau: 1e-12 relative
    # (the exponential forms go through exp/log of arguments up to ~10: ~1e-15 each;
    # measured <= 4.4e-16), and convex in tau by second differences of its values, decreasing.
    a, b, c = _coefficients(model)
    cost = cost_model(model, a, b, c, "x")
    tau = cp.Variable(pos=True)
    for d in (1e-4, 3e-3):
        expression = cost_expression(cost, tau, d)
        grid = np.linspace(0.2, 1.7, 61)
        values = []
        for value in grid:
            tau.value = value
            values.append(expression.value)
        values = np.array(values, dtype=float)
        np.testing.assert_allclose(values, COST_FORMULAS[model](d * grid, a, b, c), rtol=1e-12)
        assert _convex_and_decreasing(values)


@pytest.mark.parametrize("model, a, b, c, field", [
    ("reciprocal", 1.0, -1e-3, 0.0, ".b"),
    ("exponential", 1.0, 1.0, -5.0, ".c"),
    ("power", 1.0, 1.0, 0.0, ".c"),
    ("michael-siddall", -1.0, 1.0, 1.0, ".a"),
    ("michael-siddall", 1.0, -0.5, 1.0, ".b"),
    ("reciprocal", -1.0, 1e-3, 0.0, ".a"),
    ("cubic", 1.0, 1.0, 1.0, ".model"),
])
def test_non_convex_or_unknown_costs_are_refused(model, a, b, c, field):
    with pytest.raises(InputError) as info:
        cost_model(model, a, b, c, "allocation.costs.q1")
    assert info.value.field == "allocation.costs.q1" + field


def test_infeasible_lower_bound_names_joint_and_envelope(small):
    costs = [Reciprocal(0, 1e-4)] * 2
    bounds = Bounds(np.array([2e-3, 0.0]), np.full(2, np.inf))  # 2 mm prismatic, 1 mm cube
    with pytest.raises(InfeasibleError, match=r"envelope 0 .*q\d \(") as info:
        min_cost(small, costs, bounds)
    assert "lower bounds" in str(info.value)


def test_unbounded_joint_without_upper_bound_is_named(problems):
    problem = problems["benhabib1987-cone-0.5deg"]
    groups = Groups(("prismatic", "revolute"), ((0, 1, 2), (3, 4, 5)))
    allocator = Allocator(problem.robot, problem.configurations, problem.envelopes, groups)
    costs = [Reciprocal(0, 1e-4)] * 2
    with pytest.raises(UnboundedError, match="q1, q2, q3"):
        min_cost(allocator, costs, Bounds(np.zeros(2), np.full(2, np.inf)))
    bounded = min_cost(allocator, costs, Bounds(np.zeros(2), np.array([1e-3, np.inf])))
    assert bounded.group_tolerances[0] == pytest.approx(1e-3, rel=1e-6)  # at its upper bound
    assert bounded.at_bound == {"prismatic": "upper"}


def _planar_boundary(problem, Q, j):
    """largest(other): the largest tolerance of joint j of the planar 2R that meets every
    envelope with the other joint's at `other`, in closed form from the Jacobians (worst
    case, t >= 0): a row i gives |J_ij| t_j + |J_ik| t_k <= c_i; a Euclidean envelope, for
    the two relative signs s, |a|^2 t_j^2 + 2 s (a.b) t_j t_k + |b|^2 t_k^2 <= R^2 (a, b
    the columns of joints j and k)."""
    J = {frame: problem.robot.jacobian(Q, frame) for frame in ("base", "tool")}

    def largest(t2):
        best = np.inf
        for e in problem.envelopes:
            rows = J[e.frame][:, list(e.rows), :]
            a, b = rows[..., j], rows[..., 1 - j]
            if e.euclidean:
                aa, bb = (a * a).sum(1), (b * b).sum(1)
                for s in (1.0, -1.0):
                    ab = s * (a * b).sum(1) * t2
                    disc = ab**2 - aa * (bb * t2**2 - e.limits[0] ** 2)
                    if np.any(disc < 0):
                        return -np.inf
                    best = min(best, float(((-ab + np.sqrt(disc)) / aa).min()))
            else:
                c = np.array(e.limits)
                a, b = np.abs(a), np.abs(b)
                moving = a > 0
                best = min(best, float(((c - b * t2)[moving] / a[moving]).min()))
        return best

    return largest


STEEP = [cost_model("michael-siddall", 1.0, 60.0, 0.0, "q1"),
         cost_model("reciprocal", 1.0, 1e-3, 0.0, "q2")]


@pytest.fixture(scope="module")
def steep(problems):
    """A reviewer's case on the planar 2R: a Michael-Siddall cost t^-60 on q1 (the objective
    spans ~1e170 over the box), and the cheapest point on the boundary by a closed-form
    search of the test's own. Every cost falls as tolerances loosen, so the optimum is on
    the boundary t1 = t1_max(t2): a 2001-point grid in log t2 from 1e-200 to the q2 axis
    intercept, then a bounded scalar minimisation of log(total cost) around the best point."""
    problem = problems["planar2r"]
    Q = problem.configurations[:100]
    allocator = Allocator(problem.robot, Q, problem.envelopes, Groups.each_joint(problem.robot))
    result = min_cost(allocator, STEEP, Bounds(np.zeros(2), np.full(2, np.inf)))
    t1_max = _planar_boundary(problem, Q, 0)
    y = _planar_boundary(problem, Q, 1)(0.0)  # the q2 axis intercept

    def log_total(u):
        t2 = np.exp(u)
        t1 = t1_max(t2)
        if not t1 > 0:
            return np.inf
        with np.errstate(over="ignore"):  # t1 -> 0 near the q2 axis: t1^-60 is inf there
            return float(np.log(STEEP[0].value(t1) + STEEP[1].value(t2)))

    grid = np.linspace(np.log(1e-200), np.log(y), 2001)
    i = int(np.argmin([log_total(u) for u in grid]))
    best = minimize_scalar(log_total, bounds=(grid[max(i - 1, 0)], grid[min(i + 1, 2000)]),
                           method="bounded", options={"xatol": 1e-10})
    t2 = float(np.exp(best.x))
    return allocator, result, np.array([t1_max(t2), t2]), float(np.exp(best.fun))


def test_steep_costs_are_solved_feasibly(steep):
    """min_cost returns on the steep costs, feasibly (brute force, 1e-6: the allowed
    overrun)."""
    allocator, result, best_t, _ = steep
    J = {frame: allocator.robot.jacobian(allocator.Q, frame) for frame in ("base", "tool")}
    for t in (result.tolerances, best_t):  # both feasible: the reference point is a real one
        assert max(brute_force(e, J[e.frame], t).max() for e in allocator.envelopes) <= 1 + 1e-6


def test_steep_costs_reach_the_boundary_optimum(steep):
    """The optimum is no dearer than the boundary search's feasible point, to 1e-8 (the
    search's point is feasible by brute force, above). Before the certificate the cone
    program stopped at 4.43608e170 (t = 1.431803e-3, 2.2e-7), 0.40 % above 4.41833e170
    (t1 = 1.431899e-3, the q1 axis intercept, and t2 ~ 0): issue 10."""
    _, result, _, best_cost = steep
    assert result.total_cost <= best_cost * (1 + 1e-8)


def test_flat_costs_are_solved(problems):
    """An exponential cost nearly flat (c = 1e-9 per rad) was refused ("too flat"); it is
    well posed. With c t ~ 1e-12 the cost is b (1 - c t) to 1e-24, so the optimum maximises
    t1 + t2 on the boundary: found by the test's own closed-form boundary search (grid in
    t2, then a bounded scalar maximisation), to 1e-7 relative in t1 + t2 (the search's own
    precision is ~1e-10)."""
    problem = problems["planar2r"]
    Q = problem.configurations[:100]
    allocator = Allocator(problem.robot, Q, problem.envelopes, Groups.each_joint(problem.robot))
    flat = [cost_model("exponential", 0.0, 1.0, 1e-9, "q")] * 2
    result = min_cost(allocator, flat, Bounds(np.zeros(2), np.full(2, np.inf)))
    t1_max = _planar_boundary(problem, Q, 0)
    y = _planar_boundary(problem, Q, 1)(0.0)
    grid = np.linspace(0.0, y, 2001)
    sums = [t1_max(t2) + t2 for t2 in grid]
    i = int(np.argmax(sums))
    best = minimize_scalar(lambda t2: -(t1_max(t2) + t2), bounds=(grid[max(i - 1, 0)],
                           grid[min(i + 1, 2000)]), method="bounded", options={"xatol": 1e-14})
    assert result.tolerances.sum() == pytest.approx(-best.fun, rel=1e-7)


def test_the_certificate_refuses_feasible_points_that_are_not_optimal(problems):
    """The certificate is a proof only if it can fail: on the 2R arm with exponential costs
    (finite at t = 0), points on the boundary that a boundary search of the test's own shows
    to be dearer than its optimum, and the log program's valley (q1 at 1e-12 of its scale,
    where its slope vanishes), must fail; the search's optimum must pass."""
    from toldesign.synthesis.certificate import certify_optimum

    problem = problems["planar2r"]
    Q = problem.configurations[:100]
    allocator = Allocator(problem.robot, Q, problem.envelopes, Groups.each_joint(problem.robot))
    costs = [cost_model("exponential", 0.0, 0.822, 2.17e6, "q1"),
             cost_model("exponential", 0.0, 402.0, 1402.0, "q2")]
    none = Bounds(np.zeros(2), np.full(2, np.inf))
    d = np.array([allocator.closed_form_ray(np.eye(2)[g])[0] for g in range(2)])

    def total(x):
        return sum(float(c.value(v)) for c, v in zip(costs, x, strict=True))

    def gradient(x):
        return np.array([float(c.slope(v)) for c, v in zip(costs, x, strict=True)])

    def on_boundary(theta):
        k = np.array([np.cos(theta), np.sin(theta)])
        return k * allocator.closed_form_ray(k)[0]

    # the optimum lies on the triangle's edge x1 + x2 = 2 mrad (rz = dq1 + dq2 everywhere),
    # where the costs' slopes are equal: b1 c1 exp(-c1 x1) = b2 c2 exp(-c2 (T - x1))
    T = 2e-3
    (m1, m2) = costs
    x1 = brentq(lambda x: m1.b * m1.c * np.exp(-m1.c * x) - m2.b * m2.c * np.exp(-m2.c * (T - x)),
                1e-12, T - 1e-12, xtol=1e-20, rtol=1e-15)
    optimum = np.array([x1, T - x1])
    J = {frame: allocator.robot.jacobian(Q, frame) for frame in ("base", "tool")}
    assert max(brute_force(e, J[e.frame], optimum).max() for e in allocator.envelopes) \
        <= 1 + 1e-12  # on the edge, inside the sphere
    dearer = [on_boundary(0.0), on_boundary(np.pi / 2), optimum * [10, 1 - 9 * x1 / (T - x1)],
              np.array([1e-12 * d[0], on_boundary(np.pi / 2)[1] * (1 - 1e-9)])]
    for x in dearer:
        assert total(x) > total(optimum) * (1 + 1e-4)  # the search says so
        assert not certify_optimum(allocator, x, gradient(x), none, d, "test", True).passed
    assert certify_optimum(allocator, optimum, gradient(optimum), none, d, "test", True).passed


@pytest.mark.parametrize("model", MODELS)
def test_the_casadi_cost_change_is_the_formula(model):
    # The CasADi form the log program (IPOPT) minimises, (C(t) - C(ref)) / scale, against
    # the docs' formula's difference at t away from ref. The reference cancels: C is ~3 and
    # the differences >= 1e-4 here, so its rounding is <= 3 * 2.2e-16 / 1e-4 ~ 1e-11
    # relative; 1e-9 allows for it.
    from casadi import DM

    from toldesign.synthesis.cost_expressions import casadi_cost_change

    a, b, c = _coefficients(model)
    cost = cost_model(model, a, b, c, "x")
    ref, scale = 3e-3, 7.0
    for t in (1e-4, 1e-3, 1e-2):
        got = float(casadi_cost_change(cost, DM(t), ref, scale))
        expected = (COST_FORMULAS[model](t, a, b, c) - COST_FORMULAS[model](ref, a, b, c))
        assert got == pytest.approx(expected / scale, rel=1e-9)
