"""Statistical semantics against sampled joint errors.

References: sample standard deviations of linearised errors under drawn joint errors (the
relative error of a standard deviation from n draws is ~1/sqrt(2n): 0.2 % at n = 1e5, so
1.5 %); the normal distribution's 2 Phi(z) - 1, measured within its Wilson interval.
"""

import numpy as np
import pytest
from conftest import random_configurations
from scipy.stats import norm

from toldesign.analysis.statistics import joint_errors, yield_report
from toldesign.model import envelopes as env
from toldesign.model.groups import Groups
from toldesign.model.semantics import Statistical
from toldesign.synthesis.allocator import Allocator


@pytest.mark.parametrize("statistical", [Statistical(), Statistical("normal", 2.0, 3.0),
                                         Statistical("uniform", z_e=2.0)])
def test_gauge_is_z_e_standard_deviations(problems, statistical):
    robot = problems["stanford"].robot
    q = random_configurations(robot, 1, seed=5)
    t = np.random.default_rng(1).uniform(1e-4, 1e-3, robot.dof)
    dq = joint_errors(t, statistical, 100_000, np.random.default_rng(2))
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
    """One triangle (one row): at the tight configuration, the error is normal with
    z_e standard deviations = the limit, so the yield there is 2 Phi(z_e) - 1 exactly."""
    problem = problems["planar2r"]
    statistical = Statistical("normal", z_t=3.0, z_e=2.0)
    envelopes = [env.triangle("z", 2e-3)]
    allocator = Allocator(problem.robot, problem.configurations, envelopes,
                          Groups.each_joint(problem.robot), statistical)
    t = allocator.ray(np.array([1.0, 1.0])).tolerances
    report = yield_report(problem.robot, problem.configurations, envelopes, t, statistical,
                          draws=100_000, seed=3)
    expected = 2 * norm.cdf(2.0) - 1
    assert report.predicted_component == pytest.approx(expected, rel=1e-12)
    assert report.worst.low <= expected <= report.worst.high
    # rz = dq1 + dq2 at every configuration of a planar arm: the workspace yield is the same
    assert report.workspace.low <= expected <= report.workspace.high


def test_euclidean_yield_meets_markov_not_the_component_bound(problems):
    """A cone (two rotation components) at z_e = 1: Markov guarantees 1 - 1/z_e^2 = 0; two
    isotropic components would give 1 - exp(-1) = 0.632 < 2 Phi(1) - 1 = 0.683, so the
    component figure must not be claimed for it (a reviewer measured 0.6325 here)."""
    problem = problems["benhabib1987-fig10"]
    statistical = Statistical("normal", z_t=3.0, z_e=1.0)
    envelopes = [problem.envelopes[1]]  # the cone
    allocator = Allocator(problem.robot, problem.configurations, envelopes,
                          Groups(("revolute",), ((3, 4, 5),)), statistical)
    t = allocator.ray(np.array([1.0])).tolerances
    report = yield_report(problem.robot, problem.configurations, envelopes, t, statistical,
                          draws=100_000, seed=4)
    assert report.predicted_euclidean == 0.0
    assert report.worst.high < report.predicted_component  # below 2 Phi(1) - 1 = 0.683
    assert report.worst.low > 1 - np.exp(-1.0) - 0.02  # near the isotropic 0.632


def test_solve_problem_reports_a_yield_per_result(problems):
    from toldesign.synthesis.inverse import solve_problem

    solution = solve_problem(problems["benhabib1987-fig10"], "statistical")
    assert len(solution.yields) == len(solution.results) == 6
    for y in solution.yields:
        assert y.predicted_component == pytest.approx(2 * norm.cdf(3.0) - 1, rel=1e-12)
        assert y.predicted_euclidean == pytest.approx(1 - 1 / 9, rel=1e-12)
        assert y.worst.fraction <= y.workspace.high  # the worst sample is no better than all
    assert solve_problem(problems["benhabib1987-fig10"]).yields is None
