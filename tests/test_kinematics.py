"""Forward kinematics and Jacobians against independent computations.

Reference values: central finite differences of fk (tests/helpers.py; h = 1e-6: truncation
~h^2 |d3 fk| ~ 1e-12, rounding ~eps/h ~ 1e-10, so 1e-6 is loose for a right column and tight
for a wrong one, whose errors are O(0.01..1)); the planar 2R's closed-form Jacobian; DH link
matrices, base and tool poses and rotations about arbitrary axes written out with numpy and
scipy's Rotation, independently of the ETS compiler.
"""

import numpy as np
import pytest
from helpers import BUNDLED, fd_jacobian, random_configurations
from scipy.spatial.transform import Rotation

from toldesign.kinematics import ets
from toldesign.kinematics.robot import Joint, Robot
from toldesign.model.loader import problem_from_dict, read_problem_file
from toldesign.model.schema import ProblemFile


def finite_difference_jacobians(robot, q):
    """(J_base, J_tool) at one configuration from central differences of fk."""
    return fd_jacobian(robot, q, "base")[0], fd_jacobian(robot, q, "tool")[0]


@pytest.mark.parametrize("name", BUNDLED)
def test_jacobian_matches_finite_differences(problems, name):
    robot = problems[name].robot
    Q = random_configurations(robot, 8, seed=7)
    for frame in ("base", "tool"):
        np.testing.assert_allclose(robot.jacobian(Q, frame), fd_jacobian(robot, Q, frame),
                                   atol=1e-6, rtol=0)


def test_planar_2r_closed_form(problems):
    robot = problems["planar2r"].robot
    l1, l2 = 0.4, 0.3
    Q = random_configurations(robot, 50, seed=3)
    q1, q2 = Q[:, 0], Q[:, 1]
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q1 + q2), np.cos(q1 + q2)
    expected = np.zeros((len(Q), 6, 2))
    expected[:, 0] = np.stack([-l1 * s1 - l2 * s12, -l2 * s12], axis=1)
    expected[:, 1] = np.stack([l1 * c1 + l2 * c12, l2 * c12], axis=1)
    expected[:, 5] = 1.0
    np.testing.assert_allclose(robot.jacobian(Q, "base"), expected, atol=1e-12)
    position = robot.fk(Q)[:, :3, 3]
    np.testing.assert_allclose(position[:, 0], l1 * c1 + l2 * c12, atol=1e-12)
    np.testing.assert_allclose(position[:, 1], l1 * s1 + l2 * s12, atol=1e-12)


def _standard_link(theta, d, a, alpha):
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                     [0, sa, ca, d], [0, 0, 0, 1]])


def _modified_link(theta, d, a, alpha):
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa],
                     [st * sa, ct * sa, ca, d * ca], [0, 0, 0, 1]])


def _pose(xyz, rpy):
    """Trans(xyz) Rz(yaw) Ry(pitch) Rx(roll), rpy = (roll, pitch, yaw), by scipy (intrinsic
    Z-Y-X Euler angles)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("ZYX", rpy[::-1]).as_matrix()
    T[:3, 3] = xyz
    return T


@pytest.mark.parametrize("posed", [False, True], ids=["as-bundled", "base-and-tool-rpy"])
@pytest.mark.parametrize("name", ["puma560", "stanford", "cobra600"])
def test_standard_dh_matches_link_matrices(problems, name, posed):
    # As bundled (no rotation in base or tool), and with a base pose and a rotated tool
    # added to the file's robot table: T = base @ links @ tool.
    problem = problems[name]
    data = read_problem_file(problem.path)
    if posed:
        data["robot"]["base"] = {"xyz": [0.1, -0.2, 0.3], "rpy": [0.3, -0.2, 0.5]}
        data["robot"]["tool"] = {**data["robot"]["tool"], "rpy": ["-23 deg", "14 deg", "40 deg"]}
    spec = ProblemFile.model_validate(data).robot  # the file's table, in SI
    robot = problem_from_dict(data).robot
    base, tool = _pose(spec.base.xyz, spec.base.rpy), _pose(spec.tool.xyz, spec.tool.rpy)
    assert posed == bool(np.any(spec.base.rpy) and np.any(spec.tool.rpy))
    for q in random_configurations(robot, 5, seed=11):
        T = base
        for value, joint in zip(q, spec.joints, strict=True):
            theta, d = joint.theta or 0.0, joint.d or 0.0
            if joint.type == "revolute":
                theta += value
            else:
                d += value
            T = T @ _standard_link(theta, d, joint.a or 0.0, joint.alpha or 0.0)
        np.testing.assert_allclose(robot.fk(q), T @ tool, atol=1e-12)


def test_modified_dh_matches_craig_link_matrices():
    # Craig's PUMA 560 table (Introduction to Robotics, 3rd ed., Fig. 3.21), joint 3 prismatic
    # here to exercise both joint kinds.
    table = [(0, 0, 0, 0), (0, -np.pi / 2, 0.2435, 0), (0.4318, 0, -0.0934, 0),
             (-0.0203, -np.pi / 2, 0.4331, 0), (0, np.pi / 2, 0, 0), (0, -np.pi / 2, 0, 0)]
    prismatic = [False, False, True, False, False, False]
    chain = []
    for i, (a, alpha, d, theta) in enumerate(table):
        chain += ets.modified_dh(a, alpha, d, theta, i, prismatic[i])
    joints = [Joint(f"q{i + 1}", "prismatic" if p else "revolute", -1, 1)
              for i, p in enumerate(prismatic)]
    robot = Robot("craig", joints, chain)
    for q in random_configurations(robot, 5, seed=5):
        T = np.eye(4)
        for i, (a, alpha, d, theta) in enumerate(table):
            T = T @ _modified_link(theta + (0 if prismatic[i] else q[i]),
                                   d + (q[i] if prismatic[i] else 0), a, alpha)
        np.testing.assert_allclose(robot.fk(q), T, atol=1e-12)
        base, tool = finite_difference_jacobians(robot, q)
        np.testing.assert_allclose(robot.jacobian(q, "tool"), tool, atol=1e-6, rtol=0)


def test_arbitrary_axis_joints():
    """A URDF-style chain: rotations about and translation along non-principal unit axes."""
    u = tuple(np.array([1.0, 1.0, 0.0]) / np.sqrt(2))
    w = tuple(np.array([0.0, 0.6, 0.8]))
    chain = [ets.Elementary("r", u, 0.1, 0), ets.Elementary("t", (1.0, 0.0, 0.0), 0.3),
             ets.Elementary("t", w, 0.05, 1), ets.Elementary("r", w, 0.0, 2),
             ets.Elementary("t", (0.0, 0.0, 1.0), 0.2)]
    joints = [Joint("a", "revolute", -3, 3), Joint("b", "prismatic", 0, 1),
              Joint("c", "revolute", -3, 3)]
    robot = Robot("urdf-like", joints, chain)
    q = np.array([0.4, 0.2, -0.7])

    def rotate(axis, angle):
        T = np.eye(4)
        T[:3, :3] = Rotation.from_rotvec(np.array(axis) * angle).as_matrix()  # Rodrigues
        return T

    def translate(axis, length):
        T = np.eye(4)
        T[:3, 3] = np.array(axis) * length
        return T

    expected = (rotate(u, 0.1 + q[0]) @ translate((1, 0, 0), 0.3) @ translate(w, 0.05 + q[1])
                @ rotate(w, q[2]) @ translate((0, 0, 1), 0.2))
    np.testing.assert_allclose(robot.fk(q), expected, atol=1e-12)
    base, tool = finite_difference_jacobians(robot, q)
    np.testing.assert_allclose(robot.jacobian(q, "base"), base, atol=1e-6, rtol=0)
    np.testing.assert_allclose(robot.jacobian(q, "tool"), tool, atol=1e-6, rtol=0)


def test_batched_matches_single_and_spans_chunks(problems, monkeypatch):
    import toldesign.kinematics.robot as robot_module

    robot = problems["puma560"].robot
    monkeypatch.setattr(robot_module, "CHUNK", 7)  # force several chunks, one ragged
    Q = random_configurations(robot, 23, seed=2)
    J = robot.jacobian(Q, "tool")
    T = robot.fk(Q)
    assert J.shape == (23, 6, 6) and T.shape == (23, 4, 4)
    for m in (0, 6, 7, 22):
        np.testing.assert_array_equal(J[m], robot.jacobian(Q[m], "tool"))
        np.testing.assert_array_equal(T[m], robot.fk(Q[m]))
