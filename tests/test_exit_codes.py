"""Exit codes that mean something, and designs as tests (`toldesign check`, [[expect]]).

0 success, 1 a check failed (the full table still printed), 2 input refused, 3 internal
error, 130 interrupted: the same for every command. The reference for pass and fail is the
README's Table I k = 1 example (utilisation 1.0630 worst case, 0.9956 paper reading).
"""

import math
import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from click.testing import CliRunner

from toldesign.app.cli import cli
from toldesign.model.bundled import PROBLEMS_DIR
from toldesign.model.loader import load_problem


def tolerances(length: str, angle: str) -> list[str]:
    """-t options for the paper's robot: q1..q3 prismatic at `length`, q4..q6 at `angle`."""
    return ([f"--tolerance=q{i}={length}" for i in (1, 2, 3)]
            + [f"--tolerance=q{i}={angle}" for i in (4, 5, 6)])


K1, SMALL = tolerances("0.57mm", "0.57mrad"), tolerances("0.1mm", "0.1mrad")


def run(*args):
    return CliRunner().invoke(cli, list(args))


@pytest.mark.parametrize("args, code", [
    (["analyze", "benhabib1987", *SMALL], 0),
    (["analyze", "benhabib1987", *K1], 1),  # worst case 1.0630: FAIL
    (["analyze", "benhabib1987", *K1, "--json"], 1),
    (["analyze", "benhabib1987", *K1, "--semantics", "paper"], 0),  # 0.9956
    (["analyze", "benhabib1987", "-t", "q1=1furlongz"], 2),
    (["validate", "benhabib1987", *SMALL], 0),
    (["validate", "benhabib1987", *K1], 1),  # nonlinear 1.0630 too
    (["validate", "benhabib1987", "-t", "q9=1mm"], 2),
    (["solve", "planar2r"], 0),
    (["solve", "planar2r", "--samples", "0"], 2),
    (["domain", "planar2r", "--x", "q1", "--y", "q2"], 0),
    (["domain", "planar2r", "--x", "q1", "--y", "q3"], 2),
    (["show", "planar2r"], 0),
    (["show", "no-such-problem"], 2),
    (["list"], 0),
    (["check", "benhabib1987-cone-0.1deg"], 0),
    (["check", "no-such-problem"], 2),
    (["reproduce", "benhabib1987", "--overrun-samples", "100", "--check"], 0),
    (["reproduce", "nothing"], 2),
])
def test_exit_codes(args, code):
    result = run(*args)
    assert result.exit_code == code, result.output
    if code == 1:  # the table is printed in full, with the failing envelope marked
        assert "FAIL" in result.stdout or '"passed": false' in result.stdout
    if code == 2:
        assert result.stderr.startswith("toldesign: error: ") and result.stderr.count("\n") == 1


def test_internal_error_is_3_and_interrupt_is_130(monkeypatch):
    from toldesign.model.problem import Problem

    def broken(*args, **kwargs):
        raise RuntimeError("a bug")

    monkeypatch.setattr(Problem, "analyze", broken)
    result = run("analyze", "planar2r")
    assert result.exit_code == 3 and "internal error (RuntimeError: a bug)" in result.stderr

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(Problem, "analyze", interrupted)
    result = run("analyze", "planar2r")
    assert result.exit_code == 130 and result.stderr.strip() == "toldesign: interrupted"


def test_help_states_the_exit_codes():
    text = run("--help").stdout
    for line in ("0    success", "1    a check failed", "2    the input is refused",
                 "3    an internal error", "130  interrupted"):
        assert line in text


def write_problem(folder: Path, name: str, expectations: str) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(f'extends = "{PROBLEMS_DIR / "planar2r.toml"}"\n' + expectations)
    return path


PASSING = """
[[expect]]
name = "small tolerances keep the sphere"
check = "pass"
tolerances = { q1 = "0.1 mrad", q2 = "0.1 mrad" }
"""
# the 2R arm's worst case at q2 = 0 is (0.7 + 0.3) m x 2 mrad = 2 mm > 1 mm
FAILING = """
[[expect]]
name = "large tolerances keep the sphere"
check = "pass"
tolerances = { q1 = "2 mrad", q2 = "2 mrad" }
"""


def test_check_a_folder_with_a_pass_and_a_fail(tmp_path):
    write_problem(tmp_path, "good", PASSING)
    (tmp_path / "nested").mkdir()
    write_problem(tmp_path / "nested", "bad", FAILING)
    (tmp_path / "study.toml").write_text('base = "good.toml"\n')  # not a problem file
    junit = tmp_path / "report.xml"
    result = run("check", str(tmp_path), "--junit", str(junit))
    assert result.exit_code == 1, result.output
    assert "1 passed, 1 failed (2 problem files; 1 other TOML files skipped)" in result.stdout
    lines = {line.split("  ")[0]: line for line in result.stdout.splitlines()[2:4]}
    assert "small tolerances keep the sphere" in lines["pass"]
    assert "large tolerances keep the sphere" in lines["FAIL"]
    root = ET.parse(junit).getroot()
    cases = {c.get("name"): c for c in root.iter("testcase")}
    assert set(cases) == {"small tolerances keep the sphere", "large tolerances keep the sphere"}
    assert cases["large tolerances keep the sphere"].find("failure") is not None
    assert cases["small tolerances keep the sphere"].find("failure") is None
    assert root.get("tests") == "2" and root.get("failures") == "1"


@pytest.mark.slow
def test_bundled_problems_pass_their_checks():
    result = run("check", str(PROBLEMS_DIR))
    assert result.exit_code == 0, result.output
    assert " 0 failed" in result.stdout


def test_a_changed_printed_value_fails_with_its_entry_named(tmp_path):
    """Table I prints dq_R = 0.00420 rad at k = 0.1; 0.00450 is outside what the print
    allows (0.005 mrad + 2 %), so the copy must fail on exactly that entry."""
    for path in PROBLEMS_DIR.glob("benhabib1987*.toml"):
        shutil.copy(path, tmp_path)
    copy = tmp_path / "benhabib1987.toml"
    text = copy.read_text()
    assert text.count('ratio = 0.1\ngroup = "revolute"\nwithin = "4.20 mrad"') == 1
    copy.write_text(text.replace('ratio = 0.1\ngroup = "revolute"\nwithin = "4.20 mrad"',
                                 'ratio = 0.1\ngroup = "revolute"\nwithin = "4.50 mrad"'))
    result = run("check", str(copy))
    assert result.exit_code == 1, result.output
    failed = [line for line in result.stdout.splitlines() if line.startswith("FAIL")]
    assert len(failed) == 1 and "revolute at k = 0.1 (paper)" in failed[0]
    assert "4.5 mrad" in failed[0]


def test_expectations_are_not_inherited_through_extends():
    parent, child = load_problem("benhabib1987"), load_problem("benhabib1987-c05")
    assert len(parent.expectations) == 26 and child.expectations == []


@pytest.mark.parametrize("table, message", [
    ('check = "tolerance"\ngroup = "q1"\nwithin = "1 mrad"\nat_least = "1 mrad"',
     "expect[0]: give exactly one of `at_least` or `within`"),
    ('check = "tolerance"\ngroup = "q9"\nat_least = "1 mrad"', "expect[0].group: no group 'q9'"),
    ('check = "tolerance"\ngroup = "q1"\nat_least = "1 mm"', "expect[0].at_least: '1 mm' is not"),
    ('check = "budget"\nmax_cost = 10', "expect[0].check: a budget needs objective 'min-cost'"),
    ('check = "maybe"', "expect[0]: unknown expectation check; use one of pass, fail"),
    ('name = "x"', "expect[0]: each expectation needs a `check`"),
    ('check = "pass"\ntolerances = { q3 = "1 mrad" }',
     "expect[0].tolerances.q3: the robot has no joint 'q3'"),
    ('check = "proved"\ntolerances = { q3 = "1 mrad" }',
     "expect[0].tolerances.q3: the robot has no joint 'q3'"),
    ('check = "proved"\ntolerances = { q1 = "1 mrad" }\nbudget = 0',
     "expect[0].budget: Input should be greater than 0"),
])
def test_bad_expectations_name_the_field(tmp_path, table, message):
    path = write_problem(tmp_path, "bad", f"\n[[expect]]\n{table}\n")
    result = run("check", str(path))
    assert result.exit_code == 2, result.output  # refused before anything runs
    assert message in result.stderr and result.stderr.count("\n") == 1, result.stderr


@pytest.mark.slow
def test_pre_commit_hook_runs_check_on_problem_files():
    import re

    import yaml

    (hook,) = yaml.safe_load((PROBLEMS_DIR.parent / ".pre-commit-hooks.yaml").read_text())
    assert hook["id"] == "toldesign-check" and hook["entry"] == "toldesign check"
    assert hook["pass_filenames"] and re.search(hook["files"], "problems/puma560-cost.toml")
    assert re.search(hook["exclude"], "studies/tool-length.toml")
    # what pre-commit runs: the entry with the changed files appended
    args = hook["entry"].split()[1:] + [str(PROBLEMS_DIR / "puma560-cost.toml")]
    assert run(*args).exit_code == 0


def test_a_certified_expectation_on_rays_is_held(tmp_path):
    """`certified` on a ray allocation (no cost): each group's certified tolerance at least
    sampled / factor. The planar 2R's 400-point grid misses little of the box: its own
    certification measures the sampled answer's worst in the box; factor 1.1 holds."""
    path = write_problem(tmp_path, "rays", '\n[[expect]]\ncheck = "certified"\nfactor = 1.1\n')
    result = run("check", str(path))
    assert result.exit_code == 0, result.output
    assert re.search(r"certified tolerance within x1(\.0\d*)? of sampled", result.stdout)


def test_reproduce_check_fails_on_a_changed_table(tmp_path, monkeypatch):
    """reproduce --check holds the paper problems' expectations: with Table I's k = 0.1
    dq_R changed to 4.50 mrad (outside what its print allows) it exits 1, the entry named."""
    from toldesign.app import reproduce

    for path in PROBLEMS_DIR.glob("benhabib1987*.toml"):
        shutil.copy(path, tmp_path)
    copy = tmp_path / "benhabib1987.toml"
    copy.write_text(copy.read_text().replace('ratio = 0.1\ngroup = "revolute"\nwithin = '
                                             '"4.20 mrad"', 'ratio = 0.1\ngroup = "revolute"'
                                             '\nwithin = "4.50 mrad"'))
    monkeypatch.setattr(reproduce, "PROBLEMS", tuple(str(tmp_path / f"{n}.toml")
                                                     for n in reproduce.PROBLEMS))
    result = run("reproduce", "benhabib1987", "--overrun-samples", "100", "--check")
    assert result.exit_code == 1, result.output
    assert "FAIL  benhabib1987" in result.stdout and "revolute at k = 0.1 (paper)" in \
        result.stdout


def test_check_skips_toml_files_that_are_no_problem_files(tmp_path):
    """A pre-commit hook passes every changed .toml: pyproject.toml is skipped, not refused."""
    other = tmp_path / "pyproject.toml"
    other.write_text('[project]\nname = "x"\n')
    good = write_problem(tmp_path, "good", PASSING)
    result = run("check", str(other), str(good))
    assert result.exit_code == 0, result.output
    assert "1 passed, 0 failed (1 problem files; 1 other TOML files skipped)" in result.stdout


@pytest.mark.parametrize("args, field", [
    (["check", ""], "FILE_OR_NAME: is empty"),  # Path("") is "." : it searched the folder
    (["check", "/no/such/file.toml"], "FILE_OR_NAME: '/no/such/file.toml' is neither"),
    (["show", ""], "PROBLEM: is empty"),
])
def test_empty_or_missing_targets_are_named(args, field):
    result = run(*args)
    assert result.exit_code == 2 and result.stderr.count("\n") == 1, result.output
    assert result.stderr.startswith(f"toldesign: error: {field}"), result.stderr


@pytest.mark.slow
def test_a_proved_expectation_passes_fails_and_is_left_open(tmp_path):
    """benhabib1987's gantry with tolerances on its prismatic joints alone: the error is
    exactly R^T (dq1, dq2, dq3) in the tool frame, so the worst over the whole box of its
    1 mm tool-frame cube is sqrt 3 t / c (a tool axis along a diagonal of the base frame:
    tests/test_prove.py), and t = c / sqrt 3 = 0.57735 mm is the limit. At 0.57 mm
    (0.98727) it is proved; at 0.58 mm (1.00459) disproved, the envelope named with its
    lower bound, the closed form to the 6 digits shown; at 0.5773 mm (0.99991) a 0.2 s
    budget cannot close a gap of 1e-4 and the question is left open, both bounds shown."""
    def proved(name, t, budget=10, gap=1e-2):
        return (f'\n[[expect]]\nname = "{name}"\ncheck = "proved"\nbudget = {budget}\n'
                f'gap = {gap}\ntolerances = {{ q1 = "{t}", q2 = "{t}", q3 = "{t}" }}\n')

    path = tmp_path / "gantry.toml"
    path.write_text(f'extends = "{PROBLEMS_DIR / "benhabib1987.toml"}"\n'
                    + proved("inside", "0.57 mm") + proved("outside", "0.58 mm")
                    + proved("at the limit", "0.5773 mm", budget=0.2, gap=1e-6))
    result = run("check", str(path))
    assert result.exit_code == 1, result.output
    assert "1 passed, 2 failed" in result.stdout
    lines = {name: line for line in result.stdout.splitlines()
             for name in ("inside", "outside", "at the limit") if f" {name} " in line}
    assert lines["inside"].startswith("pass") and "proved <= 0.9" in lines["inside"]
    assert lines["outside"].startswith("FAIL")
    assert "disproved: envelope 0 (prism" in lines["outside"]
    assert f"reaches {math.sqrt(3) * 0.58:.6g}" in lines["outside"]
    assert lines["at the limit"].startswith("FAIL") and "open after 0.2 s: envelope 0" in \
        lines["at the limit"]
    bounds = re.search(r"([\d.]+) <= utilisation <= ([\d.]+)", lines["at the limit"])
    exact = math.sqrt(3) * 0.5773  # as printed, to 6 digits: 5e-6 relative
    assert float(bounds[1]) <= exact * (1 + 5e-6) and exact <= float(bounds[2]) * (1 + 5e-6)
