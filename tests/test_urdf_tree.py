"""A URDF is read one way only (issue 20): axes that overflow a norm, a joint graph that is no
tree, names given twice and unreadable numbers were answered, or refused in two lines.

The three wrong answers were exit 0: an axis "1e160 0 0" read as r[0, 0, 0] (2.30303 mrad
instead of 2.35703), a joint whose child is an ancestor solved as a serial chain, and two
joints of one name shown twice and merged in the JSON. Each is run here through the command
line on the file the issue describes. The reference for an axis is the same arm written as an
ETS string, an independent construction of its chain (Jacobians to 1e-12: the same rotations,
grouped alike).
"""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import random_configurations

from toldesign import Robot, revolute
from toldesign.app.cli import cli
from toldesign.errors import InputError

ARM = """<robot name="arm">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.3"/><axis xyz="{axis}"/>
    <limit lower="{lower}" upper="3" effort="1" velocity="1"/></joint>
  <joint name="{j2}" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.4 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="{j3_child}"/>
    <origin xyz="{j3_origin}"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="flange" type="fixed"><parent link="l3"/><child link="tip"/>
    <origin xyz="0.2 0 0"/></joint>{extra}
</robot>
"""
PROBLEM = """[robot]
urdf = "arm.urdf"
base_link = "base"
tip_link = "{tip}"

[workspace]
samples = 200

[[envelopes]]
type = "sphere"
radius = "1 mm"
"""


def arm(axis="1 0 0", lower="-3", j2="j2", j3_child="l3", j3_origin="0.3 0 0", extra=""):
    return ARM.format(axis=axis, lower=lower, j2=j2, j3_child=j3_child, j3_origin=j3_origin,
                      extra=extra)


def run(tmp_path, urdf, *args, tip="tip"):
    (tmp_path / "arm.urdf").write_text(urdf)
    (tmp_path / "arm.toml").write_text(PROBLEM.format(tip=tip))
    return CliRunner().invoke(cli, [*args[:1], str(tmp_path / "arm.toml"), *args[1:]])


def refused(result, *words):
    assert result.exit_code == 2, result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("toldesign: error: "), result.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


@pytest.mark.parametrize("axis", ["1e160 0 0", "1e-300 0 0", "3 0 0", "1e308 0 0"])
def test_an_axis_is_a_direction_whatever_its_length(tmp_path, axis):
    """The norm of (1e160, 0, 0) overflowed to inf and the axis became (0, 0, 0); scaled by
    its largest component first, every positive multiple of x is x: the solve is the unit
    axis's, digit for digit, and the chain reads rx."""
    reference = run(tmp_path, arm("1 0 0"), "solve", "--json")
    scaled = run(tmp_path, arm(axis), "solve", "--json")
    assert reference.exit_code == 0 and scaled.exit_code == 0, scaled.output
    assert json.loads(scaled.stdout)["results"] == json.loads(reference.stdout)["results"]
    shown = run(tmp_path, arm(axis), "show")
    assert "rx(j1)" in shown.stdout and "r[0, 0, 0]" not in shown.stdout


def test_a_tilted_axis_of_any_length_is_the_ets_arm():
    """(1e200, 1e200, 0) is the unit axis (1, 1, 0)/sqrt 2: the same arm as rz(45 deg) rx(q)
    rz(-45 deg), an independent chain of coordinate rotations (1e-12)."""
    urdf = Robot.from_urdf(arm("1e200 1e200 0"), "base", "tip")
    ets = Robot.from_ets("tz(0.3) rz(45 deg) rx(j1) rz(-45 deg) tx(0.4) ry(j2) tx(0.3) ry(j3) "
                         "tx(0.2)", [revolute(n, -3, 3) for n in ("j1", "j2", "j3")])
    Q = random_configurations(ets, 100, seed=4)
    np.testing.assert_allclose(urdf.jacobian(Q), ets.jacobian(Q), rtol=0, atol=1e-12)


@pytest.mark.parametrize("axis", ["0 0 0", "1e400 0 0", "nan 0 0", "0 -inf 1"])
def test_a_zero_or_unbounded_axis_is_not_a_direction(tmp_path, axis):
    refused(run(tmp_path, arm(axis), "solve"), "joint j1", "is not a direction")


def test_a_joint_whose_child_is_an_ancestor_is_refused(tmp_path):
    """j3: parent l2, child base: every link has one parent, and the chain from base to l2
    walked up from l2 reaches base without meeting the loop, so it was solved as a serial
    chain. The whole file's graph is checked now."""
    line = refused(run(tmp_path, arm(j3_child="base"), "solve", tip="l2"),
                   "joint j3", "its child 'base' is an ancestor of its parent 'l2'",
                   "joints j1, j2, j3 make a loop")
    assert "robot.urdf" in line


def test_a_loop_off_the_chain_is_refused_too(tmp_path):
    """A loop x -> y -> x that no chain from base to tip touches: not a tree, refused."""
    loop = ('<link name="x"/><link name="y"/>'
            '<joint name="a" type="fixed"><parent link="x"/><child link="y"/></joint>'
            '<joint name="b" type="fixed"><parent link="y"/><child link="x"/></joint>')
    refused(run(tmp_path, arm(extra=loop), "solve"), "joint b", "joints a, b make a loop")
    self_loop = ('<link name="x"/><joint name="a" type="fixed"><parent link="x"/>'
                 '<child link="x"/></joint>')
    refused(run(tmp_path, arm(extra=self_loop), "solve"), "joint a",
            "its parent and child are both link 'x'")


def test_two_joints_of_one_name_are_refused_naming_both(tmp_path):
    """The table showed `j (mrad)` twice, -t j=1mrad set only the first, and the JSON merged
    both into one key."""
    refused(run(tmp_path, arm(j2="j1"), "solve"), "joint j1", "two joints have this name",
            "the 1st and the 2nd <joint> (base -> l1 and l1 -> l2)")
    text = arm().replace('<link name="l2"/>', '<link name="l2"/><link name="l2"/>')
    refused(run(tmp_path, text, "solve"), "link l2", "the 3rd and the 4th <link>")


def test_other_graphs_that_are_no_tree_are_refused():
    second_root = arm(extra='<link name="world"/>')
    with pytest.raises(InputError, match="'base' and 'world' are both roots"):
        Robot.from_urdf(second_root, "base", "tip")
    undeclared = arm().replace('<parent link="l2"/>', '<parent link="l9"/>')
    with pytest.raises(InputError, match="its parent link 'l9' is no <link>") as caught:
        Robot.from_urdf(undeclared, "base", "tip")
    assert caught.value.field.endswith("joint j3")


def test_an_unreadable_limit_is_one_line_naming_it(tmp_path):
    """urdf_parser_py's ParseError is two lines: its path, then float()'s complaint."""
    refused(run(tmp_path, arm(lower="abc"), "solve"), "robot.urdf (", "joint j1 <limit lower>",
            "'abc' is not a number")


@pytest.mark.parametrize("origin, field", [("1e300 0 0", "joint j3"), ("0 0 2e6", "joint j3")])
def test_an_origin_no_robot_has_is_refused_naming_the_joint(tmp_path, origin, field):
    """A 1e300 m origin was "joints j3 move no envelope ... unbounded" (its 0.2 m lever is
    1e-300 of the largest Jacobian entry, below round-off): false; refused as it is read."""
    refused(run(tmp_path, arm(j3_origin=origin), "solve"), field, "its origin's",
            "no robot's dimension", "1e+06 m")
    assert run(tmp_path, arm(j3_origin="1e5 0 0"), "show").exit_code == 0  # 100 km: read
