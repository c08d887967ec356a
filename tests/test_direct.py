"""Direct analysis against brute force and closed forms.

Brute force: every one of the 2^N sign vertices dq = s * t of the joint-error box, the error
e = J dq and each envelope's requirement evaluated on e directly (max |e_i| / c_i, or
||e|| / R). The envelope code uses other formulas (abs-sums, half the vertices), so agreement
to 1e-12 relative (rounding only) checks both the formula and the vertex argument.
"""

import itertools

import numpy as np
import pytest
from conftest import random_configurations

from toldesign.analysis.direct import direct_analysis, jacobians
from toldesign.model import envelopes as env

ALL_TYPES = [
    env.prism((1e-3, 2e-3, 0.5e-3), "tool"),
    env.prism((1e-3, 1e-3, 1e-3), "base"),
    env.sphere(1e-3),
    env.cone("z", 2e-3),
    env.cone("x", 3e-3),
    env.pyramid("z", (1e-3, 2e-3)),
    env.pyramid("y", (2e-3, 1e-3)),
    env.triangle("y", 1e-3),
    env.triangle("z", 2e-3),
]


def brute_force(envelope, J, t):
    """Largest utilisation over the 2^N vertices of the box |dq| <= t, per configuration."""
    rows = J[:, list(envelope.rows), :]
    best = np.zeros(len(J))
    for signs in itertools.product((1.0, -1.0), repeat=len(t)):
        e = rows @ (np.array(signs) * t)
        if envelope.euclidean:
            value = np.linalg.norm(e, axis=1) / envelope.limits[0]
        else:
            value = (np.abs(e) / np.array(envelope.limits)).max(axis=1)
        best = np.maximum(best, value)
    return best


@pytest.mark.parametrize("name", ["planar2r", "cobra600", "benhabib1987", "puma560"])
@pytest.mark.parametrize("envelope", ALL_TYPES, ids=lambda e: f"{e.kind}-{e.frame}-{e.rows}")
def test_worst_case_equals_vertex_enumeration(problems, name, envelope):
    robot = problems[name].robot
    Q = random_configurations(robot, 60, seed=1)
    t = np.random.default_rng(4).uniform(0.2e-3, 1e-3, robot.dof)
    J = robot.jacobian(Q, envelope.frame)
    if np.abs(J[:, list(envelope.rows)]).max() < 1e-9:
        pytest.skip(f"{name} does not move {envelope.row_names}")
    values, _ = envelope.utilisation(envelope.scaled_rows(J), t, "worst-case")
    expected = brute_force(envelope, J, t)
    assert expected.max() > 0.05  # the check is not vacuous
    np.testing.assert_allclose(values, expected, rtol=1e-12, atol=0)


@pytest.mark.parametrize("envelope", ALL_TYPES, ids=lambda e: f"{e.kind}-{e.frame}-{e.rows}")
def test_paper_reading_is_the_all_plus_vertex(problems, envelope):
    robot = problems["benhabib1987"].robot
    Q = random_configurations(robot, 60, seed=9)
    t = np.full(robot.dof, 0.5e-3)
    J = robot.jacobian(Q, envelope.frame)
    A = envelope.scaled_rows(J)
    paper, _ = envelope.utilisation(A, t, "paper")
    e = J[:, list(envelope.rows), :] @ t  # every joint error at +t_j (eq. 17 as printed)
    if envelope.euclidean:
        expected = np.linalg.norm(e, axis=1) / envelope.limits[0]
    else:
        expected = (np.abs(e) / np.array(envelope.limits)).max(axis=1)
    np.testing.assert_allclose(paper, expected, rtol=1e-12)
    worst, _ = envelope.utilisation(A, t, "worst-case")
    bound, _ = envelope.utilisation(A, t, "abs-bound")
    assert np.all(paper <= worst * (1 + 1e-12))
    assert np.all(worst <= bound * (1 + 1e-12))
    if envelope.kind == "cone" and envelope.rows == (3, 4):
        # Table II's cone: for k_j = 1 the abs-bound gives alpha/2, the exact case alpha/sqrt(2)
        # (paper-findings.md, section 2), so the bound is strictly conservative somewhere.
        assert np.any(worst < bound * (1 - 1e-3))


def test_direct_analysis_closed_form_planar_2r(problems):
    """Only q1 in error: the tool point moves by t1 * r, r = |p| = sqrt(l1^2+l2^2+2 l1 l2 c2),
    largest at q2 = 0: (l1 + l2) t1. The tool turns by t1 about z."""
    robot = problems["planar2r"].robot
    Q = np.array([[0.3, 1.0], [-1.2, 0.0], [2.0, -2.0], [0.1, 0.5]])
    t = np.array([1e-3, 0.0])
    sphere, triangle = env.sphere(1e-3), env.triangle("z", 2e-3)
    results = direct_analysis(robot, Q, [sphere, triangle], t)
    assert results[0].configuration_index == 1
    np.testing.assert_allclose(results[0].error, 0.7 * 1e-3, rtol=1e-12)
    np.testing.assert_allclose(results[0].utilisation, 0.7, rtol=1e-12)
    np.testing.assert_array_equal(results[0].configuration, Q[1])
    assert results[0].row is None and results[0].passed
    np.testing.assert_allclose(results[1].error, 1e-3, rtol=1e-12)
    assert results[1].row == "rz" and results[1].utilisation == pytest.approx(0.5, rel=1e-12)


def test_direct_analysis_reports_the_peak(problems):
    problem = problems["puma560"]
    robot, Q = problem.robot, problem.configurations
    t = np.full(robot.dof, 1e-4)
    results = direct_analysis(robot, Q, problem.envelopes, t)
    J = jacobians(robot, Q, problem.envelopes)
    for r, envelope in zip(results, problem.envelopes, strict=True):
        values = brute_force(envelope, J[envelope.frame], t)
        assert r.utilisation == pytest.approx(values.max(), rel=1e-12)
        assert r.configuration_index == int(values.argmax())
        assert r.passed == (values.max() <= 1.0)
