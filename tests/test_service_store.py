"""The service's jobs in a real database: the schema is the migrations', a queued job is
claimed once however many claim it, a server killed by `kill -9` mid-job leaves its results,
its queue and a study's finished points in the store (its running job interrupted, or run
again with --resume) and no process behind, it stops gracefully on SIGTERM and Ctrl-C, and
two servers on one PostgreSQL share their jobs: one reads and cancels what the other runs.

PostgreSQL is Debian's, started for the session in a temporary folder (conftest.py)."""

import contextlib
import json
import os
import signal
import threading
import time

import pytest

if os.environ.get("TOLDESIGN_REQUIRE_POSTGRES"):  # .ci/run: these tests may not be skipped
    import fastapi  # noqa: F401
    import sqlalchemy  # noqa: F401
else:
    pytest.importorskip("sqlalchemy")
    pytest.importorskip("fastapi")

from click.testing import CliRunner  # noqa: E402
from helpers import alive, descendants, new_database, poll_job, start_server, stop_server, wait_gone  # noqa: E402

from toldesign.app.cli import cli  # noqa: E402
from toldesign.app.service.store import ACTIVE, ANONYMOUS, Base, Store  # noqa: E402

SLOW = {"problem": "benhabib1987", "samples": 20_000_000}  # minutes of streamed passes
CAPS = ["--max-samples", 20_000_000]
# four points of about 1.3 s each (100,000 samples drawn from four seeds, one robot)
STUDY = {"problem": "benhabib1987", "set": {"allocation.ratios": [1],
                                            "workspace.samples": 100_000},
         "axes": [{"path": "workspace.seed", "values": [1, 2, 3, 4]}]}


def cli_json(*args) -> dict:
    result = CliRunner().invoke(cli, [*args, "--json"])
    assert result.exit_code in (0, 1), result.output
    return json.loads(result.stdout)


def clean(log) -> None:
    """Nothing in a server's log that is an internal error, a traceback or a leak."""
    text = log.read_text()
    assert "Traceback" not in text and "internal-error" not in text, text[-3000:]
    assert "leaked" not in text and "resource_tracker" not in text, text[-3000:]


@pytest.fixture
def started():
    """`start_server` for this test: a server still running at its end (the test failed
    before it stopped it) is killed, with every process it started."""
    made = []

    def start(*args, **kwargs):
        made.append(start_server(*args, **kwargs))
        return made[-1]

    yield start
    for process, client in made:
        if process.poll() is None:
            with contextlib.suppress(AssertionError):
                stop_server(process, client, signal.SIGKILL)


@pytest.fixture
def sqlite_url(tmp_path):
    return f"sqlite:///{tmp_path / 'jobs.sqlite3'}"


@pytest.fixture
def postgres_url(postgres, request):
    return new_database(postgres, "t_" + request.node.name.lower()[:40].replace("[", "_")
                        .replace("]", "").replace("-", "_"))


def test_the_schema_is_the_migrations(tmp_path):
    """Alembic's upgrade makes exactly the ORM's tables (autogenerate finds no difference),
    twice is once, and the downgrade removes them."""
    from alembic import command
    from alembic.autogenerate import compare_metadata
    from alembic.config import Config
    from alembic.migration import MigrationContext
    from sqlalchemy import inspect

    store = Store(f"sqlite:///{tmp_path / 'schema.sqlite3'}")
    store.migrate()
    store.migrate()
    with store.engine.connect() as connection:
        assert compare_metadata(MigrationContext.configure(connection), Base.metadata) == []
    config = Config()
    config.set_main_option("script_location", "toldesign.app.service:migrations")
    with store.engine.begin() as connection:
        config.attributes["connection"] = connection
        command.downgrade(config, "base")
    assert inspect(store.engine).get_table_names() == ["alembic_version"]
    store.close()


def test_finished_jobs_expire_by_age_and_count(tmp_path):
    """At --max-jobs, the oldest finished job makes room; with every job active, a new one
    is refused (StoreFull); a job finished longer ago than the age limit is dropped."""
    from toldesign.app.service.store import StoreFull

    store = Store(f"sqlite:///{tmp_path / 'expiry.sqlite3'}")
    store.migrate()
    server = store.register()
    ids = [store.add_job(ANONYMOUS, "solve", {}, {"k": k}, None, 3, 3600)["id"]
           for k in range(3)]
    with pytest.raises(StoreFull):
        store.add_job(ANONYMOUS, "solve", {}, {"k": 3}, None, 3, 3600)
    for _ in ids[:2]:  # the first two finish, the first one first
        job = store.claim(server)
        assert store.finish(job["id"], server, "done", {"r": 1})
        time.sleep(0.01)
    store.add_job(ANONYMOUS, "solve", {}, {"k": 3}, None, 3, 3600)
    assert store.job(ids[0], ANONYMOUS) is None  # the oldest finished made room
    assert store.job(ids[1], ANONYMOUS)["status"] == "done"
    time.sleep(0.05)
    store.prune(0.01)
    assert store.job(ids[1], ANONYMOUS) is None  # finished longer ago than the age
    assert store.job(ids[2], ANONYMOUS)["status"] == "queued"  # active: kept
    store.close()


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
@pytest.mark.slow
def test_a_queued_job_is_claimed_once(backend, request, tmp_path):
    """40 queued jobs, 4 threads claiming at once as 4 servers: each job taken exactly once
    (PostgreSQL: FOR UPDATE SKIP LOCKED; SQLite: one writer at a time)."""
    url = (f"sqlite:///{tmp_path / 'claims.sqlite3'}" if backend == "sqlite"
           else request.getfixturevalue("postgres_url"))
    store = Store(url)
    store.migrate()
    made = {store.add_job(ANONYMOUS, "solve", {}, {"k": k}, None, 100, 3600)["id"]
            for k in range(40)}
    taken: list[list[str]] = [[] for _ in range(4)]
    start = threading.Barrier(4)

    def claim(k: int) -> None:
        server = store.register()
        start.wait()
        while (job := store.claim(server)) is not None:
            taken[k].append(job["id"])

    threads = [threading.Thread(target=claim, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    every = [job for claimed in taken for job in claimed]
    assert sorted(every) == sorted(made)  # all of them, none twice
    store.close()


@pytest.mark.slow
def test_a_killed_server_leaves_its_results_its_queue_and_a_studys_points(tmp_path, started,
                                                                        sqlite_url):
    """kill -9 of a one-worker server while a study runs (a finished solve before it, a
    solve queued behind it): no process of it survives; restarted, the finished result is
    identical, the study is interrupted with its finished points' rows, the queued solve
    runs. Stopped by Ctrl-C with a long job running, then restarted with --resume: the study
    runs its missing points only and ends done, the long job runs again."""
    log = tmp_path / "server.log"
    process, client = started(log, CAPS, store=sqlite_url, workers=1)
    first = client.post("/v1/jobs", params={"problem": "benhabib1987"}).json()
    done = poll_job(client, first["id"], lambda j: j["status"] == "done")
    study = client.post("/v1/jobs", params={"command": "study"}, json=STUDY).json()
    queued = client.post("/v1/jobs", params={"problem": "planar2r"}).json()
    running = poll_job(client, study["id"], lambda j: j["result"] is not None)  # a point stored
    assert running["status"] == "running" and running["progress"]["stage"] == "points"
    assert client.get(f"/v1/jobs/{queued['id']}").json()["status"] == "queued"
    children = descendants(process.pid)
    assert running["worker_pid"] in children
    process.send_signal(signal.SIGKILL)
    process.wait(30)
    assert wait_gone(children) == [], "a worker outlived its server"

    process, client = started(log, CAPS, store=sqlite_url, workers=1)
    assert client.get(f"/v1/jobs/{first['id']}").json() == done
    interrupted = poll_job(client, study["id"], lambda j: j["status"] != "running", 30)
    assert interrupted["status"] == "interrupted"
    assert interrupted["error"]["error"] == "interrupted"
    assert "--resume" in interrupted["error"]["message"]
    kept = interrupted["result"]["rows"]
    assert 1 <= len(kept) < 4 and interrupted["result"]["points"] == 4
    assert kept[:len(running["result"]["rows"])] == running["result"]["rows"]
    ran = poll_job(client, queued["id"], lambda j: j["status"] not in ACTIVE)
    assert ran["status"] == "done" and ran["result"] == cli_json("solve", "planar2r")
    slow = client.post("/v1/jobs", params=SLOW).json()
    poll_job(client, slow["id"], lambda j: j["worker_pid"] is not None)
    stop_server(process, client, signal.SIGINT)  # Ctrl-C with a job running

    process, client = started(log, [*CAPS, "--resume"], store=sqlite_url, workers=2)
    finished = poll_job(client, study["id"], lambda j: j["status"] not in ACTIVE, 180)
    assert finished["status"] == "done" and finished["error"] is None
    rows = finished["result"]["rows"]
    assert [r["workspace.seed"] for r in rows] == [1, 2, 3, 4]
    assert rows[:len(kept)] == kept  # stored before the kill: kept, not solved again
    assert all(r["status"] == "ok" for r in rows)
    again = poll_job(client, slow["id"], lambda j: j["worker_pid"] is not None, 60)
    assert again["status"] == "running" and again["error"] is None
    assert client.delete(f"/v1/jobs/{slow['id']}").json()["status"] == "cancelled"
    # SIGTERM while a synchronous solve runs: it is answered before the server ends
    answers = []
    solving = threading.Thread(target=lambda: answers.append(client.post(
        "/v1/solve", params={"problem": "benhabib1987", "samples": 150_000})))
    solving.start()
    deadline = time.monotonic() + 60
    while client.get("/healthz").json()["pool"]["busy"] == 0:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    process.send_signal(signal.SIGTERM)
    solving.join(120)
    assert [a.status_code for a in answers] == [200], answers
    stop_server(process, client, signal.SIGTERM)
    clean(log)


@pytest.mark.slow
def test_two_servers_on_one_postgresql_store(tmp_path, started, postgres_url):
    """A job submitted to one server is read, and cancelled, through the other: the
    server running it stops its worker; a finished job is the same through both."""
    one, two = tmp_path / "one.log", tmp_path / "two.log"
    a_process, a = started(one, CAPS, store=postgres_url, workers=1)
    b_process, b = started(two, CAPS, store=postgres_url, workers=1)
    try:
        quick = a.post("/v1/jobs", params={"problem": "planar2r"}).json()
        through_b = poll_job(b, quick["id"], lambda j: j["status"] == "done")
        assert through_b == a.get(f"/v1/jobs/{quick['id']}").json()
        assert through_b["result"] == cli_json("solve", "planar2r")
        slow = a.post("/v1/jobs", params=SLOW).json()
        running = poll_job(b, slow["id"], lambda j: j["worker_pid"] is not None, 60)
        pid = running["worker_pid"]
        assert pid in descendants(a_process.pid) | descendants(b_process.pid)
        cancelled = b.delete(f"/v1/jobs/{slow['id']}")
        start = time.monotonic()
        assert cancelled.json()["status"] == "cancelled"
        while alive(pid) and time.monotonic() < start + 10:
            time.sleep(0.02)
        assert not alive(pid)
        print(f"\nworker stopped {time.monotonic() - start:.2f} s after the cancel")
        assert time.monotonic() - start < 3
        assert a.get(f"/v1/jobs/{slow['id']}").json()["status"] == "cancelled"
        for client in (a, b):  # the stopped worker replaced (degraded until then: 1 worker)
            deadline = time.monotonic() + 60
            while (health := client.get("/healthz").json())["status"] != "ok":
                assert time.monotonic() < deadline, health
                time.sleep(0.1)
            assert health["store"] == "postgresql" and health["pool"]["alive"] == 1
    finally:
        stop_server(a_process, a, signal.SIGTERM)
        stop_server(b_process, b, signal.SIGTERM)
    clean(one)
    clean(two)


def test_ci_installs_postgresql_and_then_requires_its_tests(tmp_path):
    """.ci/run's PostgreSQL step, under its own `set -euo pipefail`: with no binaries, as a
    user who is not root (a stand-in `id`), it says the tests will be skipped and goes on,
    requiring nothing; with the binaries there, it sets TOLDESIGN_REQUIRE_POSTGRES."""
    import subprocess
    from pathlib import Path

    script = (Path(__file__).parent.parent / ".ci" / "run").read_text(encoding="utf-8")
    start = script.index("if ! ls /usr/lib/postgresql/*/bin/initdb")
    step = script[start:script.index("python3 -m venv", start)]
    fake = tmp_path / "bin"
    fake.mkdir()
    for name, body in (("id", "echo 1000"), ("apt-get", "exit 100")):
        (fake / name).write_text(f"#!/bin/sh\n{body}\n")
        (fake / name).chmod(0o755)
    packages = tmp_path / "postgresql"
    step = step.replace("/usr/lib/postgresql", str(packages))

    def run():
        env = {k: v for k, v in os.environ.items() if k != "TOLDESIGN_REQUIRE_POSTGRES"}
        return subprocess.run(["bash", "-c", f"set -euo pipefail\n{step}\n"
                               "echo \"required=${TOLDESIGN_REQUIRE_POSTGRES:-}\""],
                              capture_output=True, text=True, timeout=30,
                              env={**env, "PATH": f"{fake}:{os.environ['PATH']}"})

    without = run()
    assert without.returncode == 0 and without.stdout.strip() == "required=", without
    assert "will be skipped" in without.stderr
    (packages / "15" / "bin").mkdir(parents=True)
    (packages / "15" / "bin" / "initdb").write_text("")
    present = run()
    assert present.returncode == 0 and present.stdout.strip() == "required=1", present
    assert present.stderr == ""
