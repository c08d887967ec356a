"""Design studies (`toldesign study`): sweep paths, a study on a 2-worker LocalCluster, a
study killed midway and resumed, failing points, bad study files."""

import csv
import json
import multiprocessing
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import RADIUS_SWEEP

from toldesign.errors import InputError
from toldesign.model.loader import problem_from_dict
from toldesign.model.study import load_study, parse_path, set_path

psutil = pytest.importorskip("psutil")
pytest.importorskip("distributed")

from toldesign.app.study import run_study  # noqa: E402

PLANAR = "planar2r"


def write(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


# --- paths and study files (no Dask) ------------------------------------------------------

def test_paths_by_key_index_and_joint_name():
    assert parse_path("robot.joints[q2].a") == ["robot", "joints", "[q2]", "a"]
    assert parse_path("allocation.costs.prismatic.b") == ["allocation", "costs",
                                                          "prismatic", "b"]
    data = {"robot": {"tool": {"xyz": [0, 0, 0.1]},
                      "joints": [{"name": "q1"}, {"name": "q2", "a": 0.1}]},
            "envelopes": [{"type": "prism", "half_widths": [1, 1, 1]}]}
    set_path(data, "robot.tool.xyz[2]", "0.2 m")
    set_path(data, "robot.joints[q2].a", "5 mm")
    set_path(data, "envelopes[0].half_widths", ["2 mm"] * 3)
    set_path(data, "allocation.costs.g.b", 3.0)  # tables the base leaves out are made
    assert data["robot"]["tool"]["xyz"] == [0, 0, "0.2 m"]
    assert data["robot"]["joints"][1]["a"] == "5 mm"
    assert data["envelopes"][0]["half_widths"] == ["2 mm"] * 3
    assert data["allocation"] == {"costs": {"g": {"b": 3.0}}}
    with pytest.raises(InputError, match=r"robot.joints\[q9\].*no item named 'q9'.*q1, q2"):
        set_path(data, "robot.joints[q9].a", 0.1)
    with pytest.raises(InputError, match=r"envelopes\[3\].*has 1 items"):
        set_path(data, "envelopes[3].radius", 0.1)
    with pytest.raises(ValueError, match="cannot read"):
        parse_path("robot..tool")


@pytest.mark.parametrize("body, field, message", [
    ('problem = "planar2r"\n[[axes]]\npath = "robot.joints[q7].a"\nvalues = [0.1]',
     r"point 0 .*robot.joints\[q7\]", "no item named 'q7'"),
    ('problem = "planar2r"\n[[axes]]\npath = "envelopes[0].radius"\nvalues = ["1 kg"]',
     r"point 0 \(envelopes\[0\].radius = \"1 kg\"\): envelopes\[0\].radius", "kg"),
    ('problem = "planar2r"\n[[axes]]\npath = "envelopes[0].radius"\n'
     'values = ["1 mm", "-1 mm"]', r"point 1 .*envelopes\[0\].radius", "greater than 0"),
    ('problem = "planar2r"\n[[axes]]\npath = "allocation.semantic"\nvalues = ["paper"]',
     r"allocation.semantic", "unknown key"),
    ('problem = "planar2r"\n[[axes]]\npath = "envelopes[0].radius"\nvalue = [1]',
     r"axes\[0\].value", "unknown key"),
    ('problem = "planar2r"\nmode = "product"', r"study.toml: \(top level\)", "needs \\[\\[axes"),
    ('problem = "nosuch"\n[[axes]]\npath = "x"\nvalues = [1]', r"study.toml: problem",
     "neither a file"),
    ('problem = "planar2r"\n[[axes]]\npath = "a"\nstart = 1\nstop = 2',
     r"axes\[0\]", "start"),
])
def test_bad_study_files_name_the_field(tmp_path, body, field, message):
    path = write(tmp_path, body)
    with pytest.raises(InputError) as info:
        load_study(path)
    assert re.search(field, info.value.field), info.value.field
    assert re.search(message, info.value.message), info.value.message


def test_bad_study_file_on_the_command_line(tmp_path):
    path = write(tmp_path, 'problem = "planar2r"\n[[axes]]\npath = "robot.tool.xyz[2]"\n'
                           'values = ["1 s"]\n')
    done = subprocess.run([sys.executable, "-m", "toldesign", "study", str(path)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "robot.tool" in done.stderr and "point 0" in done.stderr, done.stderr


def test_points_of_a_product_and_a_list(tmp_path):
    product = load_study(write(tmp_path, """\
        problem = "planar2r"
        [[axes]]
        path = "envelopes[0].radius"
        start = 1
        stop = 3
        num = 3
        unit = "mm"
        [[axes]]
        path = "allocation.semantics"
        values = ["worst-case", "paper"]
        """))
    assert [p.si for p in product.points][:3] == [
        {"envelopes[0].radius": 0.001, "allocation.semantics": "worst-case"},
        {"envelopes[0].radius": 0.001, "allocation.semantics": "paper"},
        {"envelopes[0].radius": 0.002, "allocation.semantics": "worst-case"}]
    assert len({p.hash for p in product.points}) == 6
    (tmp_path / "sub").mkdir()
    (tmp_path / "problems").mkdir()
    base = Path(__file__).resolve().parent.parent / "problems" / "planar2r.toml"
    (tmp_path / "problems" / "planar2r.toml").write_text(base.read_text())
    listed = load_study(write(tmp_path / "sub", """\
        problem = "../problems/planar2r.toml"
        mode = "list"
        [[points]]
        "envelopes[1].angle" = "1 mrad"
        [[points]]
        "envelopes[1].angle" = "3 mrad"
        "allocation.semantics" = "paper"
        """))
    assert listed.swept == ["envelopes[1].angle", "allocation.semantics"]
    assert [p.si for p in listed.points] == [
        {"envelopes[1].angle": 0.001},
        {"envelopes[1].angle": 0.003, "allocation.semantics": "paper"}]


# --- on a 2-worker LocalCluster -----------------------------------------------------------

STUDY = """\
    title = "planar 2R: sphere radius, semantics and a fixed joint"
    problem = "planar2r"
    [[axes]]
    path = "envelopes[0].radius"
    values = ["0.5 mm", "1 mm"]
    [[axes]]
    path = "allocation.semantics"
    values = ["worst-case", "paper"]
    [[axes]]
    path = "allocation.fixed"          # 1 rad on q1: no envelope can hold, the point fails
    values = [{}, { q1 = "1 rad" }]
    """


def _pid(record) -> int:
    return int(record["worker"].rsplit(":", 1)[1])


@pytest.mark.slow
def test_study_on_a_two_worker_local_cluster(tmp_path):
    study = load_study(write(tmp_path, STUDY))
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    run = run_study(study, tmp_path / "out", workers=2)
    assert run.workers == 2 and run.computed == 8 and run.reused == 0
    # every process the cluster started has ended
    pids = {_pid(r) for r in run.records}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(psutil.pid_exists(p) for p in pids):
        time.sleep(0.1)
    assert not any(psutil.pid_exists(p) and psutil.Process(p).status() != "zombie"
                   for p in pids)
    # multiprocessing's resource tracker, started once per interpreter by the first
    # spawned process, lives as long as this interpreter: not the cluster's
    left = {p.pid for p in psutil.Process().children(recursive=True)
            if "multiprocessing.resource_tracker" not in " ".join(p.cmdline())}
    assert left <= before
    assert multiprocessing.active_children() == []

    ok = [(p, r) for p, r in zip(study.points, run.records, strict=True) if r["status"] == "ok"]
    failed = [(p, r) for p, r in zip(study.points, run.records, strict=True)
              if r["status"] != "ok"]
    assert len(ok) == 4 and len(failed) == 4 and run.failed == 4
    assert all(p.inputs["allocation.fixed"] for p, _ in failed)
    assert all(r["error"] and r["solution"] is None for _, r in failed)
    # per point the in-process Problem.solve, to 1e-9
    for point, record in ok:
        expected = problem_from_dict(point.problem, name="planar2r").solve().to_dict()
        got = record["solution"]
        assert got["semantics"] == point.inputs["allocation.semantics"]
        for a, b in zip(got["results"], expected["results"], strict=True):
            np.testing.assert_allclose([a["tolerances"][j] for j in ("q1", "q2")],
                                       [b["tolerances"][j] for j in ("q1", "q2")],
                                       rtol=1e-9, atol=0)
            assert a["active"] == b["active"]
            assert a["utilisation"] == pytest.approx(b["utilisation"], rel=1e-9)

    out = tmp_path / "out"
    assert sorted(p.name for p in (out / "points").iterdir()) == sorted(
        f"{p.hash}.json" for p in study.points)
    table = list(csv.DictReader((out / "results.csv").open()))
    assert [int(r["point"]) for r in table] == list(range(8))
    # values SI, each header with its unit (planar2r: two revolute joints, the radius a length)
    units = {"envelopes[0].radius": "m", "tolerance.q1": "rad", "tolerance.q2": "rad",
             "t.q1": "rad", "t.q2": "rad", "cost": "cost units", "utilisation": "1",
             "utilisation.0": "1", "utilisation.1": "1", "time": "s"}
    assert {f"{c} [{u}]" for c, u in units.items()} | {
        "allocation.semantics", "allocation.fixed", "active.envelope", "active.component",
        "active.configuration", "status", "error"} <= set(table[0])
    table = [{k.split(" [")[0]: v for k, v in row.items()} for row in table]
    for row, (point, record) in zip(table, zip(study.points, run.records, strict=True),
                                    strict=True):
        assert float(row["envelopes[0].radius"]) == point.si["envelopes[0].radius"]
        assert row["status"] == record["status"]
        if record["status"] == "ok":
            result = record["solution"]["results"][0]
            assert float(row["t.q1"]) == result["tolerances"]["q1"]
            assert int(row["active.envelope"]) == result["active"]["envelope"]
            assert float(row["time"]) > 0
        else:
            assert row["error"] and row["t.q1"] == ""
    summary = json.loads((out / "results.json").read_text())
    assert summary["points"] == 8 and summary["failed"] == 4
    assert [r["point"] for r in summary["rows"]] == list(range(8))
    assert summary["rows"][0]["allocation.fixed"] == {}
    assert {k: summary["units"][k] for k in units} == units
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert "tolerance_q1--envelopes_0__radius.png" in figures
    assert "tolerance_q2--allocation_semantics.png" in figures
    assert all((out / "figures" / f).stat().st_size > 1000 for f in figures)
    # run again: nothing is recomputed, no cluster is started
    again = run_study(study, out, workers=2, figures=False)
    assert again.computed == 0 and again.reused == 8 and again.workers == 0
    assert [r["finished"] for r in again.records] == [r["finished"] for r in run.records]


@pytest.mark.slow
def test_a_rerun_with_certify_solves_again_rather_than_reusing(tmp_path):
    """The same two points rerun with certify = true into the same folder: both solved
    again (a certified solve is another result), each record certified; the points'
    hashes differ from the uncertified ones. Caught: a point's hash that ignores the solve
    options (the rerun would reuse the two uncertified results)."""
    body = """\
        problem = "planar2r"
        certify = {certify}
        [set]
        "workspace.samples" = 30
        [[axes]]
        path = "envelopes[0].radius"
        values = ["1 mm", "2 mm"]
        """
    out = tmp_path / "out"
    plain = load_study(write(tmp_path, body.format(certify="false"), "plain.toml"))
    first = run_study(plain, out, workers=1, figures=False)
    assert (first.computed, first.reused) == (2, 0)
    certified = load_study(write(tmp_path, body.format(certify="true"), "certified.toml"))
    assert not {p.hash for p in plain.points} & {p.hash for p in certified.points}
    second = run_study(certified, out, workers=1, figures=False)
    assert (second.computed, second.reused) == (2, 0)
    for record in second.records:
        assert record["status"] == "ok" and record["options"]["certify"] is True
        assert "certification" in record["solution"]["results"][0], record


# --- killed midway, then resumed ----------------------------------------------------------

KILLED = RADIUS_SWEEP.format(samples=2500)


def _study(path: Path, out: Path, **kwargs) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "toldesign", "study", str(path),
                             "--out", str(out), "--workers", "2", "--no-figures"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, **kwargs)


@pytest.mark.slow
def test_a_study_killed_midway_resumes_with_every_point_once(tmp_path):
    path = write(tmp_path, KILLED)
    out = tmp_path / "out"
    study = load_study(path)
    first = _study(path, out)
    points = out / "points"
    descendants: set[int] = set()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            descendants |= {p.pid for p in psutil.Process(first.pid).children(recursive=True)}
        except psutil.NoSuchProcess:
            break
        if points.is_dir() and len(list(points.glob("*.json"))) >= 3:
            break
        time.sleep(0.02)
    first.send_signal(signal.SIGKILL)  # no clean-up at all: the hardest interruption
    first.communicate(timeout=30)
    stored = {p.name: json.loads(p.read_text())["finished"] for p in points.glob("*.json")}
    assert 3 <= len(stored) < len(study.points), "the study was not killed midway"
    # the workers of the killed run end with it (they watch their parent)
    deadline = time.monotonic() + 15
    alive = descendants
    while alive and time.monotonic() < deadline:
        alive = {p for p in alive if psutil.pid_exists(p)
                 and psutil.Process(p).status() != "zombie"}
        time.sleep(0.1)
    assert not alive, f"processes of the killed study still run: {alive}"

    second = _study(path, out)
    stdout, stderr = second.communicate(timeout=120)
    assert second.returncode == 0, stderr
    assert f"{len(study.points) - len(stored)} solved" in stdout
    assert f"{len(stored)} stored before" in stdout
    files = sorted(points.glob("*.json"))
    assert sorted(f.name for f in files) == sorted(f"{p.hash}.json" for p in study.points)
    assert not list(points.glob("*.partial"))
    for name, finished in stored.items():  # the finished points were not recomputed
        assert json.loads((points / name).read_text())["finished"] == finished
    table = list(csv.DictReader((out / "results.csv").open()))
    assert [int(r["point"]) for r in table] == list(range(len(study.points)))
    assert len({r["hash"] for r in table}) == len(study.points)
    assert all(r["status"] == "ok" for r in table)


@pytest.mark.parametrize("workspace, streamed", [
    ({"samples": 250_000}, True),
    ({"samples": "250000"}, True),  # the schema reads a number given as text
    ({"samples": 150_000}, False),
    ({"samples": 250_000, "method": "grid"}, False),  # 7^6 = 117,649 points: held
])
def test_which_points_are_streamed_is_the_problems_own_answer(workspace, streamed):
    """The runner spreads a point's passes when `Problem.streamed` says so."""
    from toldesign.app.study import _streamed
    from toldesign.model.study import build_study

    study = build_study({"problem": "benhabib1987", "set": {"workspace": workspace},
                         "axes": [{"path": "robot.tool.xyz[2]", "values": ["0.1 m"]}]})
    point = study.points[0]
    assert _streamed(point, study.name) is streamed
    assert problem_from_dict(point.problem).streamed is streamed


@pytest.mark.slow
def test_a_progress_bar_on_a_terminal_and_none_off_one(tmp_path):
    """`toldesign study` with stderr on a terminal (a 120-column pseudo-terminal) draws tqdm's bar
    up to every point; with stderr a pipe it writes no bar, only its two summary lines."""
    import fcntl
    import pty
    import struct
    import termios

    path = write(tmp_path, 'problem = "planar2r"\n[[axes]]\npath = "envelopes[0].radius"\n'
                           'values = ["0.5 mm", "1 mm", "2 mm"]\n')
    command = [sys.executable, "-m", "toldesign", "study", str(path), "--workers", "1",
               "--no-figures"]
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 120, 0, 0))  # 120 wide
    process = subprocess.Popen(command + ["--out", str(tmp_path / "tty")], stderr=slave,
                               stdout=subprocess.PIPE, stdin=subprocess.DEVNULL)
    os.close(slave)
    shown = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the terminal's other side has closed: the process has ended
            break
        if not chunk:
            break
        shown += chunk
    os.close(master)
    assert process.wait(timeout=120) == 0
    text = shown.decode(errors="replace")
    assert re.search(r"100%\|[^\n]*\| 3/3 ", text), text  # the bar, full
    assert "point/s" in text or "s/point" in text
    piped = subprocess.run(command + ["--out", str(tmp_path / "pipe")], capture_output=True,
                           text=True, timeout=120)
    assert piped.returncode == 0, piped.stderr
    assert "3/3" not in piped.stderr and "%|" not in piped.stderr
    assert "3 points: 3 solved on 1 workers" in piped.stdout


# --- proved answers -----------------------------------------------------------------------

PROVED = """\
    problem = "planar2r"
    [prove]
    budget = 5
    gap = 1e-3
    [[axes]]
    path = "envelopes[0].radius"
    values = ["1 mm", "2 mm"]
    """


@pytest.mark.slow
def test_a_study_proves_every_answer(tmp_path):
    """planar2r's ray at each sphere radius, proved: the columns bracket the exact worst
    case, which has a closed form here. The sphere's is (l1 t1 + l2 |t1 + t2|) / R, the
    stretched arm with the joint errors of one sign (|J dq| <= l1 |dq1| + l2 |dq1 + dq2|
    by the triangle inequality, reached at q2 = 0); the triangle's (t1 + t2) / beta (the
    planar orientation error is exactly dq1 + dq2). fk(q + dq) departs from J dq by a
    relative O(t^2), below 1e-6 at these milliradians; so upper >= the worst of the two
    x (1 - 1e-6), and lower within the gap 1e-3 of it."""
    study = load_study(write(tmp_path, PROVED))
    assert study.options["prove"] == {"budget": 5.0, "gap": 1e-3}
    plain = load_study(write(tmp_path, PROVED.replace("[prove]\n    budget = 5\n    gap = "
                                                      "1e-3\n", ""), "plain.toml"))
    assert {p.hash for p in plain.points}.isdisjoint(p.hash for p in study.points)
    run = run_study(study, tmp_path / "out", workers=1, figures=False)
    table = [{k.split(" [")[0]: v for k, v in row.items()}  # the headers' units dropped
             for row in csv.DictReader((tmp_path / "out" / "results.csv").open())]
    assert len(table) == 2 and run.failed == 0
    for row in table:
        t1, t2, radius = float(row["t.q1"]), float(row["t.q2"]), float(
            row["envelopes[0].radius"])
        worst = max((0.4 * t1 + 0.3 * (t1 + t2)) / radius, (t1 + t2) / 2e-3)
        upper, lower = float(row["prove.upper"]), float(row["prove.lower"])
        assert worst * (1 - 1e-6) <= upper <= worst * (1 + 1e-3 + 1e-6), (upper, worst)
        assert worst * (1 - 1e-3 - 1e-6) <= lower <= worst * (1 + 1e-6), (lower, worst)
        assert float(row["prove.gap"]) == pytest.approx((upper - lower) / lower, rel=1e-9)
        assert row["prove.status"] == ("proved" if upper <= 1 else "disproved"
                                       if lower > 1 + 1e-9 else "open")


def test_a_proved_study_of_a_task_space_workspace_is_refused(tmp_path):
    path = write(tmp_path, 'problem = "ur5e-drilling"\n[prove]\n[[axes]]\n'
                           'path = "allocation.semantics"\nvalues = ["worst-case"]\n')
    with pytest.raises(InputError) as info:
        load_study(path)
    assert "point 0" in info.value.field and info.value.field.endswith("workspace")
    assert "task-space" in info.value.message
