"""Load on the HTTP service: requests/s and p50/p99 latency of /v1/analyze and /v1/solve on
benhabib1987 at 1, 4 and 16 concurrent clients.

Starts `toldesign serve` on a free loopback port with its own SQLite store (a temporary
file, or --store URL), warms the workers, then for each endpoint and concurrency sends at
most --requests requests, stopping early after --seconds; the server and its workers are
stopped at the end. `--url` uses a running server instead (loopback only); `--compare URL`
(repeatable, loopback only) measures other running servers too, each row of each target one
after the other, so that the figures are side by side on a shared machine.

    python scripts/load.py [--requests 400] [--seconds 15] [--workers N] [--store URL]
                           [--compare URL ...] [--json]
"""

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from urllib.parse import urlparse

import httpx

LOOPBACK = {"127.0.0.1", "localhost", "::1"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(workers: int | None, store: str) -> tuple[subprocess.Popen, str]:
    port = free_port()
    args = [sys.executable, "-m", "toldesign", "serve", "--port", str(port), "--store", store]
    if workers:
        args += ["--workers", str(workers)]
    process = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    for _ in range(1200):
        try:
            health = httpx.get(url + "/healthz")
            pool = health.json().get("pool", {})
            if health.status_code == 200 and pool.get("alive") == pool.get("workers"):
                return process, url  # every worker up
        except (httpx.TransportError, ValueError):
            pass
        time.sleep(0.1)
    process.kill()
    raise SystemExit("the server did not start")


def run(url: str, path: str, params: dict, body: dict, clients: int, count: int,
        seconds: float) -> dict:
    latencies: list[float] = []
    failures = [0]
    lock = threading.Lock()
    sent = [0]
    deadline = time.monotonic() + seconds

    def client():
        with httpx.Client(base_url=url, timeout=120) as http:
            while time.monotonic() < deadline:
                with lock:
                    if sent[0] >= count:
                        return
                    sent[0] += 1
                t0 = time.perf_counter()
                response = http.post(path, json=body, params=params)
                elapsed = time.perf_counter() - t0
                with lock:
                    latencies.append(elapsed)
                    failures[0] += response.status_code != 200

    start = time.perf_counter()
    threads = [threading.Thread(target=client) for _ in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - start
    latencies.sort()
    p99 = latencies[min(len(latencies) - 1, int(0.99 * len(latencies)))]
    return {"endpoint": path, "clients": clients, "requests": len(latencies),
            "failed": failures[0], "seconds": round(wall, 2),
            "requests_per_s": round(len(latencies) / wall, 1),
            "p50_ms": round(1e3 * statistics.median(latencies), 1),
            "p99_ms": round(1e3 * p99, 1)}


def loopback(url: str) -> str:
    if urlparse(url).hostname not in LOOPBACK:
        raise SystemExit("load.py runs against loopback only")
    return url.rstrip("/")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", help="a running service (loopback only)")
    parser.add_argument("--compare", action="append", default=[], metavar="URL",
                        help="another running service measured beside it (loopback only)")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--store", default=None,
                        help="the started server's store (default: a temporary SQLite file)")
    parser.add_argument("--requests", type=int, default=400, help="per endpoint and level")
    parser.add_argument("--seconds", type=float, default=15.0, help="per endpoint and level")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    process, folder = None, tempfile.TemporaryDirectory(prefix="toldesign-load-")
    if args.url:
        url = loopback(args.url)
    else:
        store = args.store or f"sqlite:///{Path(folder.name) / 'store.sqlite3'}"
        process, url = start(args.workers, store)
    targets = [url] + [loopback(u) for u in args.compare]
    try:
        body = httpx.get(url + "/v1/problems/benhabib1987").json()
        workers = {}
        for target in targets:
            health = httpx.get(target + "/healthz").json()
            workers[target] = health["workers"]
            for _ in range(2 * health["workers"]):  # every worker built the robot once
                httpx.post(target + "/v1/solve", json=body, timeout=120)
        rows = []
        for path, params in (("/v1/analyze", {"t": ["q1=0.5mm", "q4=20arcsec"]}),
                             ("/v1/solve", {})):
            for clients in (1, 4, 16):
                for target in targets:  # side by side: one target after the other
                    row = run(target, path, params, body, clients, args.requests,
                              args.seconds)
                    rows.append({"target": target, **row})
        result = {"workers": workers, "cores": os.cpu_count(),
                  "load": os.getloadavg(), "rows": rows}
        if args.json:
            print(json.dumps(result, indent=2))
            return
        print(f"workers {workers}, {os.cpu_count()} cores (client and server on one "
              f"machine), load average at the end {os.getloadavg()[0]:.1f}")
        print(f"{'target':26} {'endpoint':12} {'clients':>7} {'requests':>8} {'failed':>6} "
              f"{'req/s':>7} {'p50 ms':>7} {'p99 ms':>7}")
        for r in rows:
            print(f"{r['target']:26} {r['endpoint']:12} {r['clients']:>7} {r['requests']:>8} "
                  f"{r['failed']:>6} {r['requests_per_s']:>7} {r['p50_ms']:>7} "
                  f"{r['p99_ms']:>7}")
    finally:
        if process is not None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
        folder.cleanup()


if __name__ == "__main__":
    main()
