"""The smaller cases of issue 20 (each was exit 3, a raw message, or output that misleads): an
unwritable stdout, control characters from the file on the terminal and in JUnit and HTML,
a utilisation printed with hundreds of digits, a tool no robot has, z_t and z_e that no
design means (the programs disagreed, or Clarabel gave status None)."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import problem_text, run_cli, write_file

from toldesign import load_problem
from toldesign.app.report import fixed

PLANAR = problem_text("planar2r")
ESC = "\x1b"


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs Linux's /dev/full")
@pytest.mark.parametrize("args", [["list"], ["show", "planar2r", "--json"]])
def test_a_full_disk_for_stdout_is_one_line(args):
    """`toldesign list > /dev/full` was an internal error (OSError ENOSPC), exit 3."""
    with open("/dev/full", "w") as full:
        proc = subprocess.run([sys.executable, "-m", "toldesign", *args], stdout=full,
                              stderr=subprocess.PIPE, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr == ("toldesign: error: output: cannot be written (No space left on "
                           "device)\n")



@pytest.mark.parametrize("args", [["list"], ["show", "planar2r", "--json"]])
@pytest.mark.slow
def test_a_reader_that_has_gone_is_exit_0_quietly(args):
    """`toldesign list | head -1`: head exits after one line, and the next write meets a
    closed pipe (EPIPE). It exited 1 when that write came inside the command (click takes
    EPIPE for a failure), 0 when at the last flush. Here the read end is closed before the
    command writes at all, so the first write fails inside it, every time; then a real
    `| head -1` through the shell."""
    proc = subprocess.Popen([sys.executable, "-m", "toldesign", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 0 and err == "", err
    shell = subprocess.run(["bash", "-c", 'set -o pipefail; "$0" -m toldesign "$@" | head -1',
                            sys.executable, *args], capture_output=True, text=True,
                           timeout=120)
    assert shell.returncode == 0 and shell.stderr == "", shell.stderr
    assert len(shell.stdout.splitlines()) == 1

CONTROL = (PLANAR.replace('title = "Planar 2R arm', 'title = "\\u001b[2J\\u0007Planar 2R arm')
           .replace('type = "sphere"', 'type = "sphere"\nname = "ball\\u001b[31m"')
           + '\n[allocation]\ngroups = { "g\\u001b[1m" = ["q1"], q2 = ["q2"] }\n\n'
             '[[expect]]\nname = "bell\\u0007 \\u202eevil"\ncheck = "tolerance"\n'
             'group = "q2"\nat_least = "0.5 mrad"\n')


def test_control_characters_reach_no_terminal(tmp_path):
    """A title, an envelope's label, a group's and an expectation's name with ESC, BEL and a
    bidi override: shown escaped as Python writes them, every table still aligned."""
    path = write_file(tmp_path, CONTROL)
    for args in (("show", path), ("solve", path), ("check", path)):
        result = run_cli(*args)
        assert result.exit_code == 0, result.output
        assert not any(c in result.output for c in (ESC, "\x07", "\u202e")), result.output
    shown = run_cli("show", path).stdout
    assert shown.startswith("\\x1b[2J\\x07Planar 2R arm") and "[0] ball\\x1b[31m: sphere" in shown
    checked = run_cli("check", path).stdout
    assert "bell\\x07 \\u202eevil" in checked
    header, rule = run_cli("solve", path).stdout.splitlines()[2:4]
    assert header.startswith("g\\x1b[1m (mrad)") and len(header.split("  ")[0]) == \
        len(rule.split("  ")[0])  # the column as wide as its escaped name
    error = run_cli("domain", path, "--x", "q9", "--y", "q2")  # the groups listed, escaped
    assert error.exit_code == 2 and ESC not in error.stderr and "g\\x1b[1m" in error.stderr


def test_junit_with_control_characters_is_xml(tmp_path):
    """`check --junit` wrote the BEL raw: XML 1.0 admits no such character, and lxml refused
    the file."""
    from lxml import etree

    report = tmp_path / "junit.xml"
    assert run_cli("check", write_file(tmp_path, CONTROL), "--junit", report).exit_code == 0
    tree = etree.parse(str(report))
    (case,) = tree.iter("testcase")
    assert case.get("name") == "bell\\x07 \\u202eevil"


def test_an_html_report_with_control_characters_is_clean(tmp_path):
    """Title, labels and names, in the page's text and in its inline figures (SVG text)."""
    pytest.importorskip("matplotlib")
    import lxml.html

    page = tmp_path / "r.html"
    result = run_cli("report", write_file(tmp_path, CONTROL), "--samples", "50", "--max-draws",
                 "10000", "--grid", "3", "--out", page)
    assert result.exit_code == 0, result.output
    text = page.read_text(encoding="utf-8")
    unsafe = [c for c in text if (ord(c) < 32 and c not in "\t\n\r") or c in "\x7f\u202e"]
    assert unsafe == [] and "ball\\x1b[31m" in text
    lxml.html.document_fromstring(text)


def test_utilisations_past_a_million_print_in_scientific_notation():
    """q1 = 1e100 rad on the 2R arm: utilisation sqrt(0.25 + 0.24 cos q2) x 1e100 / 1 mm,
    about 7e102; printed with .4f it had 103 digits."""
    result = run_cli("analyze", "planar2r", "-t", "q1=1e100")
    assert result.exit_code == 1
    row = next(line for line in result.stdout.splitlines() if line.startswith("0  sphere"))
    utilisation = float(row.split()[7])
    q2 = load_problem("planar2r").configurations[:, 1]
    expected = 1e100 * np.sqrt(0.25 + 0.24 * np.cos(q2)).max() / 1e-3  # ||column 1||
    assert utilisation == pytest.approx(expected, rel=1e-4) and "e+102" in row
    assert max(len(cell) for cell in row.split()) < 20
    assert fixed(0.99562) == "0.9956" and fixed(1e200) == "1.0000e+200"
    assert fixed(999_999.0) == "999999.0000" and fixed(float("nan")) == "nan"


def test_a_tool_no_robot_has_is_refused_naming_it(tmp_path):
    """A tool offset of 1e200 m printed a 200-digit utilisation; no robot's dimension is
    beyond 1e6 m (levers of a micrometre would be lost in round-off beside it)."""
    path = write_file(tmp_path, PLANAR.replace('ets = "rz(q1)', 'tool = { xyz = [1e200, 0, 0] }\n'
                                                           'ets = "rz(q1)'))
    result = run_cli("analyze", path, "-t", "q1=1mrad")
    assert result.exit_code == 2
    (line,) = result.stderr.splitlines()
    assert "robot.tool" in line and "1e+200 m is no robot's dimension" in line, line


def planar_statistical(z_t: float, z_e: float) -> float:
    """The ray t1 = t2 = s of planar2r under normal errors, in closed form: with f = z_e/z_t,
    the sphere needs f ||J_p||_F s <= R, ||J_p||_F^2 = l1^2 + 2 l2^2 + 2 l1 l2 cos q2, and
    the triangle (rz = dq1 + dq2) f sqrt 2 s <= beta."""
    q2 = load_problem("planar2r").configurations[:, 1]
    frobenius = np.sqrt(0.16 + 2 * 0.09 + 2 * 0.12 * np.cos(q2)).max()
    f = z_e / z_t
    return min(1e-3 / (f * frobenius), 2e-3 / (f * math.sqrt(2)))


@pytest.mark.parametrize("z, field", [("z_t = 1e-9", "z_t"), ("z_e = 1e10", "z_e"),
                                      ("z_t = 1e300", "z_t"), ("z_e = 0.001", "z_e")])
def test_a_z_no_design_means_is_refused_naming_it(tmp_path, z, field):
    """z_t = 1e-9 ended in "the convex program gave s = 4.3757e-13, the closed form
    4.3770e-13", z_e = 1e10 in "Clarabel status None"."""
    text = PLANAR + f'\n[allocation]\nsemantics = "statistical"\nstatistical = {{ {z} }}\n'
    result = run_cli("solve", write_file(tmp_path, text))
    assert result.exit_code == 2
    (line,) = result.stderr.splitlines()
    assert f"allocation.statistical.{field}" in line and "between 0.01 and 100" in line, line


@pytest.mark.parametrize("z_t, z_e", [(0.01, 3.0), (3.0, 100.0), (100.0, 0.01)])
def test_z_at_the_ends_of_its_range_is_solved_right(tmp_path, z_t, z_e):
    text = (PLANAR + f'\n[allocation]\nsemantics = "statistical"\n'
                     f'statistical = {{ z_t = {z_t}, z_e = {z_e} }}\n')
    (ray,) = load_problem(write_file(tmp_path, text)).solve().results
    np.testing.assert_allclose(ray.tolerances, planar_statistical(z_t, z_e), rtol=1e-9)


def test_the_installed_command_is_quiet_about_a_broken_stdout_at_exit():
    """After the one error line nothing else: no "Exception ignored" when Python flushes
    stdout at exit (which also made the exit code 120)."""
    if not Path("/dev/full").exists():
        pytest.skip("needs Linux's /dev/full")
    fd = os.open("/dev/full", os.O_WRONLY)
    try:
        proc = subprocess.run([sys.executable, "-m", "toldesign", "show", "planar2r"],
                              stdout=fd, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(fd)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr


def test_no_tolerance_beside_huge_rows_is_no_error_not_nan(tmp_path):
    """Found by the fuzz run: a prism of 1e-200 um (rows of ~1e205 per rad) analysed with
    no tolerance given, statistical semantics: the squared rows overflowed to inf, times the
    zero tolerances nan, printed as the utilisation. No joint error is no task error: 0."""
    text = PLANAR.replace('type = "sphere"\nradius = "1 mm"',
                          'type = "prism"\nhalf_widths = ["1e-200 um", "1 mm", "1 mm"]')
    result = run_cli("analyze", write_file(tmp_path, text), "--semantics", "statistical",
                     "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert [e["utilisation"] for e in data["envelopes"]] == [0.0, 0.0]
