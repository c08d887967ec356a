"""Hostile and odd inputs (issue 10, "No silently wrong answer"), through the command line
in-process: each gets a clear answer or one line on stderr that names the field, exit 2; none
reads without end, crashes, leaks a Python warning or answers silently wrong.
"""

import json
import math
import os
import sys
import threading
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import problem_text

from toldesign.app.cli import cli
from toldesign.model.bundled import PROBLEMS_DIR

PLANAR = problem_text("planar2r")
ARCSEC = math.pi / 180 / 3600
WATCHDOG = 30  # seconds: a read that has not ended by then is one that never ends


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def one_error(result, *words):
    """The run was refused (exit 2) in one line on stderr that has every word."""
    assert result.exit_code == 2, (result.exit_code, result.output)
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("toldesign: error: "), result.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path


def run_within(seconds, *args, fifo=None):
    """`run(*args)` in a thread; if it has not returned within `seconds` the test fails,
    after a FIFO it may wait on is opened and closed by a writer (so the thread ends)."""
    box = {}
    thread = threading.Thread(target=lambda: box.update(result=run(*args)), daemon=True)
    thread.start()
    thread.join(seconds)
    if thread.is_alive():
        if fifo is not None:
            try:
                os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
            except OSError:
                pass
            thread.join(10)
        pytest.fail(f"toldesign {' '.join(map(str, args))} still reading after {seconds} s")
    return box["result"]


# --- 1. files are read only when regular, and at most 1 MiB -------------------------------

needs_fifo = pytest.mark.skipif(not hasattr(os, "mkfifo") or not Path("/dev/zero").exists(),
                                reason="needs FIFOs and /dev/zero (POSIX)")


@needs_fifo
def test_extends_reads_only_regular_files(tmp_path):
    # a FIFO no one writes to would block the read for ever; /dev/zero never ends (15 GB in
    # 40 s before the fix). The FIFO comes first: if regular files were not enforced, the
    # test fails there, unblocked, before it could start reading /dev/zero.
    fifo = tmp_path / "parent.toml"
    os.mkfifo(fifo)
    child = write(tmp_path, "child.toml", 'extends = "parent.toml"\n')
    line = one_error(run_within(WATCHDOG, "show", child, fifo=fifo), "FIFO",
                     "not a regular file", str(child))
    assert str(fifo.name) in line
    zero = write(tmp_path, "zero.toml", 'extends = "/dev/zero"\n')
    one_error(run_within(WATCHDOG, "show", zero), "/dev/zero", "character device",
              "not a regular file")


@needs_fifo
def test_a_problem_path_must_be_a_regular_file(tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    one_error(run("show", fifo), "PROBLEM", "FIFO", "not a regular file")
    one_error(run("show", "/dev/zero"), "PROBLEM", "/dev/zero", "character device")
    one_error(run("show", tmp_path), "PROBLEM", str(tmp_path), "a folder")
    # a folder searched by `check` with a FIFO in it: reported, not waited on
    write(tmp_path, "real.toml", PLANAR)
    one_error(run_within(WATCHDOG, "check", tmp_path, fifo=fifo), "pipe.toml", "FIFO")


def test_a_problem_file_over_one_mebibyte_is_refused_unread(tmp_path):
    # the cap is 1 MiB per file, directly or through extends; a 1 MiB comment is refused
    big = write(tmp_path, "big.toml", PLANAR + "#" * 2**20 + "\n")
    one_error(run("show", big), str(big), "larger than 1 MiB")
    child = write(tmp_path, "child.toml", 'extends = "big.toml"\ntitle = "child"\n')
    one_error(run("show", child), str(big), "larger than 1 MiB", "`extends` in")
    near = write(tmp_path, "near.toml", PLANAR + "#" * (2**20 - len(PLANAR) - 10) + "\n")
    assert near.stat().st_size < 2**20 and run("show", near).exit_code == 0


def test_undecodable_and_deeply_nested_files_are_refused(tmp_path):
    latin = write(tmp_path, "latin.toml", "")
    latin.write_bytes(PLANAR.replace("planar 2R", "planar 2R \xe9").encode("latin-1"))
    one_error(run("show", latin), str(latin), "not UTF-8", "0xe9")
    deep = write(tmp_path, "deep.toml", "a = " + "[" * 5000 + "]" * 5000 + "\n" + PLANAR)
    one_error(run("show", deep), str(deep), "nested too deeply")  # was a RecursionError
    nul = write(tmp_path, "nul.toml", 'extends = "a\\u0000b.toml"\n')
    one_error(run("show", nul), "not a valid path")  # was a ValueError: internal error


# --- 2. extends: a depth cap that says depth, and loops that say loop -----------------------

def chain(folder: Path, files: int) -> Path:
    """c0.toml extends c1.toml ... extends c{files-1}.toml, a complete problem: the head."""
    write(folder, f"c{files - 1}.toml", PLANAR)
    for k in range(files - 1):
        write(folder, f"c{k}.toml", f'extends = "c{k + 1}.toml"\ntitle = "link {k}"\n')
    return folder / "c0.toml"


def test_a_ten_deep_extends_chain_loads(tmp_path):
    result = run("show", chain(tmp_path, 10))  # 9 extends: refused as a "loop" before
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith("link 0\n")  # the head's title wins, the rest inherited
    assert "sphere R = 1 mm" in result.stdout
    (tmp_path / "long").mkdir()
    assert run("show", chain(tmp_path / "long", 17)).exit_code == 0  # 16 extends: the most


def test_a_too_deep_chain_says_depth_and_a_loop_says_loop(tmp_path):
    tmp_path = tmp_path.resolve()  # the loop is reported with the files' resolved paths
    line = one_error(run("show", chain(tmp_path, 19)), "more than 16 deep", "not a loop")
    assert "makes a loop" not in line
    write(tmp_path, "a.toml", 'extends = "b.toml"\n')
    write(tmp_path, "b.toml", 'extends = "sub/../a.toml"\n')  # the same file, spelled apart
    (tmp_path / "sub").mkdir()
    line = one_error(run("show", tmp_path / "a.toml"), "b.toml: extends", "makes a loop")
    assert f"{tmp_path / 'a.toml'} -> {tmp_path / 'b.toml'} -> {tmp_path / 'a.toml'}" in line
    write(tmp_path, "self.toml", 'extends = "self.toml"\n')
    one_error(run("show", tmp_path / "self.toml"), "self.toml: extends", "makes a loop")


# --- 3. a UTF-8 byte-order mark is dropped ---------------------------------------------------

def test_a_byte_order_mark_is_accepted(tmp_path):
    plain = write(tmp_path, "plain.toml", PLANAR)
    marked = tmp_path / "marked.toml"
    marked.write_bytes(b"\xef\xbb\xbf" + PLANAR.encode())
    result = run("show", marked, "--json")  # an opaque "invalid TOML" at line 1 before
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["envelopes"] == json.loads(
        run("show", plain, "--json").stdout)["envelopes"]
    child = write(tmp_path, "child.toml", '\ufeffextends = "marked.toml"\n')  # and in extends
    assert run("show", child).exit_code == 0


# --- 4. the marks of arc: ' arcminutes, " and '' arcseconds -----------------------------------

def tolerances_of(*args) -> dict:
    result = run("analyze", "puma560", "--samples", "50", "--json", *args)
    assert result.exit_code in (0, 1) and not result.stderr, result.output
    return json.loads(result.stdout)["tolerances"]


@pytest.mark.parametrize("mark, unit, seconds", [
    ('20"', "20 arcsec", 20), ("20''", "20 arcsec", 20), ("3'", "3 arcmin", 180),
    ("20\u2033", "20 arcsec", 20), ("3\u2032", "3 arcmin", 180)])
def test_arc_marks_are_arcminutes_and_arcseconds(mark, unit, seconds):
    # '20"' and "3'" were internal errors (pint's AssertionError), exit 1
    got = tolerances_of("-t", f"q4={mark}")["q4"]
    assert got == tolerances_of("-t", f"q4={unit}")["q4"]
    assert math.isclose(got, seconds * ARCSEC, rel_tol=1e-12)


def test_arc_marks_in_a_file_and_refused_for_lengths(tmp_path):
    marked = write(tmp_path, "marked.toml", PLANAR.replace('angle = "2 mrad"',
                                                           'angle = "412.5\\""'))
    result = run("show", marked, "--json")  # "Assertion failed," with no reason before
    assert result.exit_code == 0, result.output
    limits = json.loads(result.stdout)["envelopes"][1]["limits"]
    assert math.isclose(limits[0], 412.5 * ARCSEC, rel_tol=1e-12)
    # for a length the marks would be feet and inches to some readers: refused, not guessed
    one_error(run("analyze", "benhabib1987", "-t", 'q1=1"'), "--tolerance q1",
              "not a length", "inch")
    inches = write(tmp_path, "inches.toml", PLANAR.replace('radius = "1 mm"',
                                                           "radius = \"0.04'\""))
    one_error(run("show", inches), "envelopes[0].radius", "not a length")


# --- 5. one slip of case: "1 Mm" is not silently megametres ---------------------------------

def test_megametres_for_millimetres_are_refused(tmp_path):
    mega = write(tmp_path, "mega.toml", PLANAR.replace('radius = "1 mm"', 'radius = "1 Mm"'))
    one_error(run("show", mega), "envelopes[0].radius", "did you mean mm?", "over 1 km")
    one_error(run("analyze", "planar2r", "-t", "q1=2Mrad"), "--tolerance q1",
              "did you mean mrad?")
    # narrow: lower-case prefixes, large values in km, small ones in Mm pass as written
    for radius in ("2 km", "0.0005 Mm", "1 mm"):
        ok = write(tmp_path, "ok.toml", PLANAR.replace('radius = "1 mm"', f'radius = "{radius}"'))
        assert run("show", ok).exit_code == 0, radius


# --- 6. a count from --samples is named --samples -------------------------------------------

def test_a_grid_too_small_names_where_its_count_came_from(tmp_path):
    line = one_error(run("analyze", "planar2r", "-t", "q1=1mrad", "--samples", "3"),
                     "--samples", "at least 2**2 = 4 samples, got 3")
    assert "workspace.samples" not in line
    small = write(tmp_path, "small.toml", PLANAR.replace("samples = 400", "samples = 3"))
    line = one_error(run("show", small), f"{small}: workspace.samples", "got 3")
    assert "--samples" not in line
    assert run("analyze", "planar2r", "-t", "q1=1mrad", "--samples", "4").exit_code == 0


# --- 7. every output path gets a clear error ---------------------------------------------------

needs_proc = pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")


@needs_proc
@pytest.mark.parametrize("args, flag", [
    (["domain", "benhabib1987", "--x", "prismatic", "--y", "revolute", "--out",
      "/proc/fig.png"], "--out"),  # an existing folder no file can be made in: exit 1 or 3
    (["reproduce", "benhabib1987", "--overrun-samples", "100", "--figures", "/proc"],
     "--figures"),
    (["reproduce", "benhabib1987", "--overrun-samples", "100", "--figures", "/proc/x"],
     "--figures"),
    (["check", "planar2r", "--junit", "/proc/r.xml"], "--junit"),
])
def test_unwritable_outputs_are_refused_naming_the_flag(args, flag):
    if flag != "--junit":
        pytest.importorskip("matplotlib")
    one_error(run(*args), flag, "/proc")


# --- 8. Python warnings never reach stderr; toldesign's notes are one line --------------------

@pytest.fixture
def python_warnings():
    """Warnings shown as Python shows them outside pytest (which records them instead): on
    sys.stderr, each once per place."""
    with warnings.catch_warnings():
        warnings.resetwarnings()
        warnings.simplefilter("default")
        warnings.showwarning = lambda message, category, filename, lineno, file=None, \
            line=None: sys.stderr.write(warnings.formatwarning(message, category, filename,
                                                               lineno, line))
        yield


def compiler_that_fails(folder: Path) -> str:
    """A C compiler that knows its version but compiles nothing."""
    script = write(folder, "brokencc", '#!/bin/sh\nif [ "$1" = "--version" ]; then\n'
                   '  echo "brokencc 1.0"; exit 0\nfi\necho "brokencc: no" >&2\nexit 1\n')
    script.chmod(0o755)
    return str(script)


@pytest.mark.skipif(os.name != "posix", reason="a shell-script compiler")
@pytest.mark.parametrize("cc", ["false", "broken"])
def test_falling_back_to_the_vm_is_one_note(cc, tmp_path, monkeypatch, python_warnings):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.delenv("TOLDESIGN_NO_COMPILE", raising=False)
    monkeypatch.setenv("CC", compiler_that_fails(tmp_path) if cc == "broken" else cc)
    # two problems, two robots built and compiled, each failing: one note
    result = run("check", "benhabib1987-cone-0.1deg", "benhabib1987-cone-0.2deg")
    assert result.exit_code == 0, result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("toldesign: note: "), result.stderr
    assert "CasADi virtual machine" in lines[0]
    assert "passed, 0 failed" in result.stdout  # the VM's answers hold the expectations


def test_other_warnings_are_silenced(monkeypatch, python_warnings):
    import toldesign.model.loader as loader  # the command line imports it when it loads

    original = loader.load_problem

    def noisy(name):
        warnings.warn("a library's notice", UserWarning, stacklevel=1)
        warnings.warn("an old API", DeprecationWarning, stacklevel=1)
        return original(name)

    monkeypatch.setattr(loader, "load_problem", noisy)
    result = run("analyze", "planar2r", "-t", "q1=1mrad")
    assert result.exit_code == 0 and result.stderr == "", result.stderr


# --- 9. validate: tolerances below double precision's reach -----------------------------------

def validation(*args):
    result = run("validate", *args)
    text = [line.split() for line in result.stdout.splitlines()]
    return result, {row[0]: row for row in text if row and row[0].isdigit()}


def test_unresolvable_ratios_are_not_printed_but_noted():
    # 1e-15 rad moves the tool 1e-15 m; fk's coordinates (0.7 m) round to ~1e-16 m: the
    # ratio came out 1.147 and 1.138 (16 % off), silently
    result, rows = validation("planar2r", "-t", "q1=1e-15", "-t", "q2=1e-15")
    assert result.exit_code == 0, result.output
    assert [rows["0"][-4], rows["1"][-4]] == ["-", "-"], result.stdout  # the ratio column
    notes = result.stderr.splitlines()
    assert len(notes) == 2 and all(n.startswith("toldesign: note: ") for n in notes)
    assert "envelope [0]" in notes[0] and "double precision" in notes[0]
    data = json.loads(run("validate", "planar2r", "-t", "q1=1e-15", "-t", "q2=1e-15",
                          "--json").stdout)
    assert [e["ratio"] for e in data["envelopes"]] == [None, None]
    # at ordinary sizes the ratio is measured, with no note
    result, rows = validation("planar2r", "-t", "q1=1mrad", "-t", "q2=1mrad")
    assert result.stderr == "" and float(rows["0"][-4]) == pytest.approx(1.0, abs=1e-3)


def test_no_false_fail_below_double_precision(tmp_path):
    # tolerances of 1e-16 rad in an envelope of 1e-16 m: linearised utilisation 0.7, but
    # fk(q + dq) - fk(q) is all rounding: it reported FAIL (exit 1)
    tiny = write(tmp_path, "tiny.toml", PLANAR.replace('radius = "1 mm"', 'radius = "1e-16 m"'))
    one_error(run("validate", tiny, "-t", "q1=1e-16", "-t", "q2=1e-16"), "--tolerance",
              "double precision", "envelope [0]")
    result, rows = validation(tiny, "-t", "q1=1e-3", "-t", "q2=1e-3")  # resolved: measured
    assert result.exit_code == 1 and rows["0"][-4] != "-"  # a real FAIL, with its ratio


def test_a_ratio_of_no_error_is_a_dash():
    # only the prismatic joint moves: the triangle about z sees no error at all, 0 / 0
    result, rows = validation("cobra600", "-t", "d3=0.1mm")
    assert "nan" not in result.stdout
    assert rows["1"][-4] == "-" and rows["0"][-4] == "1.000000", result.stdout
    assert result.stderr == ""  # nothing to resolve: no note


# --- 10. the PUMA 560's d1 cites the copy it comes from ---------------------------------------

def test_puma_d1_cites_the_copy_it_comes_from():
    # d1 = 0.672 m is the toolbox repository's file of autumn 2020, which no release kept
    # (releases 0.7.0 to 1.5.0: 26.45 in = 0.67183 m); the source said only "the toolbox"
    data = json.loads(run("show", "puma560", "--json").stdout)
    assert data["robot"]["chain"].startswith("rz(q1) tz(0.672) ")
    assert "078064d" in data["source"] and "0.67183 m" in data["source"]
    assert "1.5.0" in data["source"] and "Oct. 2020" in data["robot"]["source"]


# --- 11. the dual saving is said to be first-order -------------------------------------------

def test_cost_saving_column_says_first_order():
    result = run("solve", "puma560-cost", "--samples", "300")
    assert result.exit_code == 0, result.output
    assert "first-order saving if loosened 1 %" in result.stdout


# --- more of the same kind ----------------------------------------------------------------------

@pytest.mark.parametrize("value", ["1 GNp", "1 m\u2070", "1 degC"])
def test_odd_units_are_refused_not_crashed_on(tmp_path, value):
    odd = write(tmp_path, "odd.toml", PLANAR.replace('radius = "1 mm"', f'radius = "{value}"'))
    one_error(run("show", odd), "envelopes[0].radius")


def test_a_cc_that_is_no_command_line_is_a_note(tmp_path, monkeypatch, python_warnings):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("TOLDESIGN_NO_COMPILE", raising=False)
    monkeypatch.setenv("CC", 'gcc "unclosed')  # shlex.split raised: an internal error
    result = run("analyze", "planar2r", "-t", "q1=1mrad")
    assert result.exit_code == 0, result.output
    assert result.stderr.startswith("toldesign: note: ") and result.stderr.count("\n") == 1


def test_a_folder_named_like_a_bundled_problem_does_not_hide_it(tmp_path, monkeypatch):
    # a path that is no regular file is refused only when it names no bundled problem
    monkeypatch.chdir(tmp_path)
    (tmp_path / "planar2r").mkdir()
    result = run("show", "planar2r")
    assert result.exit_code == 0 and result.stdout.startswith("Planar 2R arm"), result.output
    one_error(run("show", "./planar2r"), "a folder")


TWO_R = """
[robot]
name = "planar 2R"
ets = "rz(q1) tx({l1}) rz(q2) tx({l2})"

[[robot.joints]]
name = "q1"
type = "revolute"
limits = ["-180 deg", "180 deg"]

[[robot.joints]]
name = "q2"
type = "revolute"
limits = ["-150 deg", "150 deg"]

[workspace]
samples = 200
seed = 1

[[envelopes]]
type = "sphere"
radius = {radius}
"""


@pytest.mark.parametrize("radius", [1e-200, 1e-3, 1e9])
def test_extreme_envelope_sizes_are_solved_exactly(tmp_path, radius):
    """A 1e-200 m sphere gave a RuntimeWarning and "unbounded"; a 1e9 m one "q1, q2 move no
    envelope". Closed form: with t1 = t2 = s the worst sign vertex of the 2R arm's sphere is
    ||c1 + c2|| s = s sqrt(0.52 + 0.48 cos q2) (the columns 0.4 n1 + 0.3 n12 and 0.3 n12),
    so s = R / max over the samples of sqrt(0.52 + 0.48 cos q2), to 1e-9. The radius is
    written in m: a bare 1e9 would be noted as likely meant in mm (unit_notes)."""
    path = write(tmp_path, "arm", TWO_R.format(l1="0.4", l2="0.3", radius=f"\"{radius!r} m\""))
    result = run("solve", str(path), "--json")
    assert result.exit_code == 0 and result.stderr == "", result.output
    data = json.loads(result.stdout)
    from toldesign import load_problem

    Q = load_problem(path).configurations
    expected = radius / np.sqrt(0.52 + 0.48 * np.cos(Q[:, 1])).max()
    for value in data["results"][0]["tolerances"].values():
        assert value == pytest.approx(expected, rel=1e-9)
    analysis = run("analyze", str(path), "-t", f"q1={expected}", "-t", f"q2={expected}")
    assert analysis.exit_code == 0 and " 1.0000 " in analysis.stdout, analysis.output


def test_a_chain_that_overflows_is_refused_not_nan(tmp_path):
    """Links of 1e308 m: analyze printed `nan ... FAIL` with exit 0. No robot is that large:
    refused as it is read, naming the constant (beyond 1e6 m)."""
    path = write(tmp_path, "huge", TWO_R.format(l1="1e308", l2="1e308", radius="0.001"))
    for args in (("analyze", str(path), "-t", "q1=1mrad"), ("solve", str(path))):
        result = run(*args)
        one_error(result, "robot.ets: 1e308: 1e+308 m is no robot's dimension", "1e+06 m")


def test_no_joint_is_free_for_being_small_beside_another_envelope(tmp_path):
    """A 10 m sphere beside a 1e-13 rad triangle: q1 (prismatic, seen only by the sphere)
    was called free because its rows were compared with the triangle's. It is limited: the
    sphere alone gives t1 = 10 m (the slide's column is a unit vector), the triangle t2 =
    1e-13 rad (rz = dq2); max-volume with one group each reaches both, exactly."""
    path = write(tmp_path, "pr", """
[robot]
name = "PR"
ets = "tz(q1) rz(q2)"
[[robot.joints]]
name = "q1"
type = "prismatic"
limits = ["0 m", "1 m"]
[[robot.joints]]
name = "q2"
type = "revolute"
limits = ["-180 deg", "180 deg"]
[workspace]
samples = 20
[[envelopes]]
type = "sphere"
radius = "10 m"
[[envelopes]]
type = "triangle"
axis = "z"
angle = "1e-13 rad"
[allocation]
objective = "max-volume"
""")
    result = run("solve", str(path), "--json")
    assert result.exit_code == 0, result.output
    tolerances = json.loads(result.stdout)["tolerances"]
    assert tolerances["q1"] == pytest.approx(10.0, rel=1e-6)
    assert tolerances["q2"] == pytest.approx(1e-13, rel=1e-6)


@pytest.mark.parametrize("table, field", [
    ("[workspace]\nsamples = true", "samples is a boolean"),
    ('[allocation]\nobjective = "max-volume"\nweights = { q1 = true }', "weights['q1']"),
    ('[[envelopes]]\ntype = "sphere"\nradius = false', "radius is a boolean"),
])
def test_booleans_are_no_numbers(tmp_path, table, field):
    """pydantic's lax mode read `true` as 1 (one sample, a weight of 1)."""
    path = write(tmp_path, "b", f'extends = "{PROBLEMS_DIR / "planar2r.toml"}"\n{table}\n')
    one_error(run("show", str(path)), field, "write a number or a string")


FOUND_BY_FUZZ = {  # cases scripts/fuzz.py found (exit 3 before): (file, arguments, outcome)
    "unmoved-envelope-domain": ("""
envelopes = [{ type = "triangle", axis = "y", angle = "1 mrad" },
             { type = "cone", axis = "y", angle = 0.001 }]
[robot]
name = "fuzzed"
ets = "ry(q1) ty(0.3 m) ry(q2) tx(0.3 m)"
[[robot.joints]]
name = "q1"
type = "revolute"
limits = ["-90 deg", "90 deg"]
[[robot.joints]]
name = "q2"
type = "revolute"
limits = ["-90 deg", "90 deg"]
[workspace]
samples = 50
[allocation]
semantics = "statistical"
""", ["--x", "q1", "--y", "q2"], 0),
    "unrepresentable-domain": ("""
envelopes = [{ type = "cone", axis = "y", angle = "1e200 rad" },
             { type = "sphere", radius = 0.1 }]
[robot]
name = "fuzzed"
ets = "rx(q1) ty(0.3 m) tz(q2) rx(q3) tx(2)"
[[robot.joints]]
name = "q1"
type = "revolute"
limits = ["-90 deg", "90 deg"]
[[robot.joints]]
name = "q2"
type = "prismatic"
limits = ["0 m", "0.5 m"]
[[robot.joints]]
name = "q3"
type = "revolute"
limits = ["-90 deg", "90 deg"]
[workspace]
samples = 50
""", ["--x", "q1", "--y", "q3"], 2),
}


@pytest.mark.parametrize("name", FOUND_BY_FUZZ)
def test_domains_the_fuzz_found(tmp_path, name):
    """A cone no joint of the domain moves (a planar arm's tilt, statistical semantics) has
    no piece: the triangle alone bounds it, (z_e / z_t) sqrt(t1^2 + t2^2) <= 1 mrad (ry = dq1 +
    dq2; z_e / z_t = 1), so the
    intercepts are 1 mrad. A 1e200 rad cone's rows are not representable: refused."""
    text, args, code = FOUND_BY_FUZZ[name]
    path = write(tmp_path, name, text)
    result = run("domain", str(path), *args, "--json")
    assert result.exit_code == code, result.output
    if code == 2:
        one_error(result, "envelopes:", "not representable in double precision")
        return
    vertices = json.loads(result.stdout)["vertices"]
    assert vertices[0] == pytest.approx([1e-3, 0.0], abs=1e-12)
    assert vertices[-1] == pytest.approx([0.0, 1e-3], abs=1e-12)
