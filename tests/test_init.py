"""`toldesign init`: a problem file from a DH table, an ETS string or a URDF, that passes
show, solve and --strict as it is, with no note.

The KR 6 table is our reading of KUKA's KR 6 R900 sixx (KR AGILUS) dimensions (A1 to A2
offset 25 mm at height 400 mm, upper arm 455 mm, A3 to A4 offset 35 mm, forearm 420 mm,
flange 80 mm) and its working range; the test needs a realistic six-axis table, not these
exact numbers. What the file's robot computes is held to the standard DH product written
out here in numpy (Craig's A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha)), at the zero pose and at
one other, to 1e-12 m: the units of the header (mm, deg) reach the robot as SI. The table is
the one the README and the site take to a report (docs/examples/kr6.csv).
"""

import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from toldesign.app.cli import cli
from toldesign.model.bundled import PROBLEMS_DIR
from toldesign.model.loader import load_problem

KR6 = (Path(__file__).resolve().parent.parent / "docs" / "examples" / "kr6.csv").read_text()
URDF = """<robot name="slider">
  <link name="base"/><link name="carriage"/><link name="arm"/><link name="tip"/>
  <joint name="rail" type="prismatic"><parent link="base"/><child link="carriage"/>
    <axis xyz="1 0 0"/><limit lower="-0.2" upper="0.3" effort="1" velocity="1"/></joint>
  <joint name="turn" type="revolute"><parent link="carriage"/><child link="arm"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/></joint>
  <joint name="flange" type="fixed"><parent link="arm"/><child link="tip"/>
    <origin xyz="0.25 0 0"/></joint>
</robot>
"""


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def passes_as_it_is(path: Path) -> None:
    """show, solve and --strict: exit 0, no note, no error."""
    for command in (["show", path, "--strict"], ["solve", path, "--strict"]):
        result = invoke(*command)
        assert result.exit_code == 0, result.output
        assert "note" not in result.stderr and "error" not in result.stderr, result.stderr


def dh_product(rows, q):
    """The standard DH chain's flange pose, written out: A = Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    T = np.eye(4)
    for (a, alpha, d, theta), qi in zip(rows, q, strict=True):
        ct, st = np.cos(theta + qi), np.sin(theta + qi)
        ca, sa = np.cos(alpha), np.sin(alpha)
        T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                          [0, sa, ca, d], [0, 0, 0, 1]])
    return T


@pytest.fixture(scope="module")
def kr6(tmp_path_factory):
    folder = tmp_path_factory.mktemp("init")
    (folder / "kr6.csv").write_text(KR6)
    result = invoke("init", "--dh", folder / "kr6.csv", "--out", folder / "kr6.toml")
    assert result.exit_code == 0, result.output
    return folder / "kr6.toml"


def test_a_kr6_dh_table_becomes_a_file_that_solves_as_it_is(kr6):
    passes_as_it_is(kr6)
    text = kr6.read_text()
    assert '"25 mm"' in text and '"-90 deg"' in text and '"0.1 mm"' in text  # units written
    data = tomllib.loads(text)
    assert data["workspace"] == {"samples": 2000, "method": "sobol", "seed": 0}
    assert data["allocation"]["groups"] == {"revolute": ["A1", "A2", "A3", "A4", "A5", "A6"]}
    p = load_problem(kr6)
    rows = [(0.025, -np.pi / 2, 0.4, 0), (0.455, 0, 0, -np.pi / 2), (0.035, -np.pi / 2, 0, 0),
            (0, np.pi / 2, 0.42, 0), (0, -np.pi / 2, 0, 0), (0, 0, 0.08, 0)]
    for q in (np.zeros(6), np.array([0.3, -0.4, 0.5, 1.0, -0.7, 0.2])):
        expected = dh_product(rows, q)[:3, 3]
        got = np.asarray(p.robot.fk(q[None, :]))[0, :3, 3]
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p.robot.limits[1], np.radians([-190, 45]), rtol=1e-15)


def test_limits_the_input_lacks_are_the_defaults_said_in_a_comment(tmp_path):
    (tmp_path / "r.csv").write_text("name,type,a (m),alpha (rad),d (m),theta (rad)\n"
                                    "q1,revolute,0.4,0,0,0\nd2,P,0,0,0.1,0\n")
    out = tmp_path / "r.toml"
    assert invoke("init", "--dh", tmp_path / "r.csv", "--out", out).exit_code == 0
    text = out.read_text()
    assert 'limits = ["-180 deg", "180 deg"]  # none in the table: the default +-180 deg' in text
    assert 'limits = ["-0.5 m", "0.5 m"]  # none in the table: the default +-0.5 m' in text
    data = tomllib.loads(text)
    assert data["allocation"]["groups"] == {"prismatic": ["d2"], "revolute": ["q1"]}
    assert data["allocation"]["ratios"] == [1.0]
    passes_as_it_is(out)


def test_an_ets_string_and_a_urdf(tmp_path):
    out = tmp_path / "ets.toml"
    result = invoke("init", "--ets", "rz(q1) tx(0.4 m) rz(q2) tx(0.3 m)", "--out", out)
    assert result.exit_code == 0, result.output
    assert tomllib.loads(out.read_text())["robot"]["ets"] == "rz(q1) tx(0.4 m) rz(q2) tx(0.3 m)"
    passes_as_it_is(out)
    (tmp_path / "urdf").mkdir()
    (tmp_path / "urdf" / "slider.urdf").write_text(URDF)
    out = tmp_path / "slider.toml"
    result = invoke("init", "--urdf", tmp_path / "urdf" / "slider.urdf", "--base", "base",
                    "--tip", "tip", "--out", out)
    assert result.exit_code == 0, result.output
    text = out.read_text()
    assert 'urdf = "urdf/slider.urdf"' in text  # relative to the file: the folder can move
    assert 'limits = ["-200 mm", "300 mm"]' in text  # the URDF's, in mm
    assert '# none in the URDF: the default +-180 deg' in text  # the continuous joint
    passes_as_it_is(out)
    out = tmp_path / "ur5.toml"
    result = invoke("init", "--urdf", PROBLEMS_DIR / "robots" / "ur5_robot.urdf", "--base",
                    "base_link", "--tip", "tool0", "--out", out)
    assert result.exit_code == 0, result.output
    assert load_problem(out).robot.dof == 6


@pytest.mark.parametrize("csv_text, args, field, message", [
    ("name,type,a,alpha,d\nq1,R,0,0,0\n", [], "r.csv", "no column theta"),
    ("name,type,a,alpha [deg],d [mm],theta [deg]\nq1,R,400,0,0,0\n", [], r"row 2 \(q1\), a",
     "no unit"),
    ("name,type,a [mm],alpha [deg],d [mm],theta [deg],lower [deg],upper [deg]\n"
     "d1,P,0,0,0,0,-10,10\n", [], r"row 2 \(d1\), lower", "no length unit"),
    ("name,type,a [mm],alpha [deg],d [mm],theta [deg]\nq1,X,0,0,0,0\n", [], "type",
     "neither revolute"),
    ("name,type,a [kg],alpha [deg],d [mm],theta [deg]\nq1,R,1,0,0,0\n", [], r"\), a", "kg"),
    ("name,type,a [mm],alpha [deg],d [mm],theta [deg]\nq1,R,0,0,0,0\n",
     ["--ets", "rz(q1)"], "--dh", "exactly one"),
])
def test_bad_input_names_the_field(tmp_path, csv_text, args, field, message):
    (tmp_path / "r.csv").write_text(csv_text)
    result = invoke("init", "--dh", tmp_path / "r.csv", *args, "--out", tmp_path / "r.toml")
    assert result.exit_code == 2, result.output
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "Traceback" not in result.output
    import re
    assert re.search(field, result.stderr) and message in result.stderr, result.stderr
    assert not (tmp_path / "r.toml").exists()


def test_an_existing_file_is_kept_without_force(kr6):
    before = kr6.read_text()
    result = invoke("init", "--ets", "rz(q1)", "--out", kr6)
    assert result.exit_code == 2 and "--force" in result.stderr
    assert kr6.read_text() == before
