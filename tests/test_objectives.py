"""Cost-optimal and maximum-volume allocations against a general solver and KKT conditions.

References: scipy's SLSQP from many starts on the same constraints, written from the
envelope pieces with numpy (no cvxpy); KKT stationarity recovered by non-negative least
squares on the active pieces, in scaled units (each tolerance divided by its optimum, the
cost by its optimum); and re-solving with a loosened envelope for the dual values.
"""

import cvxpy as cp
import numpy as np
import pytest
from conftest import random_configurations
from scipy.optimize import minimize, nnls

from toldesign.errors import InfeasibleError, InputError, SolverError, UnboundedError
from toldesign.model import envelopes as env
from toldesign.model.costs import MODELS, Reciprocal, cost_model
from toldesign.model.groups import Bounds, Groups
from toldesign.synthesis.allocator import Allocator
from toldesign.synthesis.cost_expressions import cost_expression
from toldesign.synthesis.objectives import max_volume, min_cost


def pieces_and_gradients(allocator, T):
    """Every piece's gauge at group tolerances T, and its gradient with respect to T."""
    t = allocator.t0 + allocator.P @ T
    values, grads = [], []
    for envelope, A in zip(allocator.envelopes, allocator.rows, strict=True):
        pieces = envelope.pieces(A, allocator.semantics)  # (M, K, r, N)
        e = pieces @ t  # (M, K, r)
        norm = np.linalg.norm(e, axis=-1)
        grad_t = np.einsum("mkr,mkrn->mkn", e / np.maximum(norm, 1e-300)[..., None], pieces)
        values.append(norm.ravel())
        grads.append((grad_t @ allocator.P).reshape(-1, len(T)))
    return np.concatenate(values), np.concatenate(grads)


def slsqp_best(allocator, objective, unit, starts, bounds):
    """Best SLSQP minimum of objective(T) over x = T / unit, from each start x0."""
    def gauges(x):
        return 1 - pieces_and_gradients(allocator, x * unit)[0]

    def jacobian(x):
        return -pieces_and_gradients(allocator, x * unit)[1] * unit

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
    values, grads = pieces_and_gradients(allocator, T)
    near = values > 1 - 1e-3
    lower_slack, upper_slack = 1 - bounds.lower / T, T / bounds.upper - 1
    normals = np.vstack([grads[near] * T, -np.eye(G), np.eye(G)])
    slack = np.concatenate([1 - values[near], lower_slack, -upper_slack])
    keep = slack < 1e-3
    multipliers, stationarity = nnls(normals[keep].T, -grad_f)
    assert stationarity < 1e-6 * np.linalg.norm(grad_f)
    assert multipliers @ slack[keep] < 1e-6 * np.linalg.norm(grad_f)
    assert values.max() <= 1 + 1e-6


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


@pytest.mark.parametrize("model", MODELS)
def test_cost_expression_equals_value_and_is_convex(model):
    c = {"exponential": 200.0, "power": 1.3, "michael-siddall": 50.0}.get(model, 0.0)
    b = 0.7 if model == "michael-siddall" else 2e-3
    cost = cost_model(model, 3.0, b, c, "x")
    tau = cp.Variable(pos=True)
    for d in (1e-4, 3e-3):
        expression = cost_expression(cost, tau, d)
        assert expression.is_convex()
        for value in (0.2, 1.0, 1.7):
            tau.value = value
            assert expression.value == pytest.approx(cost.value(d * value), rel=1e-12)
    t = np.linspace(1e-4, 1e-2, 50)
    assert np.all(np.diff(cost.value(t)) < 0)  # decreasing: looser is cheaper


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


def test_steep_and_flat_costs_are_solved_or_refused(problems):
    """A reviewer's cases on the planar 2R: a Michael-Siddall cost t^-60 (the objective
    spans ~1e170 over the box; once normalised at the first solution's cost the optimum is
    found: something must bind, since every cost falls as tolerances loosen), and an
    exponential cost too flat (c = 1e-9 per rad) to locate: refused, not returned."""
    problem = problems["planar2r"]
    allocator = Allocator(problem.robot, problem.configurations[:100], problem.envelopes,
                          Groups.each_joint(problem.robot))
    no_bounds = Bounds(np.zeros(2), np.full(2, np.inf))
    steep = [cost_model("michael-siddall", 1.0, 60.0, 0.0, "q1"),
             cost_model("reciprocal", 1.0, 1e-3, 0.0, "q2")]
    result = min_cost(allocator, steep, no_bounds)
    assert max(e.utilisation for e in result.envelopes) == pytest.approx(1, rel=1e-6)
    flat = [cost_model("exponential", 0.0, 1.0, 1e-9, "q")] * 2
    with pytest.raises(SolverError, match="too flat or too steep"):
        min_cost(allocator, flat, no_bounds)
