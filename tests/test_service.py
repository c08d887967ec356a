"""The HTTP service (`toldesign serve`), started for real on loopback (its own SQLite
store) and called over HTTP: its answers are the CLI's `--json`, bad input gets its status
and message (unknown query parameters, 405, a half-sent body, a client gone mid-body),
concurrent solves all succeed, jobs run, show progress and cancel, a killed idle worker is
replaced, and every process it started ends with it."""

import copy
import importlib.metadata
import json
import os
import signal
import socket
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import tomli_w

httpx = pytest.importorskip("httpx")
pytest.importorskip("fastapi")
pytest.importorskip("sqlalchemy")

from click.testing import CliRunner  # noqa: E402
from helpers import alive, descendants, poll_job, running_server  # noqa: E402

from toldesign.app.cli import cli  # noqa: E402
from toldesign.app.service.store import ACTIVE  # noqa: E402
from toldesign.model.bundled import bundled_problems  # noqa: E402

LIMITS = {"--max-body-bytes": 300_000, "--max-samples": 20_000_000, "--max-joints": 8,
          "--max-envelopes": 4, "--max-study-points": 6, "--solve-seconds": 60,
          "--max-jobs": 50, "--body-seconds": 2}
# The module's server allows a synchronous request 60 s: a loaded CI machine (load 9 on 2
# cores) took over 3 s for the engineers' commands. The time limit itself is held on a
# server of its own with 1 s (test_a_synchronous_solve_over_its_time_limit_is_503).
SLOW = 20_000_000  # samples of benhabib1987's solve: several seconds even on a free machine


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    log = tmp_path_factory.mktemp("service") / "server.log"
    with running_server(log, LIMITS, {"TOLDESIGN_JOB_AGE_SECONDS": "600"}) as (client, process):
        yield client, process, log


def cli_json(*args) -> dict:
    result = CliRunner().invoke(cli, [*args, "--json"])
    assert result.exit_code in (0, 1), result.output
    return json.loads(result.stdout)


def cli_error(*args) -> str:
    result = CliRunner().invoke(cli, list(args))
    assert result.exit_code == 2, result.output
    return result.stderr.strip().removeprefix("toldesign: error: ")


def bundled(client, name="benhabib1987") -> dict:
    response = client.get(f"/v1/problems/{name}")
    assert response.status_code == 200, response.text
    return response.json()


@pytest.mark.parametrize("command, query, args", [
    ("analyze", {"t": ["q1=0.5mm", "q4=20arcsec"]}, ["-t", "q1=0.5mm", "-t", "q4=20arcsec"]),
    ("analyze", {"t": ["q1=0.5mm"], "semantics": "paper", "samples": 50},
     ["-t", "q1=0.5mm", "--semantics", "paper", "--samples", "50"]),
    ("solve", {}, []),
    ("solve", {"semantics": "abs-bound", "samples": 200}, ["--semantics", "abs-bound",
                                                            "--samples", "200"]),
    ("validate", {"t": ["q1=0.5mm", "q5=1mrad"], "uniform": 3, "seed": 7, "samples": 40},
     ["-t", "q1=0.5mm", "-t", "q5=1mrad", "--uniform", "3", "--seed", "7", "--samples", "40"]),
    ("domain", {"x": "prismatic", "y": "revolute"}, ["--x", "prismatic", "--y", "revolute"]),
])
@pytest.mark.slow
def test_answers_are_the_clis_json(server, command, query, args):
    client, _, _ = server
    response = client.post(f"/v1/{command}", json=bundled(client),
                           params={**query, "name": "benhabib1987"})
    assert response.status_code == 200, response.text
    assert response.json() == cli_json(command, "benhabib1987", *args)


@pytest.mark.parametrize("name, command, query, args", [
    ("benhabib1987", "analyze", {"t": ["q1=0.57mm", "q4=0.57mrad"], "contributions": "true"},
     ["-t", "q1=0.57mm", "-t", "q4=0.57mrad", "--contributions"]),
    ("planar2r", "yield", {"t": ["q1=1.5mrad", "q2=1.5mrad"], "precision": 0.01, "seed": 3},
     ["-t", "q1=1.5mrad", "-t", "q2=1.5mrad", "--precision", "0.01", "--seed", "3"]),
    ("puma560-cost", "pareto", {"envelope": 0, "from": "0.25mm", "to": "1mm", "steps": 3,
                                "samples": 200},
     ["--envelope", "0", "--from", "0.25mm", "--to", "1mm", "--steps", "3", "--samples",
      "200"]),
    ("puma560", "map", {"t": ["q2=0.3mrad", "q3=0.3mrad"], "x": "q2", "y": "q3", "grid": 5,
                        "hold": ["q1=0"], "samples_per_cell": 2,
                        "x_range": ["0deg", "90deg"]},
     ["-t", "q2=0.3mrad", "-t", "q3=0.3mrad", "--x", "q2", "--y", "q3", "--grid", "5",
      "--hold", "q1=0", "--samples-per-cell", "2", "--x-range", "0deg", "90deg"]),
])
def test_the_engineers_commands_are_the_clis_json(server, name, command, query, args):
    """analyze --contributions, yield, pareto and map over HTTP: the CLI's --json."""
    client, _, _ = server
    response = client.post(f"/v1/{command}", json=bundled(client, name),
                           params={**query, "name": name})
    assert response.status_code == 200, response.text
    assert response.json() == cli_json(command, name, *args)


def test_the_engineers_commands_name_their_bad_options(server):
    client, _, _ = server
    cost = bundled(client, "puma560-cost")
    response = client.post("/v1/pareto", json=cost,
                           params={"envelope": 7, "from": "0.25mm", "to": "1mm"})
    assert response.status_code == 422 and "no envelope 7" in response.json()["message"]
    assert response.json()["detail"][0]["loc"][:2] == ["query", "envelope"]
    response = client.post("/v1/pareto", json=bundled(client),  # a ray allocation
                           params={"envelope": 0, "from": "0.25mm", "to": "1mm"})
    assert response.status_code == 422 and "min-cost" in response.json()["message"]
    response = client.post("/v1/map", json=bundled(client, "planar2r"),
                           params={"x": "q1", "y": "nonesuch"})
    assert response.status_code == 422 and "nonesuch" in response.json()["message"]
    response = client.post("/v1/map", json=bundled(client, "planar2r"),
                           params={"x": "q1", "y": "q2", "grid": 401,
                                   "samples_per_cell": 10_000})
    assert response.status_code == 422 and "--max-samples" in response.json()["message"]


def test_a_certified_solve_and_a_toml_body(server):
    client, _, _ = server
    text = (Path(bundled_problems()["planar2r"])).read_text()
    response = client.post("/v1/solve", content=text.encode(),
                           params={"certify": "true", "name": "planar2r"},
                           headers={"content-type": "application/toml"})
    assert response.status_code == 200, response.text
    assert response.json() == cli_json("solve", "planar2r", "--certify")


def test_problems_listed_and_each_one_accepted_back_as_it_is(server):
    client, _, _ = server
    assert client.get("/v1/problems").json() == cli_json("list")
    for name in bundled_problems():
        data = bundled(client, name)
        assert "extends" not in data and "urdf" not in data["robot"]
        # a path's, a pose table's or a trajectory's poses are their own: no samples
        fixed = any(k in data.get("workspace", {}) for k in ("path", "poses", "trajectory"))
        response = client.post("/v1/analyze", json=data,
                               params={"name": name, **({} if fixed else {"samples": 20})})
        assert response.status_code == 200, (name, response.text)
        assert response.json()["problem"] == name
    assert client.get("/v1/problems/nonesuch").status_code == 404
    assert client.get("/v1/problems/..%2Fpyproject.toml").status_code == 404


def test_task_space_workspaces_inline_and_under_the_sample_cap(server):
    """A recorded trajectory (its CSV inline: GET /v1/problems gives it so), a pose table
    as columns and rows, a cell: the CLI's --json; a CSV file refused, and a cell counted
    as the configurations its poses may resolve to (x 16 branches) against --max-samples."""
    client, _, _ = server
    recorded = bundled(client, "ur5e-pick-place")
    assert recorded["workspace"]["trajectory"]["csv"].startswith("# a pick-and-place")
    response = client.post("/v1/solve", json=recorded, params={"name": "ur5e-pick-place"})
    assert response.status_code == 200, response.text
    assert response.json() == cli_json("solve", "ur5e-pick-place")
    cell = bundled(client, "ur5e-drilling")
    response = client.post("/v1/analyze", json=cell, params={
        "name": "ur5e-drilling", "samples": 40, "t": ["q1=0.3mrad", "q5=0.3mrad"]})
    assert response.status_code == 200, response.text
    assert response.json() == cli_json("analyze", "ur5e-drilling", "--samples", "40", "-t",
                                       "q1=0.3mrad", "-t", "q5=0.3mrad")
    poses = copy.deepcopy(cell)
    poses["workspace"] = {"poses": {"columns": ["x [mm]", "y [mm]", "z [mm]", "roll [deg]",
                                                "pitch [deg]", "yaw [deg]"],
                                    "rows": [[500, 0, 150, 180, 0, 0], [650, 100, 150, 180, 0,
                                                                         30]]}}
    response = client.post("/v1/solve", json=poses)
    assert response.status_code == 200, response.text
    assert response.json()["configurations"] == 16  # every branch of both: eight each
    named = copy.deepcopy(poses)
    named["workspace"]["poses"] = {"file": "/etc/passwd"}
    response = client.post("/v1/solve", json=named)
    assert response.status_code == 422
    assert response.json()["message"].startswith("workspace.poses.file: a problem sent")
    response = client.post("/v1/solve", json=cell, params={"samples": 1_300_000})
    message = response.json()["message"]
    assert response.status_code == 422 and message.startswith("samples: 20,800,000 "
                                                              "configurations (1,300,000 poses")
    assert "more than 20,000,000, this service's cap" in message


def test_healthz_reports_the_limits_and_the_jobs(server):
    client, process, log = server
    health = client.get("/healthz").json()
    assert health["status"] == "ok" and health["workers"] == 2
    # the version as `toldesign --version` prints it, from the installed package's metadata
    assert health["version"] == importlib.metadata.version("toldesign")
    assert health["pool"]["kind"] == "local" and health["pool"]["alive"] == 2
    assert health["store"] == "sqlite" and health["keys"] == "optional"
    assert health["limits"] == {"max_body_bytes": 300_000, "max_samples": 20_000_000,
                                "max_joints": 8, "max_envelopes": 4, "max_study_points": 6,
                                "solve_seconds": 60.0, "job_seconds": 3600.0,
                                "body_seconds": 2.0}
    assert health["jobs"]["max_jobs"] == 50 and health["jobs"]["max_age_seconds"] == 600.0
    # one start-up line says where it listens
    started = [line for line in log.read_text().splitlines() if "serving on" in line]
    assert started == [f"toldesign: serving on {client.base_url} (2 workers; store "
                       f"sqlite:///{log.parent / 'store.sqlite3'}; keys optional)"]
    docs = client.get("/docs")
    assert docs.status_code == 200 and "swagger" in docs.text.lower()
    paths = client.get("/openapi.json").json()["paths"]
    assert {"/v1/analyze", "/v1/solve", "/v1/validate", "/v1/domain", "/v1/yield",
            "/v1/pareto", "/v1/map", "/v1/jobs", "/v1/prove",
            "/v1/jobs/{job_id}", "/v1/problems", "/v1/problems/{name}", "/healthz"} <= set(paths)
    solved = paths["/v1/solve"]["post"]["responses"]["200"]["content"]["application/json"]
    assert solved["schema"]["$ref"].endswith("/SolutionResponse")


def edited(client, change) -> dict:
    data = copy.deepcopy(bundled(client))
    data.pop("expect", None)  # they check the bundled problem's answers
    change(data)
    return data


def nine_joints(data):
    data["robot"]["ets"] = " ".join(f"rz(q{k})" for k in range(1, 10))
    data["robot"]["joints"] = [{"name": f"q{k}", "type": "revolute",
                                "limits": ["0 deg", "90 deg"]} for k in range(1, 10)]
    data["allocation"] = {}


def test_bad_input_gets_its_status_and_message(server, tmp_path):
    client, _, _ = server

    def post(body=None, command="solve", **kwargs):
        return client.post(f"/v1/{command}", json=body, **kwargs)

    # a body over its cap: 413
    big = edited(client, lambda d: d.update(source="x" * 400_000))
    response = post(big)
    assert response.status_code == 413 and "300,000 bytes" in response.json()["message"]
    # malformed: 422 with pydantic's field locations, and the CLI's message
    negative = edited(client, lambda d: d["envelopes"][0].update(half_widths=[-1, 1, 1]))
    response = post(negative)
    body = response.json()
    assert response.status_code == 422 and body["error"] == "input"
    assert body["message"].startswith("envelopes[0].half_widths")
    assert body["detail"][0]["loc"][:3] == ["body", "envelopes", 0]
    response = post(edited(client, lambda d: d["robot"].update(colour="red")))
    assert response.status_code == 422
    assert response.json()["message"] == "robot.colour: unknown key (check its spelling " \
        "against the problem-file schema, docs/reference/problem-schema.md)"
    response = client.post("/v1/solve", content=b"{not json",
                           headers={"content-type": "application/json"})
    assert response.status_code == 422 and "invalid JSON" in response.json()["message"]
    response = client.post("/v1/solve", content=b"x = [", headers={"content-type":
                                                                   "application/toml"})
    assert response.status_code == 422 and "invalid TOML" in response.json()["message"]
    assert post([1, 2]).status_code == 422
    # bad options: the query parameter named, with the CLI's message
    response = post(bundled(client), "analyze", params={"t": "q9=1mm"})
    assert response.status_code == 422
    assert response.json()["message"] == cli_error("analyze", "benhabib1987", "-t", "q9=1mm") \
        .replace("--tolerance", "t")
    response = post(bundled(client), "analyze", params={"samples": 0})
    assert response.status_code == 422 and response.json()["detail"][0]["loc"] == ["query",
                                                                                  "samples"]
    # caps: samples, joints, envelopes, 422 naming the field and the cap
    for body, params, field, cap in [
            (bundled(client), {"samples": 30_000_000}, "samples", "20,000,000"),
            (edited(client, lambda d: d["workspace"].update(samples=25_000_000)), {},
             "workspace.samples", "20,000,000"),
            (edited(client, nine_joints), {}, "robot.joints", "8"),
            (edited(client, lambda d: d.update(envelopes=d["envelopes"] * 5)), {},
             "envelopes", "4")]:
        response = post(body, params=params)
        message = response.json()["message"]
        assert response.status_code == 422 and message.startswith(field + ":"), message
        assert f"more than {cap}, this service's cap" in message
    # infeasible and unbounded: 422 with the CLI's message
    for kind, change in [
            ("unbounded", lambda d: d.update(envelopes=[{"type": "cone", "angle": "1 mrad"}])),
            ("infeasible", lambda d: d.update(allocation={
                "fixed": {"q1": "3 mm"}, "groups": {"revolute": ["q4", "q5", "q6"]}}))]:
        data = edited(client, change)
        response = post(data)
        assert response.status_code == 422 and response.json()["error"] == kind, response.text
        path = tmp_path / f"{kind}.toml"
        path.write_text(tomli_w.dumps(data))
        assert response.json()["message"] == cli_error("solve", str(path))
    # no file is ever read: extends, a URDF path
    response = post({"extends": "/etc/passwd", **bundled(client)})
    assert response.status_code == 422 and response.json()["message"].startswith("extends:")
    urdf = edited(client, lambda d: d["robot"].update(urdf="/etc/passwd"))
    response = post(urdf)
    assert response.status_code == 422 and response.json()["message"].startswith("robot.urdf:")
    toml = b'extends = "benhabib1987.toml"\n'
    response = client.post("/v1/solve", content=toml,
                           headers={"content-type": "application/toml"})
    assert response.status_code == 422 and "can name no file" in response.json()["message"]


@pytest.mark.slow
def test_a_synchronous_solve_over_its_time_limit_is_503(tmp_path):
    """The time limit on a synchronous solve: 503 naming it and pointing to /v1/jobs, its
    worker stopped well before the solve would end (20M samples: several seconds even on a
    free machine), and the service goes on answering."""
    with running_server(tmp_path / "server.log", {**LIMITS, "--solve-seconds": 1}) as (
            client, _):
        data = client.get("/v1/problems/benhabib1987").json()
        start = time.monotonic()
        response = client.post("/v1/solve", json=data, params={"samples": SLOW})
        assert response.status_code == 503, response.text
        assert "1 s" in response.json()["message"] and "/v1/jobs" in response.json()["message"]
        assert time.monotonic() - start < 30
        assert client.post("/v1/analyze", json=data).status_code == 200


def test_geometric_contributors_are_held_to_the_joint_cap(server):
    """Nine geometric contributors on the 6-joint UR5e (under --max-joints 8 itself): 422
    naming tolerances.geometric and the cap, before anything is built. Caught: the service
    dropping that cap (the request is then solved, or times out: 200 or 503)."""
    client, _, _ = server
    data = bundled(client, "ur5e-tolerances")
    data.pop("expect", None)
    data["tolerances"]["geometric"] = [
        {"joint": f"q{k}", "parameter": p, "name": f"{p}{k}"}
        for k in range(1, 7) for p in ("a", "d")][:9]
    response = client.post("/v1/solve", json=data, params={"samples": 50})
    message = response.json()["message"]
    assert response.status_code == 422, response.text
    assert message.startswith("tolerances.geometric: 9 geometric contributors is more than "
                              "8, this service's cap (--max-joints"), message


def test_twenty_concurrent_solves_all_succeed(server):
    client, _, _ = server
    data = bundled(client)
    expected = cli_json("solve", "benhabib1987")

    def solve(_):
        with httpx.Client(base_url=str(client.base_url), timeout=120) as own:
            return own.post("/v1/solve", json=data, params={"name": "benhabib1987"})

    with ThreadPoolExecutor(20) as pool:
        responses = list(pool.map(solve, range(20)))
    assert [r.status_code for r in responses] == [200] * 20
    assert all(r.json() == expected for r in responses)


def wait_for(client, job_id, states=(), seconds=60, until=None) -> dict:
    """The job once its status is one of `states` (or `until(job)` holds)."""
    return poll_job(client, job_id, lambda job: job["status"] in states
                    or (until is not None and until(job)), seconds)


def test_a_job_runs_to_completion_and_another_is_cancelled(server):
    client, _, _ = server
    response = client.post("/v1/jobs", json=bundled(client), params={"name": "benhabib1987"})
    assert response.status_code == 202
    job = response.json()
    assert job["status"] in ("queued", "running") and job["result"] is None
    assert response.headers["location"] == f"/v1/jobs/{job['id']}"
    done = wait_for(client, job["id"], ("done", "failed"))
    assert done["status"] == "done" and done["error"] is None
    assert done["result"] == cli_json("solve", "benhabib1987")
    # a long one, cancelled while it runs, its progress shown: its worker process stops
    slow = client.post("/v1/jobs", json=bundled(client), params={"samples": 20_000_000}).json()
    running = wait_for(client, slow["id"], until=lambda j: j["worker_pid"] and j["progress"]
                       and j["progress"]["done"] > 0)
    assert running["status"] == "running"
    assert running["progress"]["stage"] == "solving rays"
    assert running["progress"]["total"] == 20_000_000
    pid = running["worker_pid"]
    assert alive(pid)
    cancelled = client.delete(f"/v1/jobs/{slow['id']}")
    start = time.monotonic()
    assert cancelled.status_code == 200 and cancelled.json()["status"] == "cancelled"
    while alive(pid) and time.monotonic() < start + 10:
        time.sleep(0.02)
    assert not alive(pid)
    print(f"\nworker stopped {time.monotonic() - start:.2f} s after the cancel was written")
    assert time.monotonic() - start < 3  # a runner tick (0.25 s) and a kill, under load
    assert client.get(f"/v1/jobs/{slow['id']}").json()["status"] == "cancelled"
    counts = client.get("/healthz").json()["jobs"]
    assert counts["cancelled"] >= 1 and counts["done"] >= 1
    assert client.get("/v1/jobs/nonesuch").status_code == 404
    # a new worker takes the stopped one's place
    assert client.post("/v1/analyze", json=bundled(client)).status_code == 200
    # a finished job deleted: dropped, and its id says so
    assert client.delete(f"/v1/jobs/{job['id']}").json()["status"] == "done"
    gone = client.get(f"/v1/jobs/{job['id']}")
    assert gone.status_code == 404 and "was deleted" in gone.json()["message"]
    assert "kept" not in gone.json()["message"]


def test_a_jobs_options_are_checked_before_its_202(server):
    """What its worker would refuse, refused at once: a certification of a streamed
    workspace, or under statistical semantics (which has none)."""
    client, _, _ = server
    for params, field, words in [
            ({"certify": "true", "samples": 1_000_000}, "certify", "at most 200,000"),
            ({"certify": "true", "semantics": "statistical"}, "certify", "statistical")]:
        response = client.post("/v1/jobs", params={"problem": "planar2r", **params})
        body = response.json()
        assert response.status_code == 422, body
        assert body["message"].startswith(f"{field}:") and words in body["message"]
        assert body["detail"][0]["loc"] == ["query", field]


def test_a_certified_solve_job_shows_its_rounds(server):
    """A certification's progress: its rounds, envelope by envelope (the job's last report
    stays once it is done)."""
    client, _, _ = server
    job = client.post("/v1/jobs", params={"problem": "planar2r", "certify": "true"})
    assert job.status_code == 202, job.text
    seen = []

    def record(j):
        if j["progress"]:
            seen.append(j["progress"]["stage"])
        return j["status"] not in ACTIVE

    done = wait_for(client, job.json()["id"], until=record, seconds=180)
    assert done["status"] == "done", done["error"]
    assert done["result"]["results"][0]["certification"]["rounds"] >= 1
    rounds = [stage for stage in seen if stage.startswith("certification round")]
    assert rounds and done["progress"]["stage"].startswith("certification round")
    assert done["progress"]["done"] == done["progress"]["total"] == \
        len(done["result"]["results"][0]["certification"]["certified_worst_in_box"])


STUDY = {"title": "tool length", "problem": "benhabib1987",
         "set": {"allocation.ratios": [1], "workspace.samples": 120},
         "axes": [{"path": "robot.tool.xyz[2]", "values": ["0.05 m", "0.2 m"]},
                  {"path": "allocation.semantics", "values": ["worst-case", "paper"]}]}


def test_a_study_runs_as_a_job_and_its_rows_are_each_points_solve(server):
    """A study job (JSON, then TOML): polled to done, its progress counting points, every
    row's tolerances and cost those of the point's problem solved through the Python API."""
    from toldesign.model.loader import problem_from_dict
    from toldesign.model.study import build_study

    client, _, _ = server
    inline = dict(STUDY, problem=edited(client, lambda d: None))
    for body, kwargs in ((STUDY, {"json": STUDY}), (inline, {"json": inline}),
                         (STUDY, {"content": _toml(STUDY).encode(),
                                  "headers": {"content-type": "application/toml"}})):
        response = client.post("/v1/jobs", params={"command": "study"}, **kwargs)
        assert response.status_code == 202, response.text
        job = response.json()
        assert job["command"] == "study" and job["options"]["points"] == 4
        seen, deadline = [], time.monotonic() + 120
        while (done := client.get(f"/v1/jobs/{job['id']}").json())["status"] in ACTIVE:
            seen.append(done["progress"])
            assert time.monotonic() < deadline
            time.sleep(0.02)
        assert done["status"] == "done", done["error"]
        counts = [p["done"] for p in seen if p is not None]
        # points, in order (4 of 4 may show while the worker still returns its answer)
        assert counts == sorted(counts) and set(counts) <= {0, 1, 2, 3, 4}
        assert all(p["total"] == 4 and p["stage"] == "points" for p in seen if p)
        assert done["progress"] == {"stage": "points", "done": 4, "total": 4}  # the worker's
        result = done["result"]
        assert result["points"] == 4 and result["failed"] == 0
        assert result["swept"] == ["robot.tool.xyz[2]", "allocation.semantics"]
        points = build_study(body).points
        assert len(result["rows"]) == 4
        for point, row in zip(points, result["rows"], strict=True):
            expected = problem_from_dict(point.problem).solve().to_dict()["results"][0]
            assert row["status"] == "ok" and row["hash"] == point.hash
            assert row["robot.tool.xyz[2]"] == point.si["robot.tool.xyz[2]"]
            assert {k[2:]: v for k, v in row.items() if k.startswith("t.")} == \
                pytest.approx(expected["tolerances"], rel=1e-9)
            assert row["utilisation"] == pytest.approx(expected["utilisation"], rel=1e-9)
        # the tool point further out: a tighter revolute tolerance (the lever arm)
        assert result["rows"][2]["t.q4"] < result["rows"][0]["t.q4"]


def test_a_cancelled_study_keeps_its_finished_points(server):
    """Cancelled after its first point (of four of about 1.3 s each): GET shows the rows of
    the points finished, and goes on showing them."""
    client, _, _ = server
    study = {"problem": "benhabib1987", "set": {"allocation.ratios": [1],
                                                "workspace.samples": 100_000},
             "axes": [{"path": "workspace.seed", "values": [1, 2, 3, 4]}]}
    job = client.post("/v1/jobs", params={"command": "study"}, json=study).json()
    partial = wait_for(client, job["id"], until=lambda j: j["result"] is not None,
                       seconds=120)
    assert partial["status"] == "running" and partial["result"]["points"] == 4
    cancelled = client.delete(f"/v1/jobs/{job['id']}").json()
    assert cancelled["status"] == "cancelled"
    time.sleep(0.5)
    kept = client.get(f"/v1/jobs/{job['id']}").json()
    rows = kept["result"]["rows"]
    assert kept["status"] == "cancelled" and 1 <= len(rows) < 4
    assert rows[:len(partial["result"]["rows"])] == partial["result"]["rows"]
    assert [r["workspace.seed"] for r in rows] == [1, 2, 3, 4][:len(rows)]
    assert all(r["status"] == "ok" for r in rows)


def test_a_study_renaming_a_joint_is_answered_at_once(server):
    """An axis that renames the joint it names (the validated problem has no `q2` left):
    answered, not left hanging, its inputs as given."""
    client, _, _ = server
    study = {"problem": "planar2r", "axes": [{"path": "robot.joints[q2].name",
                                              "values": ["zz", "yy"]}]}
    response = client.post("/v1/jobs", json=study, params={"command": "study"}, timeout=30)
    assert response.status_code == 202, response.text  # each point is valid as a file
    done = wait_for(client, response.json()["id"], ("done", "failed"), seconds=60)
    rows = done["result"]["rows"]  # its ETS still names q2: each point fails, recorded
    assert [r["robot.joints[q2].name"] for r in rows] == ["zz", "yy"]
    assert all(r["status"] == "error" and "'q2'" in r["error"] for r in rows)


def _urdf_chain(joints: int) -> str:
    """A URDF of `joints` revolute joints in a chain, 0.1 m apart."""
    links = "".join(f'<link name="l{k}"/>' for k in range(joints + 1))
    chain = "".join(f'<joint name="q{k + 1}" type="revolute"><parent link="l{k}"/>'
                    f'<child link="l{k + 1}"/><origin xyz="0.1 0 0"/><axis xyz="0 0 1"/>'
                    f'<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
                    for k in range(joints))
    return f'<robot name="chain">{links}{chain}</robot>'


def test_a_study_of_a_urdf_robot_over_the_joint_cap_fails(server):
    """A URDF's joints are known once it is read (on the worker): a study of a 9-joint URDF
    chain, over --max-joints 8, fails with the cap named, as a solve of it is refused."""
    client, _, _ = server
    problem = {"robot": {"urdf_text": _urdf_chain(9), "base_link": "l0", "tip_link": "l9"},
               "workspace": {"samples": 20},
               "envelopes": [{"type": "sphere", "radius": "1 mm"}]}
    solve = client.post("/v1/solve", json=problem)
    assert solve.status_code == 422 and "more than 8" in solve.json()["message"], solve.text
    study = {"problem": problem, "axes": [{"path": "envelopes[0].radius",
                                           "values": ["1 mm", "2 mm"]}]}
    response = client.post("/v1/jobs", json=study, params={"command": "study"})
    assert response.status_code == 202, response.text
    failed = wait_for(client, response.json()["id"], ("done", "failed"), seconds=60)
    assert failed["status"] == "failed" and failed["result"] is None
    assert "point 0: robot.joints" in failed["error"]["message"]
    assert "more than 8, this service's cap" in failed["error"]["message"]


def test_a_study_holding_too_many_bytes_of_problems_is_refused_before_it_is_built():
    """points x body size over 64 bodies' worth: refused naming the axes, before any point
    is copied (in process: the check needs no worker)."""
    from toldesign.app.service.bodies import study as checked
    from toldesign.app.service.errors import ServiceError
    from toldesign.app.service.settings import Settings
    from toldesign.app.service.store import ANONYMOUS

    settings = Settings(max_body_bytes=10_000, max_study_points=1000)
    study = {"problem": "planar2r", "axes": [{"path": "envelopes[0].radius", "start": 1,
                                              "stop": 2, "num": 100, "unit": "mm"}]}
    with pytest.raises(ServiceError) as refused:
        checked(study, 8_000, settings, ANONYMOUS)  # 100 x 8 kB > 64 x 10 kB
    assert refused.value.status == 422 and "axes" in refused.value.message
    assert "64 bodies' worth" in refused.value.message
    assert len(checked(study, 6_000, settings, ANONYMOUS).points) == 100  # 600 <= 640 kB


def _toml(study: dict) -> str:
    axes = "".join(f'[[axes]]\npath = "{a["path"]}"\nvalues = {json.dumps(a["values"])}\n'
                   for a in study["axes"])
    return (f'title = "{study["title"]}"\nproblem = "{study["problem"]}"\n[set]\n'
            + "".join(f'"{k}" = {json.dumps(v)}\n' for k, v in study["set"].items()) + axes)


@pytest.mark.parametrize("change, query, status, field, message", [
    (lambda s: s.update(problem="../problems/planar2r.toml"), {}, 422, "problem",
     "names no file"),
    (lambda s: s["set"].update({"robot.urdf": "/etc/hostname"}), {}, 422, "robot.urdf",
     "can name no file"),
    (lambda s: s["set"].update({"extends": "/etc/hostname"}), {}, 422, "extends",
     "can name no file"),
    (lambda s: s["axes"][0].update(values=[f"{k} m" for k in range(1, 5)]), {}, 422, "axes",
     "make 8 points, more than 6, this service's cap (--max-study-points"),
    (lambda s: s["set"].update({"workspace.samples": 30_000_000}), {}, 422,
     "workspace.samples", "point 0: workspace.samples: 30,000,000 samples is more than"),
    (lambda s: s["axes"][1].update(path="allocation.nonesuch"), {}, 422, "allocation",
     "nonesuch"),
    (lambda s: None, {"certify": "true"}, 422, "certify", "a study says its own options"),
    (lambda s: None, {"name": "mine"}, 422, "name", "a study says its own options"),
])
def test_bad_study_jobs_name_the_field(server, change, query, status, field, message):
    client, _, _ = server
    study = copy.deepcopy(STUDY)
    change(study)
    response = client.post("/v1/jobs", json=study, params={"command": "study", **query})
    assert response.status_code == status, response.text
    body = response.json()
    assert message in body["message"] and field in body["message"], body


def test_unknown_query_parameters_are_named(server):
    """A misspelt option is refused, not ignored (certfy=true answered an uncertified
    solve): 422 naming each unknown parameter, on every route."""
    client, _, _ = server
    response = client.post("/v1/solve", params={"problem": "planar2r", "certfy": "true"})
    body = response.json()
    assert response.status_code == 422 and body["message"].startswith("certfy: unknown")
    assert "certify" in body["message"]  # what the route does take
    assert body["detail"] == [{"loc": ["query", "certfy"], "msg": "unknown query parameter",
                               "type": "input"}]
    response = client.get("/healthz", params={"verbose": 1, "x": 2})
    assert response.status_code == 422
    assert [d["loc"] for d in response.json()["detail"]] == [["query", "verbose"],
                                                             ["query", "x"]]
    assert client.get("/v1/jobs/nonesuch", params={"wait": 1}).status_code == 422


def test_a_bundled_problem_is_named_instead_of_sent(server):
    client, _, _ = server
    response = client.post("/v1/solve", params={"problem": "benhabib1987"})
    assert response.status_code == 200, response.text
    assert response.json() == cli_json("solve", "benhabib1987")  # named as the CLI names it
    for kwargs, field, words in [
            ({"params": {"problem": "nonesuch"}}, "problem", "no bundled problem"),
            ({"params": {"problem": "planar2r"}, "json": bundled(client, "planar2r")},
             "problem", "not both"),
            ({}, "", "the body is empty")]:
        response = client.post("/v1/analyze", **kwargs)
        body = response.json()
        assert response.status_code == 422 and words in body["message"], body
        assert body["detail"][0]["loc"] == (["query", field] if field else ["body"])


def test_a_method_not_allowed_is_an_error_response(server):
    client, _, _ = server
    response = client.put("/v1/solve")
    body = response.json()
    assert response.status_code == 405 and response.headers["allow"] == "POST"
    assert body == {"error": "method-not-allowed", "message": "PUT is not allowed on "
                    "/v1/solve", "detail": [], "id": None}


def test_a_study_points_field_is_located_at_its_point(server):
    client, _, _ = server
    study = copy.deepcopy(STUDY)
    study["axes"][0] = {"path": "robot.urdf", "values": ["/etc/hostname", "/etc/passwd"]}
    response = client.post("/v1/jobs", json=study, params={"command": "study"})
    body = response.json()
    assert response.status_code == 422 and body["message"].startswith("point 0 (robot.urdf")
    assert body["detail"][0]["loc"] == ["body", "points", 0, "robot", "urdf"]


def _raw(client, head: bytes, body: bytes) -> socket.socket:
    """A connection that sends `head` (a request line and headers) and `body`, and no more."""
    sock = socket.create_connection((client.base_url.host, client.base_url.port), timeout=30)
    sock.sendall(head + b"\r\n\r\n" + body)
    return sock


@pytest.mark.slow
def test_a_half_sent_body_is_answered_408_and_its_connection_closed(server):
    """Content-Length 1000, 3 bytes sent: after --body-seconds (2 s here) a 408 in the
    ErrorResponse shape, and the connection closed (it was held open past 75 s)."""
    client, _, _ = server
    start = time.monotonic()
    sock = _raw(client, b"POST /v1/solve HTTP/1.1\r\nHost: x\r\nContent-Type: "
                        b"application/json\r\nContent-Length: 1000", b"{\"a")
    received = b""
    while chunk := sock.recv(65536):
        received += chunk
    sock.close()
    elapsed = time.monotonic() - start
    head, _, body = received.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 408"), received
    assert json.loads(body)["error"] == "body-timeout" and "--body-seconds" in body.decode()
    assert 1.9 < elapsed < 15, elapsed  # 2 s, then closed (recv saw the end)


def test_a_client_gone_mid_body_is_logged_as_such(server):
    client, _, log = server
    sock = _raw(client, b"POST /v1/analyze HTTP/1.1\r\nHost: x\r\nContent-Length: 1000",
                b"{\"robot\"")
    sock.close()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        lines = [json.loads(line) for line in log.read_text().splitlines()
                 if line.startswith("{")]
        gone = [r for r in lines if r.get("event") == "client-disconnected"]
        if gone:
            break
        time.sleep(0.1)
    assert gone and gone[-1]["status"] == 499 and gone[-1]["path"] == "/v1/analyze"
    assert not [r for r in lines if r.get("event") == "internal-error"]
    assert "Traceback" not in log.read_text()


def _workers(server_pid: int) -> list[int]:
    """The pool's worker processes (spawned: `spawn_main` on their command line, and not
    multiprocessing's resource tracker)."""
    found = []
    for pid in descendants(server_pid):
        try:
            line = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        if b"spawn_main" in line:
            found.append(pid)
    return found


@pytest.mark.slow
def test_a_killed_idle_worker_is_replaced_and_healthz_says_so(server):
    """kill -9 of an idle worker (the kernel's OOM killer): every request still answered
    (it was a 500, "Unexpected error within the Pool", until a restart), /healthz shows
    the worker gone then replaced, and /metrics counts the restart."""
    client, process, _ = server
    before = client.get("/healthz").json()["pool"]
    assert before["busy"] == 0
    victims = _workers(process.pid)
    assert len(victims) == 2
    os.kill(victims[0], signal.SIGKILL)
    for _ in range(5):
        response = client.post("/v1/analyze", params={"problem": "planar2r",
                                                      "t": ["q1=1mrad"]})
        assert response.status_code == 200, response.text
    deadline = time.monotonic() + 60
    while (pool := client.get("/healthz").json()["pool"])["alive"] < 2:
        assert time.monotonic() < deadline, pool
        time.sleep(0.1)
    assert pool["restarts"] == before["restarts"] + 1
    assert victims[0] not in _workers(process.pid) and len(_workers(process.pid)) == 2
    metrics = client.get("/metrics").text
    assert 'toldesign_worker_restarts_total{reason="died"} 1.0' in metrics


def test_metrics_count_requests_by_route_and_show_the_queue(server):
    client, _, _ = server
    client.get("/v1/problems/planar2r")
    client.get("/v1/problems/nonesuch")
    metrics = client.get("/metrics")
    assert metrics.status_code == 200
    assert metrics.headers["content-type"].startswith("text/plain")
    text = metrics.text
    for line in ('toldesign_http_requests_total{method="GET",route="/v1/problems/{name}",'
                 'status="200"}',
                 'toldesign_http_requests_total{method="GET",route="/v1/problems/{name}",'
                 'status="404"}',
                 'toldesign_queue_depth{what="tasks"}', 'toldesign_queue_depth{what="jobs"}',
                 'toldesign_jobs{status="done"}', 'toldesign_workers{state="alive"} 2.0',
                 'toldesign_http_request_duration_seconds_bucket{le="0.005",method="GET",'
                 'route="/v1/problems/{name}"}'):
        assert line in text, line


def test_every_request_is_one_json_log_line(server):
    client, _, log = server
    client.get("/healthz")
    first, *lines = [line for line in log.read_text().splitlines() if line.strip()]
    assert first.startswith("toldesign: serving on http://127.0.0.1:")  # the start-up line
    records = [json.loads(line) for line in lines]  # every other line is JSON
    requests = [r for r in records if "request" in r]
    assert requests and all({"method", "path", "status", "ms", "key"} <= set(r)
                            for r in requests)
    assert "Traceback" not in log.read_text()


def test_an_internal_error_is_a_500_naming_a_logged_id(caplog):
    """In process: the service's app (no workers started), with a route that raises."""
    from toldesign.app.service import create_app

    app = create_app()

    @app.get("/broken")
    def broken():
        raise RuntimeError("a bug")

    transport = httpx.ASGITransport(app=app)

    async def call():
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as c:
            return await c.get("/broken")

    import asyncio

    with caplog.at_level("INFO", logger="toldesign.service"):
        response = asyncio.run(call())
    body = response.json()
    assert response.status_code == 500 and body["error"] == "internal" and body["id"]
    assert body["id"] in body["message"] and "Traceback" not in response.text
    logged = [json.loads(r.getMessage()) for r in caplog.records]
    assert any(r.get("event") == "internal-error" and r["id"] == body["id"] for r in logged)


def test_a_bundled_problem_is_its_files_tables():
    """Self-contained: a file without extends is its tables; the shipped URDF's problem
    carries the XML of its file, inline."""
    from toldesign.model.loader import self_contained

    path = bundled_problems()["benhabib1987"]
    assert self_contained(path) == tomllib.loads(path.read_text())
    urdf = self_contained(bundled_problems()["ur5-urdf"])["robot"]
    assert "urdf" not in urdf and urdf["urdf_text"].lstrip().startswith("<")


def test_a_worker_keeps_built_robots_by_their_spec():
    """The loader's `robots` mapping: the same [robot] table (and contributors) gives the
    same Robot, its kernels built once; another tool, or a contributor more, a new one."""
    from toldesign.model.bundled import resolve
    from toldesign.model.loader import problem_from_dict, read_problem_file

    data = read_problem_file(resolve("puma560"))
    kept = {}
    first = problem_from_dict(data, robots=kept).robot
    assert problem_from_dict(json.loads(json.dumps(data)), robots=kept).robot is first
    moved = json.loads(json.dumps(data))
    moved["robot"]["tool"]["xyz"] = [0.0, 0.0, 0.2]
    assert problem_from_dict(moved, robots=kept).robot is not first
    more = dict(data, tolerances={"geometric": [{"joint": "q2", "parameter": "a"}]})
    assert problem_from_dict(more, robots=kept).robot.dof == 7 and len(kept) == 3
