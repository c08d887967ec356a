"""Direct analysis against brute force, finite differences of fk, and closed forms.

Brute force (tests/helpers.py): every one of the 2^N sign vertices dq = s * t of the
joint-error box, the error e = J dq and each envelope's requirement evaluated on e directly
(max |e_i| / c_i, or ||e|| / R). The envelope code uses other formulas (abs-sums, half the
vertices), so agreement to 1e-12 relative (rounding only) checks both the formula and the
vertex argument.
"""

import numpy as np
import pytest
from helpers import ALL_TYPES, brute_force, fd_twist, random_configurations

from toldesign.analysis.direct import direct_analysis, jacobians
from toldesign.model import envelopes as env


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
    # Eq. (17) as printed: every joint error at +t_j at once, i.e. the tool's motion along +t.
    # Reference, without the Jacobian: a central difference of fk along t, (fk(q + h t) -
    # fk(q - h t)) / 2h with h = 1e-3 (dq = 5e-7): the position change and the skew part of
    # dR R^T (base) or R^T dR (tool). Truncation ~h^2 |t|^3 |d3 fk| ~ 1e-15 m; rounding ~eps /
    # 2h ~ 1e-13 m or rad, ~1e-10 of the 1..3 mm or mrad limits; measured <= 1.9e-10 in the
    # utilisation (relative errors reach 4e-9 where the utilisation is 2e-4), so 2e-9
    # absolute. A wrong reading (abs-sums, a frame slip) is off by 1e-3 or more.
    robot = problems["benhabib1987"].robot
    Q = random_configurations(robot, 60, seed=9)
    t = np.full(robot.dof, 0.5e-3)
    A = envelope.scaled_rows(robot.jacobian(Q, envelope.frame))
    paper, _ = envelope.utilisation(A, t, "paper")
    e = fd_twist(robot, Q, t, envelope.frame, h=1e-3)[:, list(envelope.rows)]
    if envelope.euclidean:
        expected = np.linalg.norm(e, axis=1) / envelope.limits[0]
    else:
        expected = (np.abs(e) / np.array(envelope.limits)).max(axis=1)
    np.testing.assert_allclose(paper, expected, rtol=0, atol=2e-9)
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
    # Two tolerance levels, so that the verdict is seen both ways: at 1e-4 both envelopes pass
    # (utilisation 0.35 and 0.07 by brute force), at 4e-4 the cube fails (1.40) and the cone
    # passes (0.29).
    problem = problems["puma560"]
    robot, Q = problem.robot, problem.configurations
    J = jacobians(robot, Q, problem.envelopes)
    verdicts = []
    for level in (1e-4, 4e-4):
        t = np.full(robot.dof, level)
        results = direct_analysis(robot, Q, problem.envelopes, t)
        for r, envelope in zip(results, problem.envelopes, strict=True):
            values = brute_force(envelope, J[envelope.frame], t)
            assert r.utilisation == pytest.approx(values.max(), rel=1e-12)
            assert r.configuration_index == int(values.argmax())
            assert r.passed == (values.max() <= 1.0)
            verdicts.append(r.passed)
    assert verdicts == [True, True, False, True]
