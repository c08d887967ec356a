"""Statistical semantics against joint errors drawn here and counted by hand.

References: joint errors drawn in the test with numpy (normal with sigma = t / z_t, or uniform
on [-t, t]), never by the code's sampler; sample standard deviations of the linearised errors
(the relative error of a standard deviation from n draws is ~1/sqrt(2n): 0.2 % at n = 1e5,
so 1.5 %); yields counted by hand on the drawn errors, compared within 4 binomial standard
deviations (sqrt(p (1 - p) / n), or of the difference of two independent estimates); the
normal distribution's 2 Phi(z) - 1 and the planar arm's rz = dq1 + dq2 as closed forms.
"""

import numpy as np
import pytest
from helpers import random_configurations
from scipy.stats import norm

from toldesign.analysis.statistics import yield_report
from toldesign.model import envelopes as env
from toldesign.model.groups import Groups
from toldesign.model.semantics import Statistical
from toldesign.synthesis.allocator import Allocator


def draws(t, statistical, count, seed):
    """(count, N) joint errors as the README states them."""
    rng = np.random.default_rng(seed)
    if statistical.distribution == "normal":
        return rng.normal(0.0, t / statistical.z_t, (count, len(t)))
    return rng.uniform(-t, t, (count, len(t)))


def sd(p, *counts):
    """Binomial standard deviation of a fraction p from `counts` draws (of the difference of
    independent estimates, if several); p kept one draw away from 0 and 1, so that a count
    with no failures is not taken for certainty."""
    p = min(max(p, 1 / min(counts)), 1 - 1 / min(counts))
    return float(np.sqrt(p * (1 - p) * sum(1 / n for n in counts)))


@pytest.mark.parametrize("statistical", [Statistical(), Statistical("normal", 2.0, 3.0),
                                         Statistical("uniform", z_e=2.0)])
def test_gauge_is_z_e_standard_deviations(problems, statistical):
    robot = problems["stanford"].robot
    q = random_configurations(robot, 1, seed=5)
    t = np.random.default_rng(1).uniform(1e-4, 1e-3, robot.dof)
    dq = draws(t, statistical, 100_000, seed=2)
    for envelope in (env.prism((1e-3, 2e-3, 1e-3), "base"), env.sphere(1e-3),
                     env.cone("z", 2e-3), env.triangle("z", 1e-3)):
        A = envelope.scaled_rows(robot.jacobian(q, envelope.frame))
        e = dq @ A[0].T  # (draws, r) errors relative to their limits
        gauge = envelope.utilisation(A, t, statistical)[0][0]
        if envelope.euclidean:
            expected = statistical.z_e * np.sqrt(np.mean(np.sum(e**2, axis=1)))
        else:
            expected = statistical.z_e * e.std(axis=0).max()
        assert gauge == pytest.approx(expected, rel=0.015)


def test_yield_at_the_worst_configuration_is_two_phi_z(problems):
    """One triangle (one row) on the planar 2R: the tool turns by rz = dq1 + dq2 at every
    configuration, so with the allocation tight (z_e = 2 standard deviations fill the 2 mrad
    limit) the yield is 2 Phi(2) - 1 = 0.9545 everywhere. Counted by hand on 200 000 normal
    draws of the test's own; the report's prediction and its two Monte Carlo yields (100 000
    draws each) must agree with that count."""
    problem = problems["planar2r"]
    statistical = Statistical("normal", z_t=3.0, z_e=2.0)
    envelopes = [env.triangle("z", 2e-3)]
    allocator = Allocator(problem.robot, problem.configurations, envelopes,
                          Groups.each_joint(problem.robot), statistical)
    t = allocator.ray(np.array([1.0, 1.0])).tolerances
    n = 200_000
    dq = draws(t, statistical, n, seed=99)
    measured = float(np.mean(np.abs(dq[:, 0] + dq[:, 1]) <= 2e-3))
    expected = 2 * norm.cdf(2.0) - 1
    assert measured == pytest.approx(expected, abs=4 * sd(expected, n))
    report = yield_report(problem.robot, problem.configurations, envelopes, t, statistical,
                          draws=100_000, seed=3)
    assert report.predicted_component == pytest.approx(measured, abs=4 * sd(expected, n))
    for estimate in (report.worst, report.workspace):  # the same yield everywhere
        assert estimate.fraction == pytest.approx(measured, abs=4 * sd(expected, n,
                                                                       estimate.draws))
        assert estimate.low <= expected <= estimate.high


@pytest.mark.parametrize("z_e", [1.0, 2.0])
def test_euclidean_yield_meets_markov_not_the_component_bound(problems, z_e):
    """A cone (two rotation components) at its tight configuration, counted by hand on
    200 000 draws. Markov's 1 - 1/z_e^2 (0 and 0.75) is a bound. At z_e = 1, two isotropic
    components would give 1 - exp(-1) = 0.632 < 2 Phi(1) - 1 = 0.683, so the component
    figure must not be claimed for it: the count is below it (measured 0.631)."""
    problem = problems["benhabib1987-fig10"]
    statistical = Statistical("normal", z_t=3.0, z_e=z_e)
    cone = problem.envelopes[1]
    allocator = Allocator(problem.robot, problem.configurations, [cone],
                          Groups(("revolute",), ((3, 4, 5),)), statistical)
    t = allocator.ray(np.array([1.0])).tolerances
    # the README's gauge z_e ||J sigma||_F / alpha, from the Jacobian: 1 at the worst
    # configuration, to the ray's accuracy (1e-8)
    J = problem.robot.jacobian(problem.configurations, "tool")[:, list(cone.rows), :]
    sigma = t / statistical.z_t
    gauge = z_e * np.sqrt(((J * sigma) ** 2).sum(axis=(1, 2))) / cone.limits[0]
    m = int(np.argmax(gauge))
    assert gauge[m] == pytest.approx(1.0, abs=1e-8)
    n = 200_000
    inside = float(np.mean(np.linalg.norm(draws(t, statistical, n, seed=5) @ J[m].T, axis=1)
                           <= cone.limits[0]))
    report = yield_report(problem.robot, problem.configurations, [cone], t, statistical,
                          draws=100_000, seed=4)
    assert report.worst_configuration == m
    assert report.worst.fraction == pytest.approx(inside, abs=4 * sd(inside, n,
                                                                     report.worst.draws))
    assert inside >= report.predicted_euclidean - 4 * sd(inside, n)
    if z_e == 1.0:
        assert inside < 2 * norm.cdf(1.0) - 1 - 0.01
        assert report.worst.low > 1 - np.exp(-1.0) - 0.02  # near the isotropic 0.632


@pytest.mark.slow
def test_solve_problem_reports_a_yield_per_result(problems):
    """Fig. 10's cube and cone under the problem's statistical semantics, each result's
    yields against a count by hand at the worst configuration it names (50 000 draws):
    every cube component inside at least 2 Phi(z_e) - 1 of the time and the cone at least
    Markov's 1 - 1/z_e^2, as predicted (less 4 standard deviations); where the cube is the
    tight envelope (k >= 1), its tightest component at 2 Phi(z_e) - 1 itself (measured
    0.99676..0.99730 against 0.99730); and all at once as often as the report's Monte Carlo
    says."""
    from toldesign.synthesis.inverse import solve_problem

    problem = problems["benhabib1987-fig10"]
    solution = solve_problem(problem, "statistical")
    assert len(solution.yields) == len(solution.results)
    cube, cone = problem.envelopes
    J = {e: problem.robot.jacobian(problem.configurations, e.frame)[:, list(e.rows), :]
         for e in (cube, cone)}
    n = 50_000
    for seed, (y, result) in enumerate(zip(solution.yields, solution.results, strict=True)):
        m = y.worst_configuration
        dq = draws(result.tolerances, y.statistical, n, seed)
        components = np.abs(dq @ J[cube][m].T) <= np.array(cube.limits)  # (n, 3)
        tilt = np.linalg.norm(dq @ J[cone][m].T, axis=1) <= cone.limits[0]
        p = y.predicted_component
        assert np.all(components.mean(axis=0) >= p - 4 * sd(p, n))
        if result.active.envelope == 0:  # the cube is tight there
            assert components.mean(axis=0).min() == pytest.approx(p, abs=4 * sd(p, n))
        assert tilt.mean() >= y.predicted_euclidean - 4 * sd(y.predicted_euclidean, n)
        both = float(np.mean(components.all(axis=1) & tilt))
        pooled = (both * n + y.worst.fraction * y.worst.draws) / (n + y.worst.draws)
        assert y.worst.fraction == pytest.approx(both, abs=4 * sd(pooled, n, y.worst.draws))
        assert y.worst.fraction <= y.workspace.high  # the worst sample is no better than all
    assert solve_problem(problem).yields is None


def test_the_statistical_semantics_says_its_parameters():
    """What the JSON and the text output carry (mutation testing found neither held): the
    parameters as given, and a uniform distribution without a z_t."""
    normal, uniform = Statistical("normal", 2.0, 3.0), Statistical("uniform", z_e=2.5)
    assert normal.to_dict() == {"name": "statistical", "distribution": "normal", "z_t": 2.0,
                                "z_e": 3.0}
    assert str(normal) == "statistical (normal, z_t = 2, z_e = 3)"
    assert str(uniform) == "statistical (uniform, z_e = 2.5)"
