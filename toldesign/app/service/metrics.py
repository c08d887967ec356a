"""`/metrics`: the service in the Prometheus text format (prometheus-client).

Counted as they happen: requests by route (the route's template, so a job id never makes a
series), method and status, their latencies, and worker processes replaced (died, cancelled,
time limit). Read at each scrape: tasks waiting for a worker, queued jobs in the store, jobs
by status, workers alive and busy. One registry per app (never the process-wide one), so two
apps in one process count apart.
"""

from prometheus_client import CollectorRegistry, Counter, Histogram, generate_latest
from prometheus_client.core import GaugeMetricFamily

__all__ = ["Metrics"]

BUCKETS = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0)


class Metrics:
    def __init__(self, state):
        self.registry = CollectorRegistry()
        self.requests = Counter("toldesign_http_requests", "HTTP requests answered",
                                ["route", "method", "status"], registry=self.registry)
        self.latency = Histogram("toldesign_http_request_duration_seconds",
                                 "Time to answer an HTTP request", ["route", "method"],
                                 buckets=BUCKETS, registry=self.registry)
        self.restarts = Counter("toldesign_worker_restarts",
                                "Worker processes replaced, by why", ["reason"],
                                registry=self.registry)
        self.registry.register(_Live(state))

    def observe(self, route: str, method: str, status: int | str, seconds: float) -> None:
        self.requests.labels(route, method, str(status)).inc()
        self.latency.labels(route, method).observe(seconds)

    def restarted(self, reason: str) -> None:
        self.restarts.labels(reason).inc()

    def exposition(self) -> bytes:
        return generate_latest(self.registry)


class _Live:
    """The gauges read at each scrape from the pool and the store."""

    def __init__(self, state):
        self.state = state

    def describe(self):
        return []

    def collect(self):
        pool = self.state.executor.health() if self.state.executor is not None else None
        counts = self.state.store.counts() if self.state.store is not None else {}
        depth = GaugeMetricFamily("toldesign_queue_depth", "Work waiting: tasks for a "
                                  "worker of this server, jobs queued in the store",
                                  labels=["what"])
        depth.add_metric(["tasks"], pool["queued"] if pool else 0)
        depth.add_metric(["jobs"], counts.get("queued", 0))
        yield depth
        jobs = GaugeMetricFamily("toldesign_jobs", "Jobs in the store by status",
                                 labels=["status"])
        for status, count in counts.items():
            jobs.add_metric([status], count)
        yield jobs
        if pool:
            workers = GaugeMetricFamily("toldesign_workers", "Worker processes (or a "
                                        "cluster's worker threads) by state",
                                        labels=["state"])
            workers.add_metric(["alive"], pool["alive"])
            workers.add_metric(["busy"], pool["busy"])
            yield workers
