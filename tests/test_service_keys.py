"""API keys and quotas, the open routes, and the start-up's refusals.

A server started with --require-keys (on loopback: it is what binding beyond loopback
implies, without exposing a test server to the network; the decision is `keys.loopback`,
tested here on the addresses that matter): without a valid key every /v1 route answers
401, a job is its key's (404 through another), quotas answer 429, the log names keys and
never shows them. /healthz, /metrics, /docs, /redoc and /openapi.json stay open; /docs in
headless Chromium, every request to another host aborted, lists every operation. A bad
start (a port in use, a host that does not resolve, a NaN age, beyond loopback with no key)
is one line and exit code 2."""

import hashlib
import json
import os
import socket
import sqlite3
import subprocess
import sys
from pathlib import Path
from urllib.parse import urlparse

import pytest

pytest.importorskip("fastapi")
pytest.importorskip("sqlalchemy")

from click.testing import CliRunner  # noqa: E402
from helpers import free_port, running_server  # noqa: E402

from toldesign.app.cli import cli  # noqa: E402

# each file starts a server of its own (and its worker processes): slow, as a whole
pytestmark = pytest.mark.slow

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
OPEN = ("/healthz", "/metrics", "/docs", "/redoc", "/openapi.json")


def keys(store: str, *args) -> str:
    result = CliRunner().invoke(cli, ["keys", *args, "--store", store])
    assert result.exit_code == 0, result.output
    return result.stdout.strip()


@pytest.fixture(scope="module")
def keyed(tmp_path_factory):
    folder = tmp_path_factory.mktemp("keys")
    store = f"sqlite:///{folder / 'store.sqlite3'}"
    made = {"alice": keys(store, "add", "alice", "--max-samples", "1000"),
            "bob": keys(store, "add", "bob"),
            "carol": keys(store, "add", "carol", "--max-jobs", "1")}
    log = folder / "server.log"
    with running_server(log, {"--max-samples": 20_000_000}, args=["--require-keys"],
                        store=store) as (client, process):
        yield client, made, log, store


def bearer(key: str) -> dict:
    return {"Authorization": f"Bearer {key}"}


def test_a_key_is_shown_once_and_only_its_hash_kept(keyed):
    _, made, _, store = keyed
    for key in made.values():
        assert key.startswith("tdk_") and len(key) > 40 and "\n" not in key
    path = Path(urlparse(store).path)
    data = b"".join(p.read_bytes() for p in path.parent.glob(path.name + "*"))  # and -wal
    with sqlite3.connect(path) as db:
        kept = {digest for (digest,) in db.execute("SELECT digest FROM keys")}
    for key in made.values():
        assert key.encode() not in data  # not in the store's files ...
        assert hashlib.sha256(key.encode()).hexdigest() in kept  # ... its hash is
    listed = json.loads(CliRunner().invoke(cli, ["keys", "list", "--json", "--store",
                                                 store]).stdout)["keys"]
    assert [(k["name"], k["max_jobs"], k["max_samples"]) for k in listed] == [
        ("alice", None, 1000), ("bob", None, None), ("carol", 1, None)]
    again = CliRunner().invoke(cli, ["keys", "add", "bob", "--store", store])
    assert again.exit_code == 2 and "a key named 'bob' exists" in again.stderr


def test_without_a_valid_key_every_v1_route_answers_401(keyed):
    client, _, _, _ = keyed
    paths = client.get("/openapi.json").json()["paths"]
    routes = [(method, path.replace("{job_id}", "x").replace("{name}", "planar2r"))
              for path, operations in paths.items() if path.startswith("/v1/")
              for method in operations]
    assert len(routes) >= 12
    for headers in ({}, bearer("tdk_not-a-key"), {"Authorization": "Basic YTpi"}):
        for method, path in routes:
            response = client.request(method.upper(), path, headers=headers)
            body = response.json()
            assert response.status_code == 401, (method, path, response.text)
            assert body["error"] == "unauthorized" and set(body) == {"error", "message",
                                                                     "detail", "id"}
            assert response.headers["www-authenticate"] == "Bearer"
    for path in OPEN:
        assert client.get(path).status_code == 200, path
    assert client.get("/healthz").json()["keys"] == "required"


def test_a_job_is_its_keys_and_quotas_are_429(keyed):
    client, made, log, _ = keyed
    alice, bob, carol = (bearer(made[k]) for k in ("alice", "bob", "carol"))
    job = client.post("/v1/jobs", params={"problem": "planar2r"}, headers=alice)
    assert job.status_code == 202, job.text
    path = job.headers["location"]
    assert client.get(path, headers=alice).status_code == 200
    for method in ("GET", "DELETE"):
        other = client.request(method, path, headers=bob)
        assert other.status_code == 404 and other.json()["error"] == "not-found"
    assert client.get(path, headers=alice).json()["status"] != "cancelled"
    # alice's samples quota: 1,000
    over = client.post("/v1/analyze", params={"problem": "planar2r", "samples": 5000},
                       headers=alice)
    assert over.status_code == 429 and over.json()["error"] == "quota", over.text
    assert over.json()["message"].startswith("samples: 5,000 samples is more than 1,000, "
                                             "the quota of key 'alice'")
    assert client.post("/v1/analyze", params={"problem": "planar2r", "samples": 5000},
                       headers=bob).status_code == 200
    cells = client.post("/v1/map", params={"problem": "planar2r", "x": "q1", "y": "q2",
                                           "grid": 9}, headers=alice)  # 9 x 9 x 16 draws
    assert cells.status_code == 429 and "1,296 configurations" in cells.json()["message"]
    # carol's jobs quota: one queued or running at a time
    slow = client.post("/v1/jobs", params={"problem": "benhabib1987", "samples": 20_000_000},
                       headers=carol)
    assert slow.status_code == 202
    second = client.post("/v1/jobs", params={"problem": "planar2r"}, headers=carol)
    assert second.status_code == 429 and second.json()["error"] == "quota"
    assert "1 jobs queued or running" in second.json()["message"]
    assert client.delete(slow.headers["location"], headers=carol).status_code == 200
    assert client.post("/v1/jobs", params={"problem": "planar2r"},
                       headers=carol).status_code == 202
    # the log names the keys, and never shows one
    text = log.read_text()
    records = [json.loads(line) for line in text.splitlines() if line.startswith("{")]
    assert {"alice", "bob", "carol"} <= {r.get("key") for r in records}
    assert not any(key in text for key in made.values())


def test_the_docs_list_every_operation_with_nothing_from_another_host(keyed):
    """/docs (Swagger UI) and /redoc in headless Chromium, every request to a host but
    the server's aborted (Playwright's offline mode would block loopback too): both render
    every operation, from the package's own assets."""
    if not CHROMIUM.exists():
        pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium; .ci/run does)")
    sync_api = pytest.importorskip("playwright.sync_api")
    client, _, _, _ = keyed
    paths = client.get("/openapi.json").json()["paths"]
    operations = sum(len(ops) for ops in paths.values())
    base = str(client.base_url)
    aborted, problems = [], []
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page()

            def route(r):
                if r.request.url.startswith(base):
                    r.continue_()
                else:
                    aborted.append(r.request.url)
                    r.abort()

            page.route("**/*", route)
            page.on("pageerror", lambda e: problems.append(str(e)))
            for path in ("/docs", "/redoc"):
                policy = client.get(path).headers["content-security-policy"]
                assert "default-src 'self'" in policy and "img-src 'self' data:" in policy
            page.goto(f"{base}/docs", wait_until="load")
            page.wait_for_selector(".opblock", timeout=30_000)
            swagger = page.locator(".opblock").count()
            page.goto(f"{base}/redoc", wait_until="load")
            page.wait_for_selector("[data-section-id^='operation/']", timeout=30_000)
            redoc = len(set(page.eval_on_selector_all(  # the menu's and the body's
                "[data-section-id^='operation/']",
                "nodes => nodes.map(n => n.getAttribute('data-section-id'))")))
        finally:
            browser.close()
    assert aborted == [] and problems == []
    assert swagger == operations and redoc == operations, (swagger, redoc, operations)


# --- the start-up's refusals ----------------------------------------------------------------

def test_only_loopback_may_go_without_keys():
    from toldesign.app.service.keys import loopback

    for host in ("127.0.0.1", "localhost", "127.0.0.2", "::1"):
        assert loopback(host), host
    for host in ("0.0.0.0", "::", "192.0.2.1", "2001:db8::1"):
        assert not loopback(host), host


def serve(*args, store: str) -> subprocess.Popen:
    """`toldesign serve ARGS` started (the cases below run at once)."""
    return subprocess.Popen([sys.executable, "-m", "toldesign", "serve", "--store", store,
                             *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, "TOLDESIGN_SERVICE_WORKERS": "1"})


def test_a_bad_start_is_one_line_and_exit_2(tmp_path):
    """Each refused before the server starts (nothing listens, no worker starts): the
    flag named, in one line."""
    store = f"sqlite:///{tmp_path / 'store.sqlite3'}"
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        cases = [
            (serve("--port", str(port), store=store),
             f"toldesign: error: --port: cannot listen on 127.0.0.1:{port} (Address "
             "already in use)"),
            (serve("--host", "nonexistent.invalid", "--port", str(free_port()), store=store),
             "toldesign: error: --host: cannot resolve 'nonexistent.invalid'"),
            (serve("--job-age-seconds", "nan", store=store),
             "toldesign: error: Invalid value for '--job-age-seconds': 'nan' is not a "
             "finite number above 0"),
            (serve("--host", "0.0.0.0", "--port", str(free_port()), store=store),
             "toldesign: error: --host: --host 0.0.0.0 is beyond loopback: every /v1 "
             "request needs an API key, and the store has none"),
            (serve("--store", "sqlite://", store=store),
             "toldesign: error: --store: a store in memory keeps nothing")]
        for process, line in cases:
            _, stderr = process.communicate(timeout=120)
            lines = stderr.strip().splitlines()
            assert process.returncode == 2 and len(lines) == 1, stderr
            assert lines[0].startswith(line), lines[0]


def test_keys_remove_closes_a_key(tmp_path):
    store = f"sqlite:///{tmp_path / 'store.sqlite3'}"
    key = keys(store, "add", "dave")
    from toldesign.app.service.store import Store

    kept = Store(store)
    assert kept.caller(key).name == "dave"
    keys(store, "remove", "dave")
    assert kept.caller(key) is None and not kept.has_keys()
    again = CliRunner().invoke(cli, ["keys", "remove", "dave", "--store", store])
    assert again.exit_code == 2 and "no active key named 'dave'" in again.stderr
    kept.close()
