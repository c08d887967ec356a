"""The job runner: one thread per server that takes queued jobs from the store, runs them
on the executor, and writes back what they do.

Every TICK it reads its running jobs' states: a job cancelled through any server (its
status is ``cancelled`` in the store) has its worker stopped at once, so within a second of
the cancel being written. It claims a queued job whenever the executor has a free worker
(at once when a job is added here, else within CLAIM_SECONDS), writes a job's progress at
most every PROGRESS_SECONDS and each finished study point as it arrives, beats in the
store every BEAT_SECONDS, and every SWEEP_SECONDS marks as interrupted (or queues again,
with ``--resume``) the jobs of servers that stopped, and drops the finished jobs older than
the age limit. When the server stops, its running jobs are marked interrupted before their
workers are stopped.
"""

import json
import queue
import threading
import time
import traceback
from concurrent.futures import CancelledError
from concurrent.futures import TimeoutError as FutureTimeout

from .. import workers
from .errors import ServiceError, internal, log_event, worker_error
from .pool import PoolStopped, WorkerDied
from .settings import Settings
from .store import Store

__all__ = ["Runner"]

TICK = 0.25
CLAIM_SECONDS = 0.5
PROGRESS_SECONDS = 0.5
BEAT_SECONDS = 1.0
SWEEP_SECONDS = 5.0


class Runner:
    def __init__(self, store: Store, executor, settings: Settings, server: str):
        self.store, self.executor, self.settings, self.server = store, executor, settings, server
        self.events: queue.SimpleQueue = queue.SimpleQueue()
        self.running: dict[str, object] = {}  # job id -> the executor's handle
        self.commands: dict[str, str] = {}  # job id -> its command
        self.progress: dict[str, dict] = {}  # not written yet
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="toldesign-jobs", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def wake(self) -> None:
        """A job was added or cancelled here: claim it, or stop it, now rather than at the
        next tick."""
        self.events.put(("wake", None, None))

    def stop(self, message: str) -> int:
        """Stop the thread; this server's running jobs marked interrupted (`message`) and
        their workers stopped. Returns how many."""
        self._stop.set()
        self.events.put(("wake", None, None))
        self._thread.join(10)
        try:  # what finished meanwhile is written as finished
            while True:
                kind, job_id, payload = self.events.get_nowait()
                if kind != "wake":
                    self._event(kind, job_id, payload)
        except queue.Empty:
            pass
        count = self.store.interrupt(self.server, message)
        for handle in list(self.running.values()):
            handle.stop()
        self.running.clear()
        return count

    def _emitter(self, job_id: str):
        return lambda kind, payload: self.events.put((kind, job_id, payload))

    def _loop(self) -> None:
        last = {"claim": 0.0, "progress": 0.0, "beat": 0.0, "sweep": 0.0}
        while not self._stop.is_set():
            try:
                self._step(last)
            except Exception as exc:  # noqa: BLE001 - a store that fails for a while
                internal(f"job runner: {type(exc).__name__}: {exc}", traceback.format_exc())
                self._stop.wait(1.0)

    def _step(self, last: dict) -> None:
        woken = False
        try:
            kind, job_id, payload = self.events.get(timeout=TICK)
            while True:
                if kind == "wake":
                    woken = True
                else:
                    self._event(kind, job_id, payload)
                kind, job_id, payload = self.events.get_nowait()
        except queue.Empty:
            pass
        now = time.monotonic()
        if self.running:
            for job_id in set(self.running) - self.store.still_mine(self.server,
                                                                     self.running):
                self.running.pop(job_id).stop()  # cancelled, or swept by another server
                self.commands.pop(job_id, None)
                self.progress.pop(job_id, None)
        if now - last["progress"] >= PROGRESS_SECONDS:
            last["progress"] = now
            for job_id, handle in self.running.items():
                polled = handle.progress()
                if polled is not None:
                    self.progress[job_id] = polled
            self.store.set_progress(self.progress)
            self.progress.clear()
        if now - last["beat"] >= BEAT_SECONDS:
            last["beat"] = now
            self.store.beat(self.server)
        if now - last["sweep"] >= SWEEP_SECONDS:
            last["sweep"] = now
            message = ("the server running it stopped; restart one with --resume to run "
                       "interrupted jobs again")
            interrupted, queued = self.store.sweep(self.server, self.settings.resume, message)
            if interrupted or queued:
                log_event(event="jobs-swept", interrupted=interrupted, queued=queued)
            self.store.prune(self.settings.job_age_seconds)
        if woken or now - last["claim"] >= CLAIM_SECONDS:
            last["claim"] = now
            while self.executor.free() > 0 and not self._stop.is_set():
                job = self.store.claim(self.server)
                if job is None:
                    break
                self.commands[job["id"]] = job["command"]
                self.running[job["id"]] = self.executor.job(job, self.settings.job_seconds,
                                                            self._emitter(job["id"]))

    def _event(self, kind: str, job_id: str, payload) -> None:
        if kind == "started":
            self.store.started(job_id, payload)
        elif kind == "report":
            if "point" in payload:  # stored at once, with the progress it brings
                point = payload["point"]
                self.store.add_point(job_id, point["index"], point["rows"], point["ok"],
                                     payload.get("progress"))
                self.progress.pop(job_id, None)
            elif "progress" in payload and job_id in self.running:
                self.progress[job_id] = payload["progress"]
        elif kind == "done":
            handle = self.running.pop(job_id, None)
            command = self.commands.pop(job_id, None)
            if handle is None:
                return  # stopped here already (cancelled)
            status, result, error = self._outcome(payload, command)
            if status is not None:
                progress = self.progress.pop(job_id, None)
                self.store.finish(job_id, self.server, status, result, error, progress)

    def _outcome(self, future, command: str) -> tuple[str | None, dict | None, dict | None]:
        """A finished task's (status, result, error); status None: nothing to write. A
        study's result is its stored points (`Store.job`)."""
        if future.cancelled():
            return None, None, None
        exc = future.exception()
        if isinstance(exc, CancelledError | workers.Cancelled):
            return None, None, None
        if isinstance(exc, TimeoutError | FutureTimeout):
            return "failed", None, {
                "error": "time-limit", "message": f"the job ran longer than "
                f"{self.settings.job_seconds:g} s, this service's limit (--job-seconds, "
                "TOLDESIGN_JOB_SECONDS)", "detail": [], "id": None}
        if isinstance(exc, PoolStopped):
            return "interrupted", None, {"error": "interrupted", "message": "the server "
                                         "stopped while the job ran", "detail": [],
                                         "id": None}
        if isinstance(exc, WorkerDied):
            return "failed", None, internal(str(exc)).body()
        if exc is not None:
            return "failed", None, internal(f"{type(exc).__name__}: {exc}").body()
        out = future.result()
        if "ok" in out:
            return "done", None if command == "study" else json.loads(out["ok"]), None
        error: ServiceError = worker_error(out)
        return "failed", None, error.body()
