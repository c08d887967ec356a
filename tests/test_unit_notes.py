"""Units you cannot miss (issue 20): a bare number is SI, but where one is very likely meant in
another unit the tool says so, naming the field; `--strict` and `[options] strict = true`
refuse instead (exit 2). A misspelt key is named with the key it misspells; messages echo a
quantity in the unit the file used; a nonzero value that underflows is refused.

The issue's cases: `alpha = -90` read as -90 rad (a different robot, cost 457.9 for 412.1),
`limits = [-170, 170]` shown as +-9740 deg, a bare `radius = 0.1` on a 1 m arm, a misspelt
`radious` reported as the missing `radius`, '1e-400 mm' and "1e-400 rad" taken as 0.
"""

import json
import math
import re
import warnings

import numpy as np
import pytest
from helpers import (
    fd_jacobian,
    problem_text,
    random_configurations,
    reference_sample,
    run_cli,
    write_file,
)

from toldesign import load_problem
from toldesign.errors import InputError, Note, strict
from toldesign.model.bundled import PROBLEMS_DIR, bundled_problems

PLANAR = problem_text("planar2r")
PUMA = problem_text("puma560")


def notes(result) -> list[str]:
    return [line for line in result.stderr.splitlines() if line.startswith("toldesign: note: ")]


def noted_then_refused(path, command, field, *words):
    """`command` on `path` prints one note naming `field` with `words`; with --strict, or the
    file's [options] strict = true, the same text is the one error line, exit 2."""
    plain = run_cli(command, path)
    assert plain.exit_code in (0, 1), plain.output
    mine = [n for n in notes(plain) if f"{field}: " in n]
    assert len(mine) == 1, plain.stderr
    for word in words:
        assert word in mine[0], (word, mine[0])
    message = mine[0].split(f"{field}: ", 1)[1]
    for refused in (run_cli(command, path, "--strict"),
                    run_cli(command, write_file(path.parent, path.read_text()
                                       + "\n[options]\nstrict = true\n", "strict.toml"))):
        assert refused.exit_code == 2, refused.output
        (line,) = refused.stderr.splitlines()
        assert line.startswith("toldesign: error: ") and f"{field}: {message}" in line, line
        assert "refused as strict" in line


def test_alpha_minus_90_is_noted_and_refused_when_strict(tmp_path):
    text = PUMA.replace('alpha = "-90 deg"', "alpha = -90", 1)
    assert text != PUMA
    k = PUMA[:PUMA.index('alpha = "-90 deg"')].count("[[robot.joints]]") - 1
    noted_then_refused(write_file(tmp_path, text), "show", f"robot.joints[{k}].alpha",
                       "-90 is read as -90 rad (-5157 deg)", 'write "-90 deg"')
    # written with a unit it is meant: no note, even as radians
    assert notes(run_cli("show", write_file(tmp_path, PUMA.replace('alpha = "-90 deg"',
                                                          'alpha = "-90 rad"', 1)))) == []


def test_bare_revolute_limits_of_170_are_noted(tmp_path):
    text = PLANAR.replace('limits = ["-180 deg", "180 deg"]', "limits = [-170, 170]")
    noted_then_refused(write_file(tmp_path, text), "show", "robot.joints[0].limits",
                       "[-170, 170] is read as radians ([-9740, 9740] deg)",
                       'write ["-170 deg", "170 deg"]')
    assert notes(run_cli("show", write_file(tmp_path, PLANAR.replace(  # within a turn: as meant
        'limits = ["-180 deg", "180 deg"]', "limits = [-3, 3]")))) == []


ONE_METRE = PLANAR.replace("tx(0.4 m)", "tx(0.6 m)").replace("tx(0.3 m)", "tx(0.4 m)")


def test_a_bare_radius_of_a_tenth_on_a_one_metre_arm_is_noted(tmp_path):
    """The reach is the farthest the tool point gets from the base origin over the samples:
    for the 2R arm |p| = sqrt(l1^2 + l2^2 + 2 l1 l2 cos q2), over the documented grid (20
    values of q2 in [-150, 150] deg, none 0), just under 1 m; 0.1 m is more than a tenth."""
    q2 = reference_sample([[-math.pi, math.pi], [-5 * math.pi / 6, 5 * math.pi / 6]], 400,
                          "grid")[:, 1]
    reach = np.sqrt(0.6**2 + 0.4**2 + 2 * 0.6 * 0.4 * np.cos(q2)).max()
    assert 0.99 < reach < 1.0
    text = ONE_METRE.replace('radius = "1 mm"', "radius = 0.1")
    noted_then_refused(write_file(tmp_path, text), "solve", "envelopes[0].radius",
                       "0.1 is read as 0.1 m", f"reach ({reach:.4g} m", 'write "0.1 mm"')
    for radius in ('"0.1 m"', "0.09"):  # a unit means it; a bare 0.09 m is under a tenth
        quiet = run_cli("solve", write_file(tmp_path, ONE_METRE.replace('radius = "1 mm"',
                                                               f"radius = {radius}")))
        assert quiet.exit_code == 0 and notes(quiet) == [], quiet.stderr


def test_bare_angles_in_an_ets_string_and_a_pose_are_noted(tmp_path):
    ets = PLANAR.replace("rz(q2)", "rz(q2 - 90)")
    noted_then_refused(write_file(tmp_path, ets), "show", "robot.ets", "rz(q2 - 90): -90 is read")
    pose = PLANAR.replace('ets = "rz(q1)', 'tool = { xyz = [0, 0, 0], rpy = [0, 0, 90] }\n'
                                           'ets = "rz(q1)')
    noted_then_refused(write_file(tmp_path, pose), "show", "robot.tool.rpy (yaw)", "90 is read")


def test_bare_degrees_in_a_urdf_limit_are_noted(tmp_path):
    """URDF limits are radians by the format; 170 there is almost surely degrees. The UR5's
    +-6.28318530718 (2 pi rounded up by 4e-13) is one turn, not more: no note (bundled)."""
    urdf = (PROBLEMS_DIR / "robots" / "ur5_robot.urdf").read_text()
    (tmp_path / "ur5.urdf").write_text(urdf.replace('lower="-3.14159265359" '
                                                    'upper="3.14159265359"',
                                                    'lower="-170" upper="170"'))
    text = (PROBLEMS_DIR / "ur5-urdf.toml").read_text().split("\n[[expect]]")[0].replace(
        "robots/ur5_robot.urdf", "ur5.urdf")
    noted_then_refused(write_file(tmp_path, text), "show",
                       f"robot.urdf ({tmp_path / 'ur5.urdf'}): joint elbow_joint <limit>",
                       "[-170, 170] is read as radians")


@pytest.mark.slow
def test_every_bundled_problem_prints_no_note_and_passes_strict():
    """Loaded, and its envelopes checked against its reach, under strict with every warning
    an error; the optima (the notes a solve can add) solved through the command line."""
    for name in bundled_problems():  # task-space workspaces too
        with warnings.catch_warnings(), strict():
            warnings.simplefilter("error")
            load_problem(name)._note_units()
    for name in ("puma560-cost", "ur5e-tolerances", "benhabib1987-catalogue"):
        result = run_cli("solve", name, "--strict")
        assert result.exit_code == 0 and result.stderr == "", (name, result.stderr)


def test_an_optimum_no_envelope_limits_is_noted(tmp_path):
    """puma560-cost with a bare 0.1 m sphere for its envelopes (a 0.1 mm task): every joint
    lands on its 1 deg process limit, no envelope near 1 (the issue's cost 105 case)."""
    cost = (PROBLEMS_DIR / "puma560-cost.toml").read_text().split("\n[[expect]]")[0]
    text = (cost.replace('extends = "puma560.toml"', f'extends = "{PROBLEMS_DIR}/puma560.toml"')
            + '\n[workspace]\nsamples = 300\n\n[[envelopes]]\ntype = "sphere"\nradius = 0.1\n')
    path = write_file(tmp_path, text)
    solved = json.loads(run_cli("solve", path, "--json").stdout)
    assert set(solved["at_bound"].values()) == {"upper"} and len(solved["at_bound"]) == 6
    assert solved["utilisation"] < 0.5
    noted_then_refused(path, "solve", "envelopes", "no envelope limits the min-cost optimum",
                       "every group's tolerance is on its upper bound")


def test_a_group_that_moves_no_envelope_on_its_bound_is_noted(tmp_path):
    """The PUMA's tool on the flange axis: q6 turns the tool about its own z axis through
    the tool point, so it moves neither the base-frame cube nor the cone about z (finite
    differences of fk, 1e-9); alone in its group it sits on its 1 deg bound, which alone
    sets it. Grouped with a joint that moves (q6 of the paper's robot), it is not noted."""
    robot = PUMA.split("\n[workspace]")[0].replace('tool = { xyz = ["20 mm", "0 mm", "100 mm"] }',
                                                   'tool = { xyz = ["0 mm", "0 mm", "100 mm"] }')
    cost = (PROBLEMS_DIR / "puma560-cost.toml").read_text().split("\n[[expect]]")[0]
    text = cost.replace('extends = "puma560.toml"', f'extends = "{PROBLEMS_DIR}/puma560.toml"')
    text += "\n[workspace]\nsamples = 300\n" + robot[robot.index("[robot]"):]
    path = write_file(tmp_path, text)
    arm = load_problem(path).robot
    Q = random_configurations(arm, 50, seed=2)
    column = fd_jacobian(arm, Q, "tool")[:, :, 5]
    np.testing.assert_allclose(column[:, [0, 1, 2, 3, 4]], 0, atol=1e-9)  # dx dy dz rx ry
    noted_then_refused(path, "solve", "allocation.bounds.q6", "joints q6 move no envelope",
                       "sits on this upper bound")


@pytest.mark.parametrize("change, field, meant", [
    (('radius = "1 mm"', 'radious = "1 mm"'), "envelopes[0].radious", "radius"),
    (("samples = 400", "sampels = 400"), "workspace.sampels", "samples"),
    (('type = "revolute"', 'tpye = "revolute"'), "robot.joints[0].tpye", "type"),
    (('name = "planar 2R"', 'name = "planar 2R"\ncolour = "red"'), "robot.colour", None),
])
def test_a_misspelt_key_is_the_one_line_reported(tmp_path, change, field, meant):
    """`radious` also leaves `radius` missing; the unknown key is the likelier cause."""
    result = run_cli("show", write_file(tmp_path, PLANAR.replace(*change, 1)))
    assert result.exit_code == 2
    (line,) = result.stderr.splitlines()
    assert f"{field}: unknown key" in line, line
    assert (f"did you mean {meant}?" in line) if meant else "did you mean" not in line
    assert "required field is missing" not in line


@pytest.mark.parametrize("text, args, words", [
    (PLANAR.replace('["-150 deg", "150 deg"]', '["150 deg", "-150 deg"]'), ("show",),
     ["robot.joints[1].limits", "lower limit 150 deg must be below upper limit -150 deg"]),
    (PLANAR.replace("samples = 400", 'configurations = [["200 deg", "10 deg"]]'), ("show",),
     ["workspace.configurations[0] (q1)", "200 deg is outside the joint limits "
      "[-180 deg, 180 deg]"]),
    (PLANAR.replace("samples = 400", 'configurations = [[4, 0]]'), ("show",),
     ["4 rad is outside the joint limits [-180 deg, 180 deg]"]),
    (PLANAR + '\n[allocation]\nobjective = "max-volume"\n'
              'bounds = { q1 = { min = "20 arcsec", max = "10 arcsec" } }\n', ("solve",),
     ["allocation.bounds.q1", "min 20 arcsec is above max 10 arcsec"]),
    (PLANAR, ("map", "-t", "q1=1mrad", "--x", "q1", "--y", "q2", "--x-range", "10deg", "200deg"),
     ["--x-range", "[10 deg, 200 deg] leaves joint q1's limits [-180 deg, 180 deg]"]),
])
def test_messages_echo_quantities_in_the_unit_the_input_used(tmp_path, text, args, words):
    """They were shown in SI (2.61799 for 150 deg, "[-3.14159, 3.14159]") or without a
    unit; bare numbers are SI and shown as such."""
    result = run_cli(args[0], write_file(tmp_path, text), *args[1:])
    assert result.exit_code == 2, result.output
    (line,) = result.stderr.splitlines()
    for word in words:
        assert word in line, (word, line)


@pytest.mark.parametrize("table, args, field", [
    ("", ("analyze", "-t", "q1=1e-400 mrad"), "--tolerance q1"),
    ('\n[allocation]\ngroups = { q1 = ["q1"] }\nfixed = { q2 = "1e-400 rad" }\n', ("solve",),
     "allocation.fixed.q2"),
    ("", ("analyze", "-t", "q1=1e-320 nrad"), "--tolerance q1"),  # 1e-329 rad: 0 in SI
])
def test_a_nonzero_value_that_underflows_to_zero_is_refused(tmp_path, table, args, field):
    """'1e-400 mm' became 0 silently, while 'inf mm' was refused."""
    result = run_cli(args[0], write_file(tmp_path, PLANAR + table), *args[1:])
    assert result.exit_code == 2, result.output
    (line,) = result.stderr.splitlines()
    assert field in line and "underflows to 0" in line, line
    assert run_cli("analyze", "planar2r", "-t", "q1=0 mrad").exit_code == 0  # zero as zero
    prismatic = run_cli("analyze", "benhabib1987", "-t", "q1=1e-400 mm")  # the issue's
    assert prismatic.exit_code == 2 and "--tolerance q1" in prismatic.stderr


@pytest.mark.parametrize("radius", ["5e-324", '"5e-324 m"', '"1e-310 m"'])
def test_a_subnormal_size_is_refused_as_absurd(tmp_path, radius):
    """A 5e-324 m sphere (one bit of precision; 1 / 5e-324 overflows) was "joints move no
    envelope ... unbounded", later "unusable data": refused as no robot's quantity."""
    result = run_cli("solve", write_file(tmp_path, PLANAR.replace('radius = "1 mm"',
                                                         f"radius = {radius}")))
    assert result.exit_code == 2
    (line,) = result.stderr.splitlines()
    assert "envelopes[0].radius" in line and "smallest double" in line, line


def test_the_unit_written_is_one_record_the_problem_keeps(tmp_path):
    """`units.Written` per joint's limits and per envelope's values: the unit as written, the
    SI value, and `show` in that unit; a bare number's unit is "" and shows in SI."""
    text = PLANAR.replace('angle = "2 mrad"', 'angle = "412.5\\""').replace(
        'limits = ["-150 deg", "150 deg"]', "limits = [-2.5, 2.5]")
    problem = load_problem(write_file(tmp_path, text))
    q1, q2 = problem.robot.joints
    assert [w.unit for w in q1.written] == ["deg", "deg"] and q1.limits_shown == \
        "[-180 deg, 180 deg]"
    assert q1.written[1].si == pytest.approx(math.pi, rel=1e-15) and q1.written[1].show() == \
        "180 deg"
    assert [w.bare for w in q2.written] == [True, True] and q2.limits_shown == \
        "[-2.5 rad, 2.5 rad]"
    sphere, triangle = problem.envelopes
    assert sphere.written[0].unit == "mm" and sphere.written[0].show(2e-3) == "2 mm"
    assert triangle.written[0].unit == '"' and triangle.written[0].show() == '412.5"'
    assert triangle.limits[0] == pytest.approx(412.5 * math.pi / 648000, rel=1e-12)
    # kept through a change of samples, and no part of equality
    assert problem.with_samples(10).robot.joints[0].written == q1.written
    assert re.search(r"written", repr(q1)) is None


def test_strict_is_off_by_default_and_on_within_its_block(tmp_path):
    path = write_file(tmp_path, PLANAR.replace('limits = ["-180 deg", "180 deg"]',
                                          "limits = [-170, 170]"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_problem(path)
    assert [w.category for w in caught] == [Note]
    with strict(), pytest.raises(InputError, match="refused as strict") as refused:
        load_problem(path)
    assert refused.value.field.endswith("robot.joints[0].limits")


def test_a_strict_study_makes_every_point_strict(tmp_path, monkeypatch):
    """`toldesign study --strict`: the points are solved on workers, outside the command's
    strictness, so each point's problem says `[options] strict = true` itself (and is stored
    under another hash than the plain point's). Point 0's bare 0.1 m sphere on the 1 m arm
    is then refused where it is solved; point 1's "1 mm" is solved as before."""
    pytest.importorskip("distributed")
    from click.testing import CliRunner

    from toldesign.app import study as runner
    from toldesign.app.cli import cli
    from toldesign.app.study import solve_point
    from toldesign.model.study import load_study

    write_file(tmp_path, ONE_METRE, "arm.toml")
    path = write_file(tmp_path, 'problem = "arm.toml"\n[[axes]]\npath = "envelopes[0].radius"\n'
                                'values = [0.1, "1 mm"]\n', "study.toml")
    plain = load_study(path)
    with strict():
        strict_study = load_study(path)
    assert [p.problem.get("options", {}).get("strict") for p in plain.points] == [None, None]
    assert [p.problem["options"]["strict"] for p in strict_study.points] == [True, True]
    assert {p.hash for p in plain.points}.isdisjoint(p.hash for p in strict_study.points)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        noted = solve_point(plain.points[0].to_json(), "arm", False, None)
    assert noted["status"] == "ok"
    assert any("envelopes[0].radius" in str(w.message) for w in caught)
    refused = solve_point(strict_study.points[0].to_json(), "arm", False, None)
    assert refused["status"] == "error", refused
    assert "envelopes[0].radius" in refused["error"] and "refused as strict" in refused["error"]
    assert solve_point(strict_study.points[1].to_json(), "arm", False, None)["status"] == "ok"

    seen = []  # the command line's --strict reaches the points it hands to the runner

    def run_study(s, *args, **kwargs):
        seen.append(s)
        raise InputError("scheduler", "not started in this test")

    monkeypatch.setattr(runner, "run_study", run_study)
    result = CliRunner().invoke(cli, ["study", str(path), "--strict"])
    assert result.exit_code == 2 and "--scheduler: not started" in result.stderr
    assert [p.hash for p in seen[0].points] == [p.hash for p in strict_study.points]
