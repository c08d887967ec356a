"""fk and both Jacobians against independent implementations: Pinocchio and the Robotics
Toolbox for Python (the `test` extra installs both; without them these tests skip).

- Every bundled robot, written as a URDF by `helpers.urdf_of` (its own matrix algebra, not
  `kinematics.urdf`) and loaded by Pinocchio: the tool point's pose, the Jacobian in the base
  frame (Pinocchio's LOCAL_WORLD_ALIGNED) and in the tool frame (LOCAL), at 200 random
  configurations, to 1e-9 (rounding of products of ~20 rotations of size ~1 is ~1e-15).
- A shipped URDF (problems/robots) loaded by Pinocchio from the file itself.
- The Robotics Toolbox's own DH models of the arms it has (Puma560, Stanford, Cobra600,
  Panda), with our tool set as its tool: the same, to 1e-9; our PUMA's d1 is 0.672 m where the
  toolbox's releases have 26.45 in = 0.67183 m (problems/puma560.toml), which moves fk along
  the base z axis by that difference and changes no Jacobian.
"""

import numpy as np
import pytest
from helpers import BUNDLED, random_configurations, urdf_of

from toldesign import Robot, load_problem

pin = pytest.importorskip("pinocchio")  # (the toolbox tests need it too: one extra)


def pinocchio_of(text, tip):
    model = pin.buildModelFromXML(text)
    return model, model.createData(), model.getFrameId(tip)


def pinocchio_kinematics(model, data, frame, q):
    pin.framesForwardKinematics(model, data, q)
    pose = data.oMf[frame].homogeneous
    base = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
    tool = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL)
    return pose, base, tool


def compare(robot, model, data, frame, Q, shift=None):
    """Pinocchio's variables are in its tree's order (a geometric contributor sits in the
    chain where its parameter is), ours the joints' then the contributors'."""
    order = [robot.joint_names.index(model.names[i]) for i in range(1, model.njoints)]
    ours = robot.fk(Q), robot.jacobian(Q, "base"), robot.jacobian(Q, "tool")
    for m, q in enumerate(Q):
        pose, base, tool = pinocchio_kinematics(model, data, frame, q[order])
        if shift is not None:
            pose = pose.copy()
            pose[:3, 3] += shift
        np.testing.assert_allclose(ours[0][m], pose, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ours[1][m][:, order], base, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ours[2][m][:, order], tool, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", BUNDLED)
@pytest.mark.slow
def test_every_bundled_robot_matches_pinocchio(problems, name):
    """Contributors (held at 0 in samples) are moved here too: the Jacobian away from the
    nominal parameters."""
    robot = problems[name].robot
    model, data, frame = pinocchio_of(urdf_of(robot), "tip")
    assert model.nq == robot.dof
    Q = random_configurations(robot, 200, seed=len(name))
    geometric = [j.geometric for j in robot.joints]
    Q[:, geometric] = np.random.default_rng(1).uniform(-0.01, 0.01, (200, sum(geometric)))
    compare(robot, model, data, frame, Q)


def test_a_shipped_urdf_matches_pinocchio_reading_the_same_file(problems):
    problem = load_problem("ur5-urdf")
    text = problem.path.parent.joinpath("robots", "ur5_robot.urdf").read_text()
    plain = Robot.from_urdf(text, "base_link", "tool0")  # the tool offset is ours
    model, data, frame = pinocchio_of(text, "tool0")
    order = [model.names[i] for i in range(1, model.njoints)]
    assert order == plain.joint_names
    # Pinocchio's root is the URDF's root link ("world"); base_link must sit on it unmoved
    pin.framesForwardKinematics(model, data, np.zeros(model.nq))
    assert np.allclose(data.oMf[model.getFrameId("base_link")].homogeneous, np.eye(4))
    compare(plain, model, data, frame, random_configurations(plain, 200, seed=5))


def test_a_urdf_with_every_feature_matches_pinocchio_reading_the_same_text():
    """Origins with all three of roll, pitch and yaw, tilted axes, a prismatic and a
    continuous joint, fixed joints, a side branch, and a base_link below the root."""
    rng = np.random.default_rng(11)

    def joint(name, kind, parent, child, axis=True, limits=True):
        xyz = " ".join(repr(float(v)) for v in rng.uniform(-0.3, 0.3, 3))
        rpy = " ".join(repr(float(v)) for v in rng.uniform(-2.5, 2.5, 3))
        text = (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
                f'<child link="{child}"/><origin xyz="{xyz}" rpy="{rpy}"/>')
        if axis:
            direction = rng.normal(size=3)
            text += f'<axis xyz="{" ".join(repr(float(v)) for v in direction)}"/>'
        if limits:
            text += '<limit lower="-2" upper="2" effort="1" velocity="1"/>'
        return text + "</joint>"

    links = ["world", "base_link", "a", "b", "c", "d", "e", "side", "tip"]
    text = ('<robot name="mixed">' + "".join(f'<link name="{n}"/>' for n in links)
            + joint("mount", "fixed", "world", "base_link", axis=False, limits=False)
            + joint("j1", "revolute", "base_link", "a")
            + joint("j2", "prismatic", "a", "b")
            + joint("elbow_fixed", "fixed", "b", "c", axis=False, limits=False)
            + joint("j3", "continuous", "c", "d", limits=False)
            + joint("branch", "revolute", "c", "side")
            + joint("j4", "revolute", "d", "e")
            + joint("flange", "fixed", "e", "tip", axis=False, limits=False) + "</robot>")
    ours = Robot.from_urdf(text, "base_link", "tip")
    assert ours.joint_names == ["j1", "j2", "j3", "j4"]
    model = pin.buildModelFromXML(text)
    data = model.createData()
    tip, base = model.getFrameId("tip"), model.getFrameId("base_link")
    chain = [model.getJointId(n) for n in ours.joint_names]
    rng_q = np.random.default_rng(3)
    for _ in range(100):
        q = rng_q.uniform(-2, 2, ours.dof)
        full = pin.neutral(model)
        for name, value in zip(ours.joint_names, q, strict=True):
            joint_model = model.joints[model.getJointId(name)]
            if joint_model.nq == 2:  # a continuous joint: (cos, sin)
                full[joint_model.idx_q:joint_model.idx_q + 2] = np.cos(value), np.sin(value)
            else:
                full[joint_model.idx_q] = value
        pin.framesForwardKinematics(model, data, full)
        relative = data.oMf[base].inverse() * data.oMf[tip]
        np.testing.assert_allclose(ours.fk(q), relative.homogeneous, rtol=0, atol=1e-9)
        J = pin.computeFrameJacobian(model, data, full, tip, pin.LOCAL)
        columns = [model.joints[j].idx_v for j in chain]
        np.testing.assert_allclose(ours.jacobian(q, "tool"), J[:, columns], rtol=0, atol=1e-9)


@pytest.mark.parametrize("name, model_name, tool, shift", [
    ("puma560", "Puma560", (0.02, 0.0, 0.1), (0.0, 0.0, 0.672 - 26.45 * 0.0254)),
    ("stanford", "Stanford", (0.0, 0.0, 0.1), None),
    ("cobra600", "Cobra600", (0.05, 0.0, 0.0), None),
    ("panda", "Panda", (0.02, 0.0, 0.1), None),  # their d7 holds Franka's 107 mm flange
])
@pytest.mark.slow
def test_the_robotics_toolbox_dh_models(problems, name, model_name, tool, shift):
    """Their models have no tool; ours is the problem file's, set as theirs."""
    rtb = pytest.importorskip("roboticstoolbox")
    from spatialmath import SE3

    robot = problems[name].robot
    theirs = getattr(rtb.models.DH, model_name)()
    theirs.tool = SE3(*tool)
    Q = random_configurations(robot, 200, seed=7)
    for q, pose, base, tool_J in zip(Q, robot.fk(Q), robot.jacobian(Q, "base"),
                                     robot.jacobian(Q, "tool"), strict=True):
        expected = theirs.fkine(q).A.copy()
        if shift is not None:
            expected[:3, 3] += np.array(shift)
        np.testing.assert_allclose(pose, expected, rtol=0, atol=1e-9)
        np.testing.assert_allclose(base, theirs.jacob0(q), rtol=0, atol=1e-9)
        np.testing.assert_allclose(tool_J, theirs.jacobe(q), rtol=0, atol=1e-9)
