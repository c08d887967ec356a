"""Batched inverse kinematics against independent solutions.

- The UR5e: at 1,000 random reachable poses whose every branch has a manipulability of at
  least 1e-3 of the arm's largest, the branches `Solver.solve_all` finds are those of the
  UR5e's analytic inverse (`helpers.ur5e_inverse`, written from its DH table: not toldesign's
  kinematics), one for one, to 1e-9 rad modulo 2 pi. The tolerance: the iteration stops at
  the rounding floor of the pose residual (~1e-15 m and rad, at most 1e-10), and a joint
  error dq moves the pose by J dq, so the configuration is within residual / sigma_min(J)
  of the exact one, sigma_min being at least ~1e-3 at these poses (manipulability >= 1e-3
  of the largest); the closed form's residual is ~1e-15 too: the largest difference
  measured is 5.4e-12, and a wrong branch is off by far more (the nearest two branches of
  these poses are 2.8e-3 apart).
- The Panda (7 joints; q7 held, the self-motion coordinate): every pose reached from the
  configuration it was made from, to the residual (1e-10 m and rad).
- Every configuration returned is within its joint limits, and its forward kinematics as
  Pinocchio computes it (the chain written as a URDF by `helpers.urdf_of`) is the target
  pose to 1e-10 m and 1e-10 rad.
"""

import numpy as np
import pytest
from helpers import same_branches, ur5e_fk, ur5e_inverse, urdf_of

from toldesign import load_problem
from toldesign.kinematics import ik
from toldesign.kinematics.poses import rotation_log

POSES = 1000


@pytest.fixture(scope="module", params=["numeric", "closed form"])
def ur5e(request):
    """The poses, the test's analytic inverse of them, and the branches toldesign finds:
    by the multi-start LM (`numeric`), and by its own closed form for UR arms, polished and
    checked by LM (`kinematics.ik_analytic`)."""
    robot = load_problem("ur5e").robot
    rng = np.random.default_rng(2026)
    largest = ik.manipulability(robot.jacobian(rng.uniform(-np.pi, np.pi, (20000, 6)))).max()
    Q = rng.uniform(-np.pi, np.pi, (3 * POSES, 6))
    T = ur5e_fk(Q)
    analytic = ur5e_inverse(T)
    keep = []
    for m in range(len(T)):
        branches = analytic[m][~np.isnan(analytic[m]).any(axis=1)]
        w = ik.manipulability(robot.jacobian(branches))
        if w.min() >= 1e-3 * largest:
            keep.append(m)
    keep = keep[:POSES]
    assert len(keep) == POSES
    solver = ik.solver(robot)
    assert solver.closed_form is not None  # the UR5e's chain is recognised
    found = solver.solve_all(T[keep], numeric=request.param == "numeric")
    return robot, T[keep], analytic[keep], found


@pytest.mark.slow
def test_the_ur5e_branches_are_the_analytic_inverses(ur5e):
    robot, T, analytic, found = ur5e
    worst = 0.0
    for m in range(POSES):
        exact = analytic[m][~np.isnan(analytic[m]).any(axis=1)]
        same, difference = same_branches(found.configurations[found.pose == m], exact, 1e-9)
        assert same, (m, len(exact), int(found.counts[m]), difference)
        worst = max(worst, difference)
    assert 8 in found.counts and worst <= 1e-9  # measured 5.4e-12


def pinocchio_errors(robot, Q, T):
    """Position and rotation error of Pinocchio's fk at each configuration against T."""
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromXML(urdf_of(robot))
    data, tip = model.createData(), model.getFrameId("tip")
    order = [robot.joint_names.index(model.names[i]) for i in range(1, model.njoints)]
    position, rotation = [], []
    for q, target in zip(Q, T, strict=True):
        pin.framesForwardKinematics(model, data, q[order])
        pose = data.oMf[tip].homogeneous
        position.append(np.linalg.norm(pose[:3, 3] - target[:3, 3]))
        rotation.append(np.linalg.norm(rotation_log(target[:3, :3] @ pose[:3, :3].T)))
    return np.array(position), np.array(rotation)


def test_every_ur5e_branch_is_within_limits_and_pinocchio_reaches_the_pose(ur5e):
    robot, T, _, found = ur5e
    Q = found.configurations
    assert np.all((Q >= robot.limits[:, 0]) & (Q <= robot.limits[:, 1]))
    position, rotation = pinocchio_errors(robot, Q, T[found.pose])
    assert position.max() <= 1e-10 and rotation.max() <= 1e-10


def test_panda_poses_to_the_residual_with_its_self_motion_held():
    robot = load_problem("panda").robot
    lo, hi = robot.limits[:, 0], robot.limits[:, 1]
    Q0 = lo + (hi - lo) * np.random.default_rng(7).random((300, 7))
    T = robot.fk(Q0)
    found = ik.solver(robot).solve_all(T, held=6, held_values=Q0[:, 6])
    assert np.all(found.counts >= 1)  # the configuration each pose was made from is one
    Q = found.configurations
    assert np.all((Q >= lo) & (Q <= hi))
    assert np.array_equal(Q[:, 6], Q0[found.pose, 6])  # held: the self-motion coordinate
    position, rotation = pinocchio_errors(robot, Q, T[found.pose])
    assert position.max() <= 1e-10 and rotation.max() <= 1e-10
    # the generating configuration is among the branches of (nearly) every pose
    d = np.abs(np.remainder(Q - Q0[found.pose] + np.pi, 2 * np.pi) - np.pi).max(axis=1)
    recovered = np.zeros(len(T), dtype=bool)
    recovered[found.pose[d < 1e-6]] = True
    assert recovered.mean() >= 0.99  # measured: all 300


def test_one_start_per_pose_converges_from_a_nearby_seed():
    """From 0.05 rad (standard deviation per joint) off, LM comes back to the configuration
    the pose was made from, but near a singularity, where another branch is as near."""
    robot = load_problem("ur5e").robot
    rng = np.random.default_rng(3)
    Q0 = rng.uniform(-np.pi, np.pi, (500, 6))
    seeds = Q0 + 0.05 * rng.normal(size=Q0.shape)
    Q, ok, residual = ik.solver(robot).solve_one(ur5e_fk(Q0), seeds)
    assert ok.all() and residual.max() <= 1e-10
    back = np.abs(np.remainder(Q - Q0 + np.pi, 2 * np.pi) - np.pi).max(axis=1) < 1e-8
    assert back.mean() >= 0.99  # measured: 496 of 500


def test_an_unreachable_pose_has_no_branch():
    robot = load_problem("ur5e").robot
    far = np.eye(4)
    far[0, 3] = 2.0  # 2 m out: the UR5e reaches about 0.95 m
    found = ik.solver(robot).solve_all(far[None])
    assert found.counts.tolist() == [0] and found.unreachable.tolist() == [0]
    assert found.residual[0, 0] > 0.9  # the closest any start came, in m


def test_only_a_ur_chain_has_the_closed_form():
    """The Panda, the PUMA (a spherical wrist, not UR's) and a UR5e whose wrist 2 twist is
    +90 deg instead of -90 deg are solved by the multi-start alone."""
    from toldesign.kinematics.ik_analytic import ur_arm

    assert ur_arm(load_problem("ur5e").robot) is not None
    assert ur_arm(load_problem("ur5e-tolerances").robot) is None  # geometric contributors
    for name in ("panda", "puma560", "irb120"):
        assert ur_arm(load_problem(name).robot) is None
    import tomllib

    from helpers import problem_text

    from toldesign.model.loader import problem_from_dict

    data = tomllib.loads(problem_text("ur5e"))
    data["robot"]["joints"][4]["alpha"] = "90 deg"
    assert ur_arm(problem_from_dict(data).robot) is None


@pytest.mark.slow
def test_the_numpy_iteration_agrees_with_the_compiled_one(monkeypatch):
    """Without a C compiler the same algorithm runs in numpy: the same branches."""
    robot = load_problem("ur5e").robot
    Q0 = np.random.default_rng(4).uniform(-np.pi, np.pi, (5, 6))
    T = ur5e_fk(Q0)
    compiled = ik.solver(robot).solve_all(T, numeric=True)
    monkeypatch.setenv("TOLDESIGN_NO_COMPILE", "1")
    numpy = ik.Solver(robot)
    assert numpy.backend == "numpy"
    plain = numpy.solve_all(T, numeric=True)
    for m in range(len(T)):
        assert same_branches(plain.configurations[plain.pose == m],
                             compiled.configurations[compiled.pose == m], 1e-9)[0]


@pytest.mark.parametrize("name", ["ur5e", "panda", "benhabib1987", "ur5e-tolerances",
                                  "stanford", "ur5-urdf", "cobra600"])
def test_the_kernels_geometric_jacobian_is_the_robots(name):
    """The IK kernel builds fk and J from the chain's frames ([w x (p - o); w] per revolute
    joint, [w; 0] per prismatic one), not as Robot.jacobian differentiates p: the same
    numbers, to rounding (1e-12), geometric contributors' columns too."""
    from helpers import random_configurations

    robot = load_problem(name).robot
    parts = ik._parts(robot)
    Q = random_configurations(robot, 20, seed=1)
    Q[:, [j.geometric for j in robot.joints]] = 0.01
    out = np.array([np.asarray(parts(q)).ravel() for q in Q])
    np.testing.assert_allclose(out[:, :9], robot.fk(Q)[:, :3, :3].reshape(20, 9), atol=1e-12)
    np.testing.assert_allclose(out[:, 9:12], robot.fk(Q)[:, :3, 3], atol=1e-12)
    np.testing.assert_allclose(out[:, 12:], robot.jacobian(Q, "base").reshape(20, -1),
                               atol=1e-12)
