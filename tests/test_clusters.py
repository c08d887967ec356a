"""Clusters that fail cleanly, and a study's folder that cannot mislead it (issue 20, item 6
and its smaller cases): a server that is no Dask scheduler, addresses Dask cannot read, a
scheduler lost mid-run (a real 2-worker cluster's, killed), stored point files that are not
records, two studies on one folder, file names from user text."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest
from helpers import RADIUS_SWEEP, free_port

distributed = pytest.importorskip("distributed")

from click.testing import CliRunner  # noqa: E402

from toldesign.app import distributed as cluster  # noqa: E402
from toldesign.app import study as runner  # noqa: E402
from toldesign.app import study_figures  # noqa: E402
from toldesign.app.cli import cli  # noqa: E402
from toldesign.errors import InputError, Note  # noqa: E402
from toldesign.model.study import load_study  # noqa: E402

STREAMED = ["solve", "benhabib1987-fig10", "--samples", "250000"]  # a streamed workspace


def write(folder: Path, text: str, name: str = "study.toml") -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


RADII = """\
    problem = "planar2r"
    [[axes]]
    path = "envelopes[0].radius"
    values = ["0.5 mm", "1 mm", "1.5 mm", "2 mm", "2.5 mm", "3 mm"]
    """


class _Quiet(SimpleHTTPRequestHandler):
    def log_message(self, *args):  # not into the command's captured stderr
        pass


@pytest.fixture
def web_server():
    """A plain HTTP server on 127.0.0.1 (as `python3 -m http.server`): it never answers
    Dask's handshake, which it reads as an unfinished request."""
    server = ThreadingHTTPServer(("127.0.0.1", 0), _Quiet)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


@pytest.mark.slow
def test_a_web_server_is_refused_within_the_connect_timeout(web_server, tmp_path,
                                                            monkeypatch):
    """solve --scheduler and study --scheduler both end, exit 2 naming --scheduler, once
    the connect timeout (2 s here, 10 s by default) has passed: they used to hang."""
    monkeypatch.setattr(cluster, "CONNECT_SECONDS", 2)
    path = write(tmp_path, RADII)
    for args in (STREAMED + ["--scheduler", web_server],
                 ["study", str(path), "--scheduler", web_server]):
        start = time.monotonic()
        result = CliRunner().invoke(cli, args)
        assert time.monotonic() - start < 2 + 8  # the timeout, and the problem's loading
        assert result.exit_code == 2, result.output
        assert result.stderr.startswith("toldesign: error: --scheduler: ")
        assert "answered as a Dask scheduler within 2 s" in result.stderr
        assert result.stderr.count("\n") == 1


@pytest.mark.parametrize("address", ["http://127.0.0.1:8999", "tcp://host:notaport",
                                     "tcp://127.0.0.1:70000", "tcp://127.0.0.1"])
def test_addresses_dask_cannot_read_are_refused_at_once(address, tmp_path):
    path = write(tmp_path, RADII)
    for args in (STREAMED + ["--scheduler", address],
                 ["study", str(path), "--scheduler", address]):
        result = CliRunner().invoke(cli, args)
        assert result.exit_code == 2, result.output  # was 3 (a ValueError) for solve
        assert result.stderr.startswith("toldesign: error: --scheduler: ")
        assert "is not a Dask scheduler's address" in result.stderr


class _LostClient:
    """A client whose scheduler has just gone: its futures come back cancelled for it."""

    status = "running"

    def nthreads(self):
        return {"tcp://127.0.0.1:1": 1, "tcp://127.0.0.1:2": 1}

    def submit(self, *args, **kwargs):
        return object()

    def gather(self, futures):
        self.status = "connecting"
        raise distributed.client.FutureCancelledError("run_part-1", "scheduler-connection-lost")

    def close(self, timeout=None):
        self.status = "closed"

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def test_a_scheduler_lost_during_a_solve_is_one_line(monkeypatch):
    """The pass's futures cancelled for a lost scheduler: exit 2 naming --scheduler, one
    line (it was exit 3 and a 37-line asyncio traceback)."""
    monkeypatch.setattr(cluster, "connect", lambda address, timeout=None: _LostClient())
    result = CliRunner().invoke(cli, STREAMED + ["--scheduler", "tcp://127.0.0.1:1"])
    assert result.exit_code == 2, result.output
    assert result.stderr == ("toldesign: error: --scheduler: lost the Dask scheduler at "
                             "'tcp://127.0.0.1:1' while it worked; start it again (or "
                             "another) and rerun\n")


def _start(command: list[str]) -> subprocess.Popen:
    return subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)  # its own group: ended as one


def _end(process: subprocess.Popen) -> None:
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    process.wait(timeout=30)


# test_study's 40 points killed midway, each slower (20,000 samples): a kill lands mid-run
KILLED = RADIUS_SWEEP.format(samples=20000)


@pytest.mark.slow
def test_a_study_whose_scheduler_is_killed_resumes_on_a_new_cluster(tmp_path):
    """A real cluster (`dask scheduler`, `dask worker --nworkers 2`); the scheduler killed
    (SIGKILL) once 3 points are stored: one line, exit 2, and no point stored as failed.
    The plain rerun, on a new (local, 2-worker) cluster, solves the others and only them;
    every point is then stored once, with the rows of a clean run (the points solved one
    after the other in this process, `run_here`)."""
    path, out = write(tmp_path, KILLED), tmp_path / "out"
    study = load_study(path)
    address = f"tcp://127.0.0.1:{free_port()}"
    scheduler = _start([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
                        "127.0.0.1", "--port", address.rsplit(":", 1)[1], "--no-dashboard"])
    workers = _start([sys.executable, "-m", "distributed.cli.dask_worker", address,
                      "--nworkers", "2", "--nthreads", "1", "--no-dashboard",
                      "--death-timeout", "20"])
    try:
        with distributed.Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        first = subprocess.Popen([sys.executable, "-m", "toldesign", "study", str(path),
                                  "--out", str(out), "--scheduler", address, "--no-figures"],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        points = out / "points"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and first.poll() is None:
            if points.is_dir() and len(list(points.glob("*.json"))) >= 3:
                break
            time.sleep(0.01)
        _end(scheduler)
        stdout, stderr = first.communicate(timeout=60)
    finally:
        _end(scheduler)
        _end(workers)
    assert first.returncode == 2, stderr
    assert stderr.startswith(f"toldesign: error: --scheduler: lost the Dask scheduler at "
                             f"{address!r}") and stderr.count("\n") == 1, stderr
    stored = {p.name: json.loads(p.read_text()) for p in points.glob("*.json")}
    assert 3 <= len(stored) < len(study.points), "the scheduler was not killed mid-run"
    assert all(r["status"] == "ok" for r in stored.values())  # none stored as failed
    assert f"{len(stored)} of {len(study.points)} points are stored" in stderr

    second = subprocess.run([sys.executable, "-m", "toldesign", "study", str(path), "--out",
                             str(out), "--workers", "2", "--no-figures"],
                            capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr
    assert second.stdout.startswith(f"{len(study.points)} points: "
                                    f"{len(study.points) - len(stored)} solved on 2 workers, "
                                    f"{len(stored)} stored before, 0 failed")
    assert sorted(p.name for p in points.glob("*.json")) == sorted(
        f"{p.hash}.json" for p in study.points)
    for name, record in stored.items():  # kept, not solved again
        assert json.loads((points / name).read_text())["finished"] == record["finished"]
    clean = runner.summary(study, runner.run_here(study))["rows"]
    rows = json.loads((out / "results.json").read_text())["rows"]
    assert [_answer(r) for r in rows] == [_answer(r) for r in clean]


def _answer(row: dict) -> dict:
    """A row without what differs between runs (when and where it was solved)."""
    return {k: v for k, v in row.items() if k not in ("time", "worker")}


@pytest.fixture
def stored_study(tmp_path):
    """A six-point study whose points are stored as a run stores them, solved here."""
    study = load_study(write(tmp_path, RADII))
    out = tmp_path / "out"
    (out / "points").mkdir(parents=True)
    for point in study.points:
        runner._store(out, point, study, runner.solve_point(point.to_json(), study.name,
                                                            False, None))
    return study, out


NOT_RECORDS = ["null", "[1, 2]", "42", "no status", "ok without a solution"]


@pytest.mark.slow
def test_stored_files_that_are_not_records_are_solved_again(stored_study):
    """null, [1, 2], 42, a record without status and one 'ok' without its solution: each
    point solved again (a note names them), its row then the clean one; the sixth point,
    a record, is used as stored."""
    study, out = stored_study
    clean = json.loads((out / "points" / f"{study.points[5].hash}.json").read_text())
    for point, kind in zip(study.points, NOT_RECORDS, strict=False):
        target = out / "points" / f"{point.hash}.json"
        record = json.loads(target.read_text())
        if kind == "no status":
            del record["status"]
        elif kind == "ok without a solution":
            record["solution"] = None
        target.write_text(json.dumps(record) if isinstance(record, dict) and kind
                          in ("no status", "ok without a solution") else kind)
    with pytest.warns(Note, match=r"5 stored point files are not records .* solved again: "
                                  r"point 0 \(.*NoneType, not a record\); point 1 \(.*list"):
        run = runner.run_study(study, out, workers=1, figures=False)
    assert run.computed == 5 and run.reused == 1 and run.failed == 0
    assert run.records[5]["finished"] == clean["finished"]
    rows = json.loads((out / "results.json").read_text())["rows"]
    expected = runner.summary(study, runner.run_here(study))["rows"]
    assert [_answer(r) for r in rows] == [_answer(r) for r in expected]
    assert all(r["tolerance.q1"] is not None for r in rows)


def test_a_second_study_on_one_folder_is_refused_while_the_first_runs(stored_study):
    """The folder's lock held (as a running study holds it): another study into it is
    refused at once, naming --out and the process; once released, it runs."""
    study, out = stored_study
    path = Path(study.path)
    with runner._only_study_in(out):
        result = CliRunner().invoke(cli, ["study", str(path), "--out", str(out),
                                          "--no-figures"])
        assert result.exit_code == 2, result.output
        assert result.stderr == (f"toldesign: error: --out: another study (process "
                                 f"{os.getpid()}) is writing into {str(out)!r}; wait for it "
                                 "to finish (its points are then stored for this one), or "
                                 "give another --out\n")
    again = CliRunner().invoke(cli, ["study", str(path), "--out", str(out), "--no-figures"])
    assert again.exit_code == 0 and "0 solved" in again.stdout and "6 stored" in again.stdout


@pytest.mark.parametrize("groups", [{"a.b": ["q1"], "a_b": ["q2"]},
                                    {"g" * 300: ["q1", "q2"]}])
@pytest.mark.slow
def test_figure_names_from_user_text_are_safe_and_unique(tmp_path, groups):
    """Groups `a.b` and `a_b` (one figure over the other before) get two files; a
    300-character group (`File name too long`, exit 3, before) a name cut short with a hash
    of the whole. Every figure drawn is its own file, named within 255 bytes."""
    pytest.importorskip("matplotlib")
    study = load_study(write(tmp_path, f"""\
        problem = "planar2r"
        [set]
        "allocation.groups" = {json.dumps(groups)}
        [[axes]]
        path = "envelopes[0].radius"
        values = ["0.5 mm", "1 mm"]
        """.replace('": ', '" = ')))
    out = tmp_path / "out"
    (out / "points").mkdir(parents=True)
    records = [runner._record(p, study, runner.solve_point(p.to_json(), study.name, False,
                                                           None)) for p in study.points]
    assert all(r["status"] == "ok" for r in records), records[0]["error"]
    run = runner.StudyRun(study, out, records, len(records), 0, 1, 0.0)
    figures = runner.write_results(run)[2:]
    files = sorted((out / "figures").iterdir())
    drawn = study_figures.outputs(runner.rows(study, records))  # per group and envelope
    assert len(figures) == len(set(figures)) == len(files) == len(drawn) == len(groups) + 2
    assert all(len(f.name.encode()) <= 255 for f in files)
    if len(groups) == 1:
        (long,) = [f for f in files if "ggg" in f.name]
        assert study_figures._digest("tolerance." + "g" * 300) in long.name


def test_a_stored_record_is_held_to_its_shape():
    """The shape check on its own: the record a run writes passes, each defect is named."""
    study = load_study(Path(__file__).parent.parent / "studies" / "tool-length.toml")
    point = study.points[0]
    good = runner._record(point, study, {"status": "error", "error": "InputError: x",
                                         "solution": None, "results": [],
                                         "group_units": {}, "time": 0.5, "worker": None})
    assert runner._not_a_record(good, point) == ""
    for change, why in (({"status": "done"}, "neither 'ok' nor 'error'"),
                        ({"time": "soon"}, "malformed"), ({"error": None}, "without its error"),
                        ({"status": "ok"}, "without a solution"),
                        ({"hash": "0" * 24}, "another point's")):
        assert why in runner._not_a_record({**good, **change}, point)
    with pytest.raises(InputError):
        cluster.checked_address("tcp://127.0.0.1:0")
