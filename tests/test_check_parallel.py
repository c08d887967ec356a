"""`toldesign check` over several problems in forked workers (`check.check_problems`): the
same outcomes, in the same order, and the same notes as one problem after another; Ctrl-C
stops the workers with the command (exit 130, one line, no worker left running)."""

import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
from helpers import write_file

from toldesign import load_problem
from toldesign.app import check
from toldesign.model.bundled import PROBLEMS_DIR

PLANAR = f'extends = "{PROBLEMS_DIR / "planar2r.toml"}"\n'
# planar2r's worst case at q2 = 0 is (0.7 + 0.3) m x t: 0.1 mrad keeps the 1 mm sphere
# (0.1 mm), 2 mrad does not (2 mm)
HOLDS = ('[[expect]]\nname = "small"\ncheck = "pass"\n'
         'tolerances = { q1 = "0.1 mrad", q2 = "0.1 mrad" }\n')
BREAKS = ('[[expect]]\nname = "large"\ncheck = "pass"\n'
          'tolerances = { q1 = "2 mrad", q2 = "2 mrad" }\n')
# a bare 0.2 (m) sphere on a 1 m arm: the note names envelopes[0].radius when it is checked
NOTED = ('[[envelopes]]\ntype = "sphere"\nradius = 0.2\n'
         '[[expect]]\nname = "noted"\ncheck = "pass"\ntolerances = { q1 = "1 mrad" }\n')


def _run(problems, processes):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        outcomes = check.check_problems(problems, processes)
    seen = [(o.problem, o.name, o.passed, o.measured, o.expected, o.error) for o in outcomes]
    return seen, [(w.category, str(w.message)) for w in caught]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forked workers: Linux")
def test_forked_workers_give_the_serial_outcomes_and_notes(tmp_path):
    texts = {"holds": PLANAR + HOLDS, "breaks": PLANAR + BREAKS,
             "bare": PLANAR,  # no expectations: nothing to check, nothing forked for it
             "noted": PLANAR + NOTED}
    serial, forked = ([load_problem(write_file(tmp_path, text, f"{name}.toml"))
                       for name, text in texts.items()] for _ in range(2))
    (outcomes, notes), (forked_outcomes, forked_notes) = _run(serial, 1), _run(forked, 2)
    assert forked_outcomes == outcomes
    assert [(o[1], o[2]) for o in outcomes] == [("small", True), ("large", False),
                                               ("noted", True)]
    assert forked_notes == notes
    assert any("envelopes[0].radius" in text for _, text in notes), notes


def _children(pid: int) -> set[int]:
    found = set()
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and int((entry / "stat").read_text().rsplit(")", 1)[1]
                                            .split()[1]) == pid:
                found.add(int(entry.name))
        except (OSError, IndexError, ValueError):
            pass
    return found


def _running(pid: int) -> bool:
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] \
            != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forked workers: Linux")
@pytest.mark.slow
def test_ctrl_c_stops_the_workers_with_the_command():
    """Ctrl-C reaches the terminal's whole process group: the workers ignore it, the command
    stops them and exits 130 with one line; the two certified problems keep both workers
    busy for seconds, so the interrupt lands while they run."""
    command = [sys.executable, "-m", "toldesign", "check", "puma560-cost", "ur5e-tolerances"]
    env = dict(os.environ, TOLDESIGN_WORKERS="2")
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, start_new_session=True, env=env)
    try:
        deadline, workers = time.monotonic() + 120, set()
        while len(workers) < 2 and process.poll() is None and time.monotonic() < deadline:
            workers = _children(process.pid)
            time.sleep(0.05)
        assert len(workers) == 2, "the command should have forked two workers"
        os.killpg(process.pid, signal.SIGINT)
        out, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 130, (out, err)
    assert err.strip() == "toldesign: interrupted", err  # click starts a fresh line
    deadline = time.monotonic() + 20
    while any(_running(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_running(w) for w in workers)


def test_certification_runs_on_one_blas_thread(monkeypatch):
    """Issue 20's threads: certification's L-BFGS-B steps run with the BLAS pools held to
    one thread (threadpoolctl), whatever size they have outside (a thread per core here)."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    from toldesign.synthesis import certify

    def blas_threads():
        return {p["num_threads"] for p in threadpoolctl.threadpool_info()
                if p["user_api"] == "blas"}

    if blas_threads() in (set(), {1}):
        pytest.skip("no BLAS pool of more than one thread to hold")
    seen, original = [], certify.fmin_l_bfgs_b

    def watched(*args, **kwargs):
        seen.append(blas_threads())
        return original(*args, **kwargs)

    monkeypatch.setattr(certify, "fmin_l_bfgs_b", watched)
    load_problem("planar2r").solve(certify=True)
    assert seen and all(threads == {1} for threads in seen), seen[:3]
    assert blas_threads() not in (set(), {1})  # restored on leaving
