"""Bad input: one line on stderr naming the field, exit code 2, no traceback."""

import subprocess
import sys

import pytest
from click.testing import CliRunner

from toldesign.bundled import PROBLEMS_DIR
from toldesign.cli import cli

BASE = (PROBLEMS_DIR / "planar2r.toml").read_text()


def run(*args):
    return CliRunner().invoke(cli, list(args))


def write(tmp_path, text):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return str(path)


CASES = {
    "unknown key": (BASE.replace('name = "planar 2R"', 'name = "planar 2R"\ncolour = "red"'),
                    "robot.colour", "unknown key"),
    "missing field": (BASE.replace('type = "revolute"\n', "", 1),
                      "robot.joints[0].type", "required field is missing"),
    "nan": (BASE.replace('radius = "1 mm"', "radius = nan"),
            "envelopes[0].radius", "finite"),
    "nan in a unit string": (BASE.replace('radius = "1 mm"', 'radius = "nan mm"'),
                             "envelopes[0].radius", "finite"),
    "reversed limits": (BASE.replace('["-150 deg", "150 deg"]', '["150 deg", "-150 deg"]'),
                        "robot.joints[1].limits", "below upper limit"),
    "unknown unit": (BASE.replace('radius = "1 mm"', 'radius = "1 smoot-ish"'),
                     "envelopes[0].radius", "unknown unit"),
    "wrong dimension": (BASE.replace('radius = "1 mm"', 'radius = "1 deg"'),
                        "envelopes[0].radius", "not a length"),
    "negative size": (BASE.replace('radius = "1 mm"', 'radius = "-1 mm"'),
                      "envelopes[0].radius", "greater than 0"),
    "unknown envelope": (BASE.replace('type = "sphere"', 'type = "blob"'),
                         "envelopes[0]", "unknown envelope type"),
    "joint missing from ets": (BASE.replace("rz(q2) ", ""), "robot.ets", "'q2'"),
    "absurd sample count": (BASE.replace("samples = 400", "samples = 1e12"),
                            "workspace.samples", ""),
    "zero samples": (BASE.replace("samples = 400", "samples = 0"), "workspace.samples", ""),
    "invalid toml": (BASE + "\n[[[", "bad.toml", "invalid TOML"),
}


@pytest.mark.parametrize("case", CASES)
def test_bad_problem_file(tmp_path, case):
    text, field, words = CASES[case]
    assert text != BASE or case == "invalid toml"
    result = run("show", write(tmp_path, text))
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert field in lines[0] and words in lines[0], lines[0]
    assert "Traceback" not in result.output


@pytest.mark.parametrize("args, field, words", [
    (["-t", "q9=1mm"], "--tolerance q9", "no joint 'q9'"),
    (["-t", "q1=1mm"], "--tolerance q1", "not an angle"),
    (["-t", "q1=1 bogons"], "--tolerance q1", "unknown unit"),
    (["-t", "q1"], "--tolerance", "JOINT=VALUE"),
    (["-t", "q1=-1mrad"], "--tolerance q1", "negative"),
    (["-t", "q1=nan"], "--tolerance q1", "finite"),
])
def test_bad_tolerance_option(args, field, words):
    result = run("analyze", "planar2r", *args)
    assert result.exit_code == 2
    line = result.stderr.strip()
    assert "\n" not in line and field in line and words in line, line


def test_unknown_problem_and_semantics():
    result = run("show", "no-such-problem")
    assert result.exit_code == 2 and "PROBLEM" in result.stderr and "benhabib1987" in result.stderr
    result = run("analyze", "planar2r", "--semantics", "optimistic")
    assert result.exit_code == 2 and "--semantics" in result.stderr


def test_installed_command_prints_no_traceback(tmp_path):
    text = BASE.replace('["-150 deg", "150 deg"]', '["150 deg", "-150 deg"]')
    proc = subprocess.run([sys.executable, "-m", "toldesign", "show", write(tmp_path, text)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.startswith("toldesign: error: ") and proc.stderr.count("\n") == 1
    assert "Traceback" not in proc.stderr
