"""URDF import against the DH and ETS models of the same arms, and its refusals.

References: a URDF written from a DH table (standard DH link i is Rz(q_i) then the fixed
Trans(a_i, 0, d_i) Rx(alpha_i), which is the next joint's origin xyz = (a, 0, d), rpy =
(alpha, 0, 0); theta offsets as fixed joints of yaw theta) must give the DH robot's fk and
Jacobians to rounding (1e-12 on entries of size ~1: the two chains multiply the same
rotations in different groupings), and one with a tilted axis must match the chain with that
axis written as rotations about coordinate axes.
"""

import math

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import random_configurations

from toldesign import Robot, load_problem, revolute
from toldesign.app.cli import cli
from toldesign.errors import InputError


def urdf_from_dh(rows, kinds, limits, name="arm", names=None):
    """A URDF of a standard-DH arm: rows (a, alpha, d, theta), joints `names` (q1..qn)."""
    names = names or [f"q{i}" for i in range(1, len(rows) + 1)]
    links = ["base"] + [f"l{i}" for i in range(1, len(rows) + 1)] + ["tip"]
    joints, parent, origin = [], "base", ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    for i, ((a, alpha, d, theta), kind, (lo, hi)) in enumerate(
            zip(rows, kinds, limits, strict=True), start=1):
        if theta:
            links.append(f"t{i}")
            joints.append(_joint(f"offset{i}", "fixed", parent, f"t{i}", origin))
            parent, origin = f"t{i}", ((0.0, 0.0, 0.0), (0.0, 0.0, theta))
        joints.append(_joint(names[i - 1], kind, parent, f"l{i}", origin, (0, 0, 1),
                             (lo, hi)))
        parent, origin = f"l{i}", ((a, 0.0, d), (alpha, 0.0, 0.0))
    joints.append(_joint("flange", "fixed", parent, "tip", origin))
    body = "".join(f'<link name="{n}"/>' for n in links) + "".join(joints)
    return f'<?xml version="1.0"?><robot name="{name}">{body}</robot>'


def _joint(name, kind, parent, child, origin, axis=None, limits=None):
    (x, y, z), (r, p, w) = (tuple(float(v) for v in part) for part in origin)
    text = (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{x!r} {y!r} {z!r}" rpy="{r!r} {p!r} {w!r}"/>')
    if axis is not None:
        text += f'<axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>'
    if limits is not None:
        text += (f"<limit lower=\"{float(limits[0])!r}\" upper=\"{float(limits[1])!r}\" "
                 "effort=\"1\" velocity=\"1\"/>")
    return text + "</joint>"


STANDARD_DH = ["cobra600", "irb120", "iiwa14", "puma560", "stanford", "ur5e"]


@pytest.mark.parametrize("name", STANDARD_DH)
def test_a_urdf_written_from_the_dh_table_is_the_same_arm(name):
    from toldesign.model.bundled import resolve
    from toldesign.model.loader import read_problem_file

    spec = read_problem_file(resolve(name))["robot"]
    problem = load_problem(name)
    assert spec["convention"] == "standard"  # what this URDF writer assumes
    rows = [tuple(_si(j.get(k, 0.0), "length" if k in "ad" else "angle")
                  for k in ("a", "alpha", "d", "theta")) for j in spec["joints"]]
    kinds = [j["type"] for j in spec["joints"]]
    limits = problem.robot.limits
    text = urdf_from_dh(rows, kinds, limits, names=[j["name"] for j in spec["joints"]])
    tool = spec.get("tool", {})
    twin = Robot.from_urdf(text, "base", "tip", tool=(tool.get("xyz", [0, 0, 0]),
                                                        tool.get("rpy", [0, 0, 0])))
    assert twin.joint_names == problem.robot.joint_names
    np.testing.assert_allclose(twin.limits, problem.robot.limits, rtol=0, atol=0)
    Q = random_configurations(problem.robot, 200, seed=3)
    np.testing.assert_allclose(twin.fk(Q), problem.robot.fk(Q), rtol=0, atol=1e-12)
    for frame in ("base", "tool"):
        np.testing.assert_allclose(twin.jacobian(Q, frame), problem.robot.jacobian(Q, frame),
                                   rtol=0, atol=1e-12)


def _si(value, kind):
    from toldesign.units import to_si
    return to_si(value, kind)


def test_a_tilted_axis_is_the_rotation_it_stands_for():
    """An axis (0, sin b, cos b) is the z axis after rx(-b): rz(q) about it is
    rx(-b) rz(q) rx(b)."""
    b = 0.3
    text = ('<robot name="tilt"><link name="base"/><link name="l1"/><link name="tip"/>'
            + _joint("q1", "revolute", "base", "l1", ((0.1, 0.0, 0.2), (0.0, 0.0, 0.0)),
                     (0.0, math.sin(b), math.cos(b)), (-2.0, 2.0))
            + _joint("q2", "prismatic", "l1", "tip", ((0.0, 0.5, 0.0), (0.4, 0.0, 0.0)),
                     (1.0, 0.0, 0.0), (0.0, 0.3)) + "</robot>")
    urdf = Robot.from_urdf(text, "base", "tip", tool=[0, 0, "50 mm"])
    ets = Robot.from_ets(f"tx(0.1) tz(0.2) rx({-b}) rz(q1) rx({b}) ty(0.5) rx(0.4) tx(q2) "
                         "tz(0.05)", [revolute("q1", -2, 2), *urdf.joints[1:]])
    Q = random_configurations(ets, 100, seed=9)
    np.testing.assert_allclose(urdf.fk(Q), ets.fk(Q), rtol=0, atol=1e-12)
    np.testing.assert_allclose(urdf.jacobian(Q, "tool"), ets.jacobian(Q, "tool"), rtol=0,
                               atol=1e-12)
    assert "[0, 0.29552, 0.955336]" in urdf.ets  # the axis shown as it is


def _rot(axis: int, angle: float) -> np.ndarray:
    """The rotation about coordinate axis 0, 1 or 2 (x, y, z) by `angle`."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[[1, 0, 0], [0, c, -s], [0, s, c]],
                     [[c, 0, s], [0, 1, 0], [-s, 0, c]],
                     [[c, -s, 0], [s, c, 0], [0, 0, 1]]][axis], dtype=float)


def _origin(xyz, rpy) -> np.ndarray:
    """URDF's origin (REP 103, urdfdom's `Rotation::setFromRPY`): Trans(xyz) then the
    fixed-axis roll, pitch, yaw, R = Rz(yaw) Ry(pitch) Rx(roll)."""
    T = np.eye(4)
    T[:3, :3] = _rot(2, rpy[2]) @ _rot(1, rpy[1]) @ _rot(0, rpy[0])
    T[:3, 3] = xyz
    return T


def test_an_origin_turning_about_all_three_axes_is_rz_ry_rx():
    """Origins with roll, pitch and yaw all nonzero (the DH test's turn about x alone and the
    tilted axis's about one axis cannot tell the order apart): fk is the product, written
    here with numpy, of Trans(xyz) Rz(y) Ry(p) Rx(r), the joint's Rz(q), and the fixed
    joint's origin, to 1e-12 (entries ~1, a few products). Caught: the three angles composed
    in another order (Rx Ry Rz is off by ~0.3 here), with no peer (Pinocchio) installed."""
    first, second = ((0.1, -0.2, 0.3), (0.3, -0.5, 0.7)), ((0.2, 0.1, 0.05), (-0.4, 0.6, 1.1))
    text = ('<robot name="rpy"><link name="base"/><link name="l1"/><link name="tip"/>'
            + _joint("q1", "revolute", "base", "l1", first, (0, 0, 1), (-2.0, 2.0))
            + _joint("flange", "fixed", "l1", "tip", second) + "</robot>")
    robot = Robot.from_urdf(text, "base", "tip")
    for q in (-1.3, 0.0, 0.4, 1.9):
        turn = np.eye(4)
        turn[:3, :3] = _rot(2, q)
        expected = _origin(*first) @ turn @ _origin(*second)
        np.testing.assert_allclose(robot.fk(np.array([[q]])).reshape(4, 4), expected,
                                   rtol=0, atol=1e-12)


TWO = ('<link name="base"/><link name="l1"/><link name="tip"/>'
       '<joint name="q1" type="{kind}"><parent link="base"/><child link="l1"/>'
       '<axis xyz="{axis}"/>{limit}{mimic}</joint>'
       '<joint name="q2" type="revolute"><parent link="{parent}"/><child link="tip"/>'
       '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')


def two(kind="revolute", axis="0 0 1", limit='<limit lower="-1" upper="1" effort="1" '
        'velocity="1"/>', mimic="", parent="l1"):
    return "<robot name='r'>" + TWO.format(kind=kind, axis=axis, limit=limit, mimic=mimic,
                                           parent=parent) + "</robot>"


@pytest.mark.parametrize("text, base, tip, field, message", [
    ("<robot", "base", "tip", "robot.urdf", "not XML"),
    ("<html/>", "base", "tip", "robot.urdf", "not <robot>"),
    (two(), "base", "hand", "robot.tip_link", "no link 'hand'"),
    (two(), "tip", "base", "robot.tip_link", "is not below"),
    (two(kind="floating"), "base", "tip", "joint q1", "not supported"),
    (two(axis="0 0 0"), "base", "tip", "joint q1", "not a direction"),
    (two(limit=""), "base", "tip", "joint q1", "has no <limit lower upper>"),
    (two(limit='<limit effort="1" velocity="1"/>'), "base", "tip", "joint q1",
     "has no <limit lower upper>"),  # the parser reads absent bounds as 0: not [0, 0]
    (two(limit='<limit lower="1" upper="-1" effort="1" velocity="1"/>'), "base", "tip",
     "joint q1 limits", "must be below"),
    (two(mimic='<mimic joint="q2"/>'), "base", "tip", "joint q1", "mimics joint 'q2'"),
    (two(parent="base"), "base", "tip", "", ""),
], ids=["xml", "root", "missing", "above", "floating", "axis", "limits", "bounds", "reversed",
        "mimic", "siblings"])
def test_urdfs_that_make_no_serial_chain_are_refused(text, base, tip, field, message):
    if not message:  # q1 and q2 both hang from base: tip's chain is q2 alone, and fine
        assert Robot.from_urdf(text, base, tip).joint_names == ["q2"]
        return
    with pytest.raises(InputError) as caught:
        Robot.from_urdf(text, base, tip)
    assert field in caught.value.field and message in caught.value.message


def test_a_closed_chain_is_refused_naming_the_joint():
    text = two().replace("</robot>", '<joint name="q3" type="fixed"><parent link="base"/>'
                                     '<child link="tip"/></joint></robot>')
    with pytest.raises(InputError, match="closed chain") as caught:
        Robot.from_urdf(text, "base", "tip")
    assert caught.value.field.endswith("joint q3")  # the second parent met, in file order


def test_a_loop_of_single_parents_is_refused_not_walked_forever():
    """a -> b -> a: every link has one parent, so only walking the chain finds the loop."""
    text = ('<robot name="r"><link name="base"/><link name="a"/><link name="b"/>'
            '<joint name="j1" type="fixed"><parent link="a"/><child link="b"/></joint>'
            '<joint name="j2" type="fixed"><parent link="b"/><child link="a"/></joint></robot>')
    with pytest.raises(InputError, match="joints j1, j2 make a loop"):
        Robot.from_urdf(text, "base", "a")


@pytest.mark.parametrize("entity", ['SYSTEM "file://{secret}"', '"0.5"'])
def test_a_urdf_with_entities_is_refused(tmp_path, entity):
    """External entities would read a file; internal ones are expanded by libxml2 even with
    resolve_entities off. A URDF needs neither: any <!DOCTYPE> is refused."""
    secret = tmp_path / "secret.txt"
    secret.write_text("0.123")
    text = (f'<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY x {entity.format(secret=secret)}>]>'
            + two(limit='<limit lower="-1" upper="&x;" effort="1" velocity="1"/>'))
    with pytest.raises(InputError, match="DOCTYPE|external entity") as caught:
        Robot.from_urdf(text, "base", "tip")
    assert "0.123" not in str(caught.value)


def test_a_lone_surrogate_and_parser_chatter(capsys):
    with pytest.raises(InputError, match="not text"):
        Robot.from_urdf("\ud800", "base", "tip")
    quiet = two().replace("</robot>", '<material name="m"/></robot>')
    assert Robot.from_urdf(quiet, "base", "tip").dof == 2
    assert capsys.readouterr().err == ""  # the parser's "neither a color nor texture"


def urdf_problem(path, joint):
    """A problem file on a URDF robot (base -> tip) whose `joint` gets limits -90..90 deg."""
    return f'''
[robot]
urdf = "{path}"
base_link = "base"
tip_link = "tip"

[[robot.joints]]
name = "{joint}"
limits = ["-90 deg", "90 deg"]

[[envelopes]]
type = "prism"
frame = "base"
half_widths = ["1 mm", "1 mm", "1 mm"]
'''


def test_limits_the_file_lacks_come_from_the_problem_file(tmp_path):
    (tmp_path / "arm.urdf").write_text(two(limit=""))
    problem_file = tmp_path / "arm.toml"
    problem_file.write_text(urdf_problem("arm.urdf", "q1"))
    problem = load_problem(problem_file)
    np.testing.assert_allclose(problem.robot.limits[0], [-math.pi / 2, math.pi / 2])
    for bad, field in (('limits = ["90 deg", "-90 deg"]', "robot.joints[0].limits"),
                       ('limits = ["1 m", "2 m"]', "robot.joints[0].limits")):
        problem_file.write_text(problem_file.read_text().replace(
            'limits = ["-90 deg", "90 deg"]', bad))
        with pytest.raises(InputError) as caught:
            load_problem(problem_file)
        assert caught.value.field.endswith(field)
        problem_file.write_text(problem_file.read_text().replace(bad,
                                                                 'limits = ["-90 deg", "90 deg"]'))


def test_a_problem_given_as_data_names_no_file_but_may_carry_the_urdf(tmp_path):
    """What an HTTP body will be: no path on the machine is read for it."""
    from toldesign.model.loader import problem_from_dict

    (tmp_path / "arm.urdf").write_text(two())
    data = {"robot": {"urdf": str(tmp_path / "arm.urdf"), "base_link": "base",
                      "tip_link": "tip"},
            "envelopes": [{"type": "prism", "frame": "base", "half_widths": [1e-3] * 3}]}
    with pytest.raises(InputError, match="urdf_text") as caught:
        problem_from_dict(data)
    assert caught.value.field == "robot.urdf"
    data["robot"] = {**data["robot"], "urdf": None, "urdf_text": two()}
    data["robot"].pop("urdf")
    assert problem_from_dict(data).robot.joint_names == ["q1", "q2"]


def test_a_problem_file_names_its_urdf_relative_to_its_folder(tmp_path):
    folder = tmp_path / "robots"
    folder.mkdir()
    (folder / "arm.urdf").write_text(urdf_from_dh([(0.4, 0, 0, 0), (0.3, 0, 0, 0)],
                                                  ["revolute", "revolute"],
                                                  [(-3, 3), (-2, 2)]))
    problem_file = tmp_path / "arm.toml"
    problem_file.write_text(urdf_problem("robots/arm.urdf", "q2"))
    problem = load_problem(problem_file)
    assert problem.robot.name == "arm" and problem.robot.joint_names == ["q1", "q2"]
    np.testing.assert_allclose(problem.robot.limits, [[-3, 3], [-math.pi / 2, math.pi / 2]])
    planar = load_problem("planar2r").robot
    Q = random_configurations(problem.robot, 50, seed=1)
    np.testing.assert_allclose(problem.robot.jacobian(Q, "base"), planar.jacobian(Q, "base"),
                               rtol=0, atol=1e-12)
    shown = CliRunner().invoke(cli, ["show", str(problem_file)])
    assert shown.exit_code == 0 and "rz(q1) tx(0.4) rz(q2) tx(0.3)" in shown.stdout
    for change, field in ((('name = "q2"', 'name = "q9"'), "robot.joints[0].name"),
                          (('limits = ["-90 deg", "90 deg"]', 'type = "prismatic"\n'
                            'limits = [0, 1]'), "robot.joints[0].type"),
                          (("robots/arm.urdf", "robots/none.urdf"), "none.urdf"),
                          (('tip_link = "tip"', 'tip_link = "l9"'), "robot.tip_link")):
        bad = tmp_path / "bad.toml"
        bad.write_text(problem_file.read_text().replace(*change))
        with pytest.raises(InputError) as caught:
            load_problem(bad)
        assert field in caught.value.field, (change, caught.value)


def test_the_shipped_ur5_urdf_is_ur_s_dh_table_with_the_base_turned(problems):
    """UR's published DH table of the (CB-series) UR5 (Universal Robots, "DH parameters
    for calculations of kinematics and dynamics": d1 = 0.089159, a2 = -0.425, a3 = -0.39225,
    d4 = 0.10915, d5 = 0.09465, d6 = 0.0823 m, alpha = 90, 0, 0, 90, -90, 0 deg) against the
    ROS URDF from base_link to tool0: the same arm once the base is turned 180 deg about z
    (ROS's base_link faces the other way from UR's base frame; its `base` link is UR's).
    To 1e-9: the URDF writes pi/2 as 1.57079632679 (5e-12 rad off)."""
    text = (load_problem("ur5-urdf").path.parent / "robots" / "ur5_robot.urdf").read_text()
    urdf = Robot.from_urdf(text, "base_link", "tool0")
    table = [(0.0, math.pi / 2, 0.089159, 0.0), (-0.425, 0.0, 0.0, 0.0),
             (-0.39225, 0.0, 0.0, 0.0), (0.0, math.pi / 2, 0.10915, 0.0),
             (0.0, -math.pi / 2, 0.09465, 0.0), (0.0, 0.0, 0.0823, 0.0)]
    dh = Robot.from_dh(urdf.joints, table, base=([0, 0, 0], [0, 0, "180 deg"]))
    Q = random_configurations(urdf, 200, seed=6)
    np.testing.assert_allclose(urdf.fk(Q), dh.fk(Q), rtol=0, atol=1e-9)
    for frame in ("base", "tool"):
        np.testing.assert_allclose(urdf.jacobian(Q, frame), dh.jacobian(Q, frame), rtol=0,
                                   atol=1e-9)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_an_axis_within_rounding_of_a_coordinate_axis_is_made_it(sign):
    """`_snap` (mutation testing found the negative axes untested): within 1e-15 of +-z the
    axis is exactly +-z, its structural zeros kept; 1e-12 off, it is left as it is."""
    from toldesign.kinematics.urdf import _snap

    near = sign * np.array([4e-16, -3e-16, 1.0])
    assert _snap(near).tolist() == [0.0, 0.0, sign]
    off = sign * np.array([1e-12, 0.0, 1.0])
    assert _snap(off).tolist() == off.tolist()
