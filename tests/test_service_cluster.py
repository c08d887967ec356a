"""`serve --scheduler`: the service's solves and jobs on an existing Dask cluster (a
2-worker LocalCluster, processes) answer what its own worker processes answer, to 1e-9
(rays take an exact root; the parts of a streamed pass are merged as one pass in order);
a streamed solve job spreads its passes over both workers and shows their progress; a
cancel reaches its running tasks through a Dask Event checked between chunks (Dask does
not stop a running task), and frees the cluster's workers within 10 s."""

import time

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")
pytest.importorskip("fastapi")

from helpers import poll_job, running_server  # noqa: E402

LIMITS = {"--max-samples": 20_000_000}


@pytest.fixture(scope="module")
def servers(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cluster")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as watcher, \
            running_server(folder / "cluster.log", LIMITS,
                           args=["--scheduler", cluster.scheduler_address],
                           store=f"sqlite:///{folder / 'cluster.sqlite3'}") as (on, _), \
            running_server(folder / "local.log", LIMITS,
                           store=f"sqlite:///{folder / 'local.sqlite3'}") as (here, _):
        yield on, here, watcher
    for log in ("cluster.log", "local.log"):  # a cancel on the cluster is no error
        text = (folder / log).read_text()
        assert "internal-error" not in text and "Traceback" not in text, text[-2000:]


def close(a, b, path="") -> None:
    """Equal JSON, numbers to 1e-9 relative (and 1e-15 absolute, for zeros)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), path
        for k in a:
            close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), path
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            close(x, y, f"{path}[{k}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-15), path
    else:
        assert a == b, path


@pytest.mark.slow
def test_the_cluster_answers_what_the_local_pool_answers(servers):
    on, here, _ = servers
    health = on.get("/healthz").json()
    assert health["pool"]["kind"] == "cluster" and health["workers"] == 2
    for command, params in [("solve", {"problem": "benhabib1987"}),
                            ("analyze", {"problem": "puma560", "t": ["q2=0.3mrad"]}),
                            ("solve", {"problem": "planar2r", "certify": "true"}),
                            ("validate", {"problem": "planar2r", "t": ["q1=1mrad"],
                                          "uniform": 5})]:
        a, b = (c.post(f"/v1/{command}", params=params) for c in (on, here))
        assert a.status_code == b.status_code == 200, (a.text, b.text)
        close(a.json(), b.json())
    # a streamed solve as a job: its passes spread over both workers, merged as one
    jobs = [c.post("/v1/jobs", params={"problem": "benhabib1987-fig10",
                                       "samples": 250_000}).json() for c in (on, here)]
    done = [poll_job(c, j["id"], lambda j: j["status"] not in ("queued", "running"))
            for c, j in zip((on, here), jobs, strict=True)]
    assert [d["status"] for d in done] == ["done", "done"], done
    for a, b in zip(*(d["result"]["results"] for d in done), strict=True):
        np.testing.assert_allclose(list(a["tolerances"].values()),
                                   list(b["tolerances"].values()), rtol=1e-9, atol=0)


@pytest.mark.slow
def test_a_cancel_frees_the_clusters_workers(servers):
    """A streamed solve of 20,000,000 samples spread over both workers, its summed progress
    shown; DELETE: within 10 s no worker of the cluster runs a task."""
    on, _, watcher = servers
    job = on.post("/v1/jobs", params={"problem": "benhabib1987", "samples": 20_000_000})
    assert job.status_code == 202, job.text
    running = poll_job(on, job.json()["id"], lambda j: j["progress"] is not None
                   and j["progress"]["done"] > 0, 120)
    assert running["progress"]["total"] == 20_000_000
    assert running["progress"]["stage"] in ("solving rays", "screening")
    assert sum(bool(keys) for keys in watcher.processing().values()) == 2  # both busy
    assert on.delete(f"/v1/jobs/{job.json()['id']}").json()["status"] == "cancelled"
    start = time.monotonic()
    while any(watcher.processing().values()):
        assert time.monotonic() - start < 10, watcher.processing()
        time.sleep(0.1)
    print(f"\nthe cluster's workers were free {time.monotonic() - start:.1f} s after the "
          "cancel")
    # and the cluster takes work again
    assert on.post("/v1/solve", params={"problem": "planar2r"}).status_code == 200
