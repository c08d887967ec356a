"""What one server holds while it runs: its settings, store, executor, job runner and
metrics (`app.state.toldesign`, read by every route)."""

import asyncio
import time
from concurrent.futures import CancelledError

from fastapi import Request
from fastapi.responses import Response

from .. import workers
from .errors import ServiceError, internal, log_event, worker_error
from .executors import Cluster, Local
from .metrics import Metrics
from .pool import PoolStopped, WorkerDied
from .runner import Runner
from .settings import Settings
from .store import Store

__all__ = ["State", "state_of"]


class State:
    """A server's parts; `start` and `stop` bracket its life (the app's lifespan). A store
    or executor given (by `serve`, which opened them to report a bad --store or --scheduler
    before it binds) is used as it is; otherwise each is made from the settings."""

    def __init__(self, settings: Settings, store: Store | None = None, executor=None,
                 keys_required: bool = False):
        self.settings, self.store, self.executor = settings, store, executor
        self.keys_required = keys_required or settings.require_keys
        self.metrics = Metrics(self)
        self.runner: Runner | None = None
        self.server: str | None = None
        self.problems: dict | None = None  # `toldesign list --json`, once
        self.query_names: dict[tuple[str, str], set[str]] = {}  # (method, route) -> names
        self.stopping = False

    def start(self) -> None:
        if self.store is None:
            self.store = Store(self.settings.store_url)
            self.store.migrate()
        if self.executor is None:
            self.executor = make_executor(self.settings, self.metrics)
        self.executor.start()
        self.server = self.store.register()
        if self.settings.resume:
            self.store.requeue_interrupted()
        self.runner = Runner(self.store, self.executor, self.settings, self.server)
        self.runner.start()

    def stop(self, why: str = "the server stopped") -> None:
        """Jobs marked interrupted, workers ended, the store left: each step taken even if
        one before it failed (a store that has gone away), the failure logged."""
        self.stopping = True
        steps = []
        if self.runner is not None:
            steps.append(lambda: self.runner.stop(
                f"{why} while the job ran; restart it with --resume to run interrupted jobs "
                "again"))
        if self.executor is not None:
            steps.append(self.executor.stop)
        if self.server is not None:
            steps.append(lambda: self.store.leave(self.server))
        if self.store is not None:
            steps.append(self.store.close)
        for step in steps:
            try:
                step()
            except Exception as exc:  # noqa: BLE001 - the next step still runs
                log_event(event="stop-failed", error=f"{type(exc).__name__}: {exc}")

    async def run(self, command: str, data: dict, options: dict,
                  seconds: float | None = None) -> Response:
        """A synchronous request's answer: the worker's JSON text, or its error (within
        `seconds`, default --solve-seconds)."""
        future = self.executor.run(command, data, options,
                                   seconds or self.settings.solve_seconds)
        started = time.monotonic()
        try:
            out = await asyncio.wrap_future(future)
        except TimeoutError:
            raise time_limit(self.settings) from None
        except WorkerDied as exc:
            raise internal(str(exc)) from None
        except (PoolStopped, workers.Cancelled):
            raise stopping() from None
        except (asyncio.CancelledError, CancelledError):
            if future.cancelled() and not self.stopping:
                raise internal(f"the task was cancelled after {time.monotonic() - started:.1f}"
                               " s") from None
            raise
        if "ok" in out:
            return Response(out["ok"], media_type="application/json")
        raise worker_error(out)


def make_executor(settings: Settings, metrics: Metrics):
    if settings.scheduler is not None:
        return Cluster(settings.scheduler, settings.limits())
    return Local(settings.workers, settings.limits(), on_restart=metrics.restarted)


def state_of(request: Request) -> State:
    return request.app.state.toldesign


def time_limit(settings: Settings) -> ServiceError:
    return ServiceError(503, "time-limit", f"the solve ran longer than {settings.solve_seconds:g} "
                                           "s, this service's limit for a synchronous request "
                                           "(--solve-seconds, TOLDESIGN_SOLVE_SECONDS): submit "
                                           "it as a job, POST /v1/jobs, and poll "
                                           "GET /v1/jobs/{id}")


def stopping() -> ServiceError:
    return ServiceError(503, "unavailable", "the server is stopping: send the request again "
                                            "(to another server, or once it is back)")
