"""The convex allocation program against bisection and brute-force vertex enumeration.

References: an independent bisection on the numeric utilisation (monotone along a ray from a
feasible start; envelopes.py, itself checked against brute-force vertex enumeration in
test_direct.py), and brute force (tests/helpers.py) on the bundled problems. The program
(Clarabel, gap tolerance 1e-10) must agree with them to 1e-8 relative: measured <= 1.6e-11 on
these rays and 1.5e-9 on the bundled ones. `Allocator.ray` itself refuses gaps above 1e-6 to
its own closed form, so 1e-6 would check nothing.
"""

import cvxpy as cp
import numpy as np
import pytest
from helpers import ALL_TYPES, brute_force, random_configurations

from toldesign.analysis.direct import jacobians
from toldesign.errors import InfeasibleError, UnboundedError
from toldesign.model import envelopes as env
from toldesign.model.groups import Groups
from toldesign.model.semantics import Statistical, as_semantics
from toldesign.synthesis.allocator import Allocator
from toldesign.synthesis.constraints import envelope_constraints
from toldesign.synthesis.inverse import solve_rays

SEMANTICS = ("worst-case", "paper", "abs-bound", Statistical(), Statistical("uniform", z_e=2.0))


def bisect_scale(allocator, direction, t0):
    """Largest s with utilisation(t0 + direction s) <= 1, by bisection on the numbers alone."""
    lo, hi = 0.0, 1.0
    while allocator.utilisation(t0 + direction * hi)[0] <= 1:
        hi *= 2
    for _ in range(80):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if allocator.utilisation(t0 + direction * mid)[0] <= 1 else (lo, mid)
    return lo


@pytest.mark.parametrize("semantics", SEMANTICS)
@pytest.mark.parametrize("envelope", ALL_TYPES, ids=lambda e: f"{e.kind}-{e.frame}-{e.rows}")
def test_constraint_and_numeric_utilisation_agree(problems, envelope, semantics):
    """(a) numeric utilisation and (b) the cvxpy constraint accept and reject the same t."""
    robot = problems["puma560"].robot
    Q = random_configurations(robot, 40, seed=8)
    A = envelope.scaled_rows(jacobians(robot, Q, [envelope])[envelope.frame])
    rng = np.random.default_rng(0)
    x = cp.Variable(robot.dof)
    constraints = envelope_constraints(envelope, A, as_semantics(semantics), np.eye(robot.dof),
                                       np.zeros(robot.dof), x)
    for _ in range(5):
        t = rng.uniform(0.1, 1.0, robot.dof)
        u = envelope.utilisation(A, t, semantics)[0].max()
        for factor, inside in ((1 - 1e-4, True), (1 + 1e-4, False)):
            x.value = t / u * factor
            worst = max(float(np.max(c.violation())) for c in constraints)
            assert (worst <= 0) == inside, (factor, worst)


@pytest.mark.parametrize("semantics", SEMANTICS)
@pytest.mark.slow
def test_ray_program_equals_closed_form_and_bisection(problems, semantics):
    robot = problems["stanford"].robot
    Q = random_configurations(robot, 150, seed=12)
    groups = Groups(("arm", "slide", "wrist"), ((0, 1), (2,), (3, 4, 5)))
    allocator = Allocator(robot, Q, ALL_TYPES, groups, semantics)
    for k in ([1.0, 1.0, 1.0], [1e-3, 1.0, 0.5], [2.0, 0.01, 1.0]):
        result = allocator.ray(np.array(k), cross_check=True)
        direction = groups.matrix(robot.dof) @ np.array(k)
        expected = bisect_scale(allocator, direction, np.zeros(robot.dof))
        assert abs(result.scale / expected - 1) <= 1e-8
        assert result.closed_form_scale == pytest.approx(expected, rel=1e-12)
        assert result.utilisation >= 1 - 1e-8  # (<= 1 + 1e-6 is what ray() enforces)
        np.testing.assert_allclose(result.tolerances, direction * expected, rtol=1e-8, atol=0)
        over, _ = allocator.utilisation(direction * expected * (1 + 1e-6))
        assert over > 1  # the boundary is tight, not merely feasible


@pytest.mark.parametrize("semantics", SEMANTICS)
def test_ray_with_fixed_joints(problems, semantics):
    """Held tolerances make the constraints affine in s; closed form and program still agree."""
    robot = problems["benhabib1987"].robot
    Q = random_configurations(robot, 200, seed=4)
    fixed = np.array([0, 0, 0, 2e-4, 1e-4, 3e-4])
    groups = Groups(("prismatic",), ((0, 1, 2),))
    allocator = Allocator(robot, Q, ALL_TYPES[:3], groups, semantics, fixed)
    result = allocator.ray(np.array([1.0]), cross_check=True)
    direction = groups.matrix(robot.dof) @ np.array([1.0])
    expected = bisect_scale(allocator, direction, fixed)
    assert abs(result.scale / expected - 1) <= 1e-8
    assert result.closed_form_scale == pytest.approx(expected, rel=1e-12)
    # the held joints keep their tolerances, the group gets the bisected scale
    np.testing.assert_allclose(result.tolerances, fixed + direction * expected, rtol=1e-8, atol=0)


@pytest.mark.parametrize("name", ["benhabib1987", "puma560", "cobra600", "planar2r",
                                  "benhabib1987-cone-0.5deg"])
def test_bundled_allocations_are_tight_and_feasible(problems, name):
    # By brute force over all sign vertices at every sampled configuration: the tolerances
    # reach utilisation 1 to 1e-8 (measured <= 1.5e-9: Clarabel's 1e-10 gap), 1e-5 more
    # overruns by ~1e-5, and the named configuration and row are tight (to 1e-8 likewise).
    problem = problems[name]
    Q = problem.configurations
    J = {frame: problem.robot.jacobian(Q, frame) for frame in ("base", "tool")}
    for result in solve_rays(problem):
        t = result.tolerances
        worst = max(brute_force(e, J[e.frame], t).max() for e in problem.envelopes)
        assert worst == pytest.approx(1.0, abs=1e-8)
        over = max(brute_force(e, J[e.frame], t * (1 + 1e-5)).max() for e in problem.envelopes)
        assert over > 1 + 5e-6
        a = result.active
        envelope = problem.envelopes[a.envelope]
        at = J[envelope.frame][[a.configuration]]
        assert brute_force(envelope, at, t)[0] == pytest.approx(1.0, abs=1e-8)
        if envelope.euclidean:
            assert a.row is None
        else:  # the named row alone is tight there
            i = envelope.row_names.index(a.row)
            row = env.Envelope(envelope.kind, envelope.frame, (envelope.rows[i],),
                               (envelope.limits[i],), False)
            assert brute_force(row, at, t)[0] == pytest.approx(1.0, abs=1e-8)


def test_unbounded_joint_is_named(problems):
    problem = problems["benhabib1987-cone-0.5deg"]
    groups = Groups(("prismatic", "revolute"), ((0, 1, 2), (3, 4, 5)))
    allocator = Allocator(problem.robot, problem.configurations, problem.envelopes, groups)
    with pytest.raises(UnboundedError, match="q1, q2, q3"):
        allocator.ray(np.array([1.0, 1.0]))


def test_infeasible_fixed_tolerance_is_named(problems):
    problem = problems["benhabib1987"]
    groups = Groups(("revolute",), ((3, 4, 5),))
    fixed = np.array([2e-3, 0, 0, 0, 0, 0])  # 2 mm on q1 alone breaks the 1 mm cube
    with pytest.raises(InfeasibleError, match="q1"):
        Allocator(problem.robot, problem.configurations, problem.envelopes, groups,
                  fixed=fixed)
