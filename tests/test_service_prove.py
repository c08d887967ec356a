"""``POST /v1/prove``: a proof as a job of the real server (loopback, its own store): its
result is `toldesign prove --json` on the same input, its progress shows the boxes and both
bounds while it runs, it cancels as other jobs do, and what the prover would refuse is
refused before the 202, naming the field."""

import json
import time

import pytest

httpx = pytest.importorskip("httpx")
pytest.importorskip("fastapi")

from click.testing import CliRunner  # noqa: E402
from helpers import alive, poll_job, running_server  # noqa: E402

from toldesign.app.cli import cli  # noqa: E402
from toldesign.app.service.models import JobResponse  # noqa: E402
from toldesign.app.service.store import ACTIVE  # noqa: E402
from toldesign.model.responses import ProofResponse  # noqa: E402

# each file starts a server of its own (and its worker processes): slow, as a whole
pytestmark = pytest.mark.slow

LIMITS = {"--job-seconds": 30, "--max-jobs": 20}
TIMES = ("seconds",)  # wall times: the only keys two runs of one proof may differ in


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    log = tmp_path_factory.mktemp("service-prove") / "server.log"
    with running_server(log, LIMITS) as (client, _):
        yield client


def _without_times(proof: dict) -> dict:
    out = {k: v for k, v in proof.items() if k not in TIMES}
    out["envelopes"] = [{k: v for k, v in e.items() if k not in TIMES}
                        for e in proof["envelopes"]]
    return out


def test_a_proof_job_is_the_clis_prove_json(client):
    """planar2r at 0.5 mrad on both joints: the job's result is the CLI's --json but for
    wall times (the search is deterministic: it ends at its gap, far inside its budget), and
    the sphere's lower bound is the closed form |J dq| / R = (0.7 + 0.3) x 0.5 mrad x 1 m /
    1 mm = 0.5 (the arm stretched, both errors of one sign), within fk's rounding (1e-7:
    the second-order term of cos of 1 mrad)."""
    problem = client.get("/v1/problems/planar2r").json()
    args = ["-t", "q1=0.5mrad", "-t", "q2=0.5mrad", "--budget", "10", "--gap", "1e-3"]
    response = client.post("/v1/prove", json=problem, params={
        "t": ["q1=0.5mrad", "q2=0.5mrad"], "budget": 10, "gap": 1e-3, "name": "planar2r"})
    assert response.status_code == 202, response.text
    job = response.json()
    assert job["command"] == "prove" and response.headers["location"] == \
        f"/v1/jobs/{job['id']}"
    done = poll_job(client, job["id"], lambda j: j["status"] not in ACTIVE, 60)
    assert done["status"] == "done", done["error"]
    JobResponse.model_validate(done)  # as the OpenAPI document states it
    ProofResponse.model_validate(done["result"])
    run = CliRunner().invoke(cli, ["prove", "planar2r", *args, "--json"])
    assert run.exit_code == 0, run.output
    expected = json.loads(run.stdout)
    assert _without_times(done["result"]) == _without_times(expected)
    sphere = done["result"]["envelopes"][0]
    assert sphere["status"] == "proved"
    assert sphere["lower"] == pytest.approx(0.5, abs=1e-7)
    assert sphere["lower"] <= sphere["upper"] <= sphere["lower"] * (1 + 1e-3)
    assert done["progress"]["stage"] == "proving" and done["progress"]["boxes"] >= 1


def test_a_proof_shows_its_bounds_as_it_runs_and_cancels(client):
    """puma560-cost at a gap the budget cannot reach: the job's progress shows its boxes
    growing and both bounds (upper >= lower, each envelope's too); a cancel stops its
    worker within seconds, as any job's."""
    seen = []

    def record(job):
        progress = job["progress"]
        if job["status"] == "running" and progress and progress.get("boxes"):
            seen.append(progress)
        return len(seen) >= 2 and seen[-1]["boxes"] > seen[0]["boxes"]

    response = client.post("/v1/prove", params={
        "problem": "puma560-cost", "t": [f"q{j}=0.3mrad" for j in range(1, 7)],
        "budget": 25, "gap": 1e-9})
    assert response.status_code == 202, response.text
    job_id = response.json()["id"]
    running = poll_job(client, job_id, record, 60)
    progress = running["progress"]
    assert progress["stage"] == "proving" and 0 <= progress["done"] <= progress["total"] == 25
    assert len(progress["envelopes"]) >= 1
    for shown in progress["envelopes"]:
        assert shown["boxes"] >= 1 and shown["lower"] <= shown["upper"]
    assert progress["upper"] == max(e["upper"] for e in progress["envelopes"])
    assert progress["lower"] == max(e["lower"] for e in progress["envelopes"])
    assert progress["boxes"] == sum(e["boxes"] for e in progress["envelopes"])
    pid = running["worker_pid"]
    assert alive(pid)
    assert client.delete(f"/v1/jobs/{job_id}").json()["status"] == "cancelled"
    start = time.monotonic()
    while alive(pid) and time.monotonic() < start + 10:
        time.sleep(0.05)
    assert not alive(pid)
    assert client.get(f"/v1/jobs/{job_id}").json()["status"] == "cancelled"


@pytest.mark.parametrize("params, body, field, words", [
    ({"semantics": "paper"}, None, "semantics", "linearised"),
    ({"semantics": "abs-bound"}, None, "semantics", "linearised"),
    ({"semantics": "statistical"}, None, "semantics", "no worst case"),
    ({"budget": 31}, None, "budget", "--job-seconds"),
    ({"budget": "nan"}, None, "budget", ""),
    ({"budget": "inf"}, None, "budget", ""),
    ({"budget": 0}, None, "budget", ""),
    ({"budget": -5}, None, "budget", ""),
    ({"gap": 0}, None, "gap", ""),
    ({"t": ["q1"]}, None, "t", "JOINT=VALUE"),
    ({}, "task", "workspace", "task-space"),
])
def test_a_bad_proof_request_is_refused_naming_its_field(client, params, body, field, words):
    data = client.get("/v1/problems/planar2r").json()
    if body == "task":
        data = client.get("/v1/problems/ur5e-drilling").json()  # a cell, solved by IK
    response = client.post("/v1/prove", json=data, params={"t": ["q1=1mrad"], **params})
    answer = response.json()
    assert response.status_code == 422, answer
    assert answer["message"].startswith(f"{field}:") and words in answer["message"], answer
    assert answer["detail"][0]["loc"][1] == field


def test_a_proof_whose_joint_is_unknown_fails_naming_it(client):
    """A joint name only the built robot knows: the job fails with the input error."""
    job = client.post("/v1/prove", params={"problem": "planar2r", "t": ["q9=1mrad"],
                                           "budget": 5}).json()
    done = poll_job(client, job["id"], lambda j: j["status"] not in ACTIVE, 60)
    assert done["status"] == "failed"
    assert done["error"]["error"] == "input" and "q9" in done["error"]["message"]


def test_a_study_job_proves_its_answers(client):
    """A study sent to the service with [prove]: each row carries its proof's columns,
    bracketed as `toldesign study` brackets them (the sphere's closed form: test_study)."""
    study = {"problem": "planar2r", "prove": {"budget": 5, "gap": 1e-3},
             "axes": [{"path": "envelopes[0].radius", "values": ["1 mm"]}]}
    job = client.post("/v1/jobs", params={"command": "study"}, json=study)
    assert job.status_code == 202, job.text
    done = poll_job(client, job.json()["id"], lambda j: j["status"] not in ACTIVE, 120)
    assert done["status"] == "done", done["error"]
    assert done["result"]["options"]["prove"] == {"budget": 5.0, "gap": 1e-3}
    (row,) = done["result"]["rows"]
    t1, t2 = row["t.q1"], row["t.q2"]
    worst = max((0.4 * t1 + 0.3 * (t1 + t2)) / 1e-3, (t1 + t2) / 2e-3)
    assert worst * (1 - 1e-6) <= row["prove.upper"] <= worst * (1 + 1e-3 + 1e-6)
    assert row["prove.lower"] <= row["prove.upper"]
    assert row["prove.status"] in ("proved", "disproved", "open")
