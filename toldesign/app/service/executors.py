"""Where the service's work runs: its own worker processes (`Local`, the default) or an
existing Dask cluster (`Cluster`, ``serve --scheduler ADDRESS``).

Both take a synchronous request (`run`: a future of `workers.run`'s answer, within a time
limit) and a job (`job`: its events, ``emit("started", pid)``, ``emit("report", message)``
and ``emit("done", future)``, go to the job runner; the handle's `stop` ends it). Locally a
job is one task of the pool, whose worker is killed to stop it. On the cluster a solve is
one task (`workers.run_on_cluster`, the passes of a streamed workspace spread over every
worker as `solve --scheduler` spreads them), and a study is a task per point, as `study
--scheduler` runs it (`workers.solve_point_on_cluster`), each point stored as it finishes.
Dask does not stop a running task: a stop sets the job's `distributed.Event`, which its
passes check between chunks, and cancels what has not started.
"""

import json
import threading
import uuid
from concurrent.futures import Future

from ...errors import InputError, install_hint
from .. import workers
from .pool import Pool, reject, resolve

__all__ = ["Cluster", "Local"]

DROP_SECONDS = 60.0  # a stopped task's cancel event is kept this long (its next check)


class Local:
    """The server's own worker processes (`pool.Pool`)."""

    kind = "local"

    def __init__(self, size: int, limits: dict, on_restart=None):
        self.pool, self.limits = Pool(size, on_restart), limits

    def start(self) -> None:
        self.pool.start()

    def run(self, command: str, data: dict, options: dict, timeout: float) -> Future:
        return self.pool.submit(workers.run, (command, data, options, self.limits),
                                timeout).future

    def job(self, job: dict, timeout: float, emit) -> "_LocalJob":
        options = dict(job["options"])
        if job["command"] == "study":
            options["skip"] = job["points_done"]
        task = self.pool.submit(workers.run, (job["command"], job["request"], options,
                                              self.limits), timeout,
                                on_report=lambda message: emit("report", message),
                                on_start=lambda pid: emit("started", pid))
        task.future.add_done_callback(lambda future: emit("done", future))
        return _LocalJob(self.pool, task)

    def free(self) -> int:
        return self.pool.idle()

    def health(self) -> dict:
        return self.pool.health()

    def stop(self) -> None:
        self.pool.stop()


class _LocalJob:
    def __init__(self, pool: Pool, task):
        self.pool, self.task = pool, task

    def stop(self) -> None:
        self.pool.cancel(self.task)

    def progress(self) -> None:
        return None  # reported over the worker's pipe


class Cluster:
    """An existing Dask cluster at `address` (its workers need toldesign installed)."""

    kind = "cluster"

    def __init__(self, address: str, limits: dict):
        try:
            from distributed import Client
        except ImportError as exc:
            raise InputError("scheduler", f"needs the studies extra ({exc.name} is "
                                          f"missing): {install_hint('studies')}") from None
        try:
            self.client = Client(address, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError("scheduler", f"cannot reach the Dask scheduler at {address!r}: "
                                          f"{exc}") from None
        self.address, self.limits = address, limits
        self.jobs = 0
        self._lock = threading.Lock()

    def start(self) -> None:
        pass

    def threads(self) -> int:
        try:
            return sum(self.client.nthreads().values())
        except Exception:  # noqa: BLE001 - the scheduler is gone: nothing runs
            return 0

    def run(self, command: str, data: dict, options: dict, timeout: float) -> Future:
        flags = _Flags(self.client)
        future = self.client.submit(workers.run_on_cluster, command, data, options,
                                    self.limits, flags.progress, flags.cancel, pure=False)
        return _bridged(future, timeout, flags)

    def job(self, job: dict, timeout: float, emit):
        with self._lock:
            self.jobs += 1
        done = Future()

        def finished(future):
            with self._lock:
                self.jobs -= 1
            emit("done", future)

        done.add_done_callback(finished)
        if job["command"] == "study":
            return _ClusterStudy(self, job, timeout, emit, done)
        flags = _Flags(self.client)
        task = self.client.submit(workers.run_on_cluster, job["command"], job["request"],
                                  job["options"], self.limits, flags.progress, flags.cancel,
                                  pure=False)
        emit("started", None)
        _bridged(task, timeout, flags, into=done)
        return _ClusterJob(self.client, task, flags)

    def free(self) -> int:
        with self._lock:
            return self.threads() - self.jobs

    def health(self) -> dict:
        """The cluster as its scheduler sees it now: worker threads, and the workers
        running a task (none if the scheduler does not answer)."""
        try:
            threads = self.client.nthreads()
            processing = self.client.processing()
        except Exception:  # noqa: BLE001 - the scheduler is gone
            threads, processing = {}, {}
        alive = sum(threads.values())
        return {"kind": "cluster", "workers": alive, "alive": alive,
                "busy": sum(1 for keys in processing.values() if keys), "queued": 0,
                "restarts": 0, "scheduler": self.address}

    def stop(self) -> None:
        self.client.close()


class _Flags:
    """A task's progress Variable and cancel Event on the cluster, by name."""

    def __init__(self, client):
        key = uuid.uuid4().hex
        self.client, self.stopped = client, False
        self.progress, self.cancel = f"toldesign-progress-{key}", f"toldesign-cancel-{key}"

    def set_cancel(self) -> None:
        from distributed import Event

        self.stopped = True
        try:
            Event(self.cancel, client=self.client).set()
        except Exception:  # noqa: BLE001 - the cluster has gone: nothing runs to stop
            pass

    def read_progress(self) -> dict | None:
        from distributed import Variable

        try:
            return Variable(self.progress, client=self.client).get(timeout=0.05)
        except Exception:  # noqa: BLE001 - not set yet, or the cluster has gone
            return None

    def drop(self, later: bool = False) -> None:
        """The Variable and Event removed from the scheduler; `later` (a task told to stop
        may still run until its next check: it must see the event set) after DROP_SECONDS."""
        from distributed import Event, Variable

        if later:
            timer = threading.Timer(DROP_SECONDS, self.drop)
            timer.daemon = True
            timer.start()
            return
        try:
            Variable(self.progress, client=self.client).delete()
            Event(self.cancel, client=self.client).clear()
        except Exception:  # noqa: BLE001 - the cluster has gone: nothing is kept
            pass


def _bridged(task, timeout: float, flags: _Flags, into: Future | None = None) -> Future:
    """A concurrent future of a Dask one, failed with TimeoutError after `timeout` s (the
    task's cancel event then set: it stops at its next check)."""
    out = into if into is not None else Future()

    def expire():
        if not out.done():
            flags.set_cancel()
            task.cancel()
            reject(out, TimeoutError(f"ran longer than {timeout:g} s"))

    timer = threading.Timer(timeout, expire)
    timer.daemon = True

    def copy(done):
        timer.cancel()
        stopped = done.cancelled() or out.done()  # told to stop: it may still be running
        if done.cancelled():
            out.cancel()
        elif done.status == "error":
            reject(out, done.exception())
        else:
            resolve(out, done.result())
        flags.drop(later=stopped)

    timer.start()
    task.add_done_callback(copy)
    return out


class _ClusterJob:
    def __init__(self, client, task, flags: _Flags):
        self.client, self.task, self.flags = client, task, flags

    def stop(self) -> None:
        self.flags.set_cancel()
        self.task.cancel()

    def progress(self) -> dict | None:
        return self.flags.read_progress()


class _ClusterStudy:
    """A study job on the cluster: a task per point not stored yet; each finished point
    reported (stored at once by the runner); a point over the joint cap fails the job."""

    def __init__(self, cluster: Cluster, job: dict, timeout: float, emit, done: Future):
        from ...model.study import build_study

        self.flags, self.emit, self.done = _Flags(cluster.client), emit, done
        self.study = build_study(job["request"])
        skip = set(job["points_done"])
        self.todo = {p.index: p for p in self.study.points if p.index not in skip}
        self.finished, self.total = len(skip), len(self.study.points)
        self.lock = threading.Lock()
        self.futures = {}
        emit("started", None)
        emit("report", {"progress": self._progress()})
        self.timer = threading.Timer(timeout, self._expire, args=(timeout,))
        self.timer.daemon = True
        self.timer.start()  # before the first point can finish (and cancel it)
        spec = self.study.spec
        for point in self.todo.values():
            future = cluster.client.submit(
                workers.solve_point_on_cluster, point.to_json(), self.study.name,
                spec.certify, spec.semantics, self.flags.cancel, cluster.limits,
                self.study.prove, pure=False,
                key=f"toldesign-point-{point.hash}-{uuid.uuid4().hex[:8]}")
            self.futures[future.key] = future
            future.add_done_callback(lambda f, p=point: self._point(p, f))
        if not self.todo:
            self._end(_ok())

    def _progress(self) -> dict:
        return {"stage": "points", "done": self.finished, "total": self.total}

    def _point(self, point, future) -> None:
        from .. import study as runner

        if future.cancelled() or self.done.done():
            return
        if future.status == "error":
            outcome = runner._failed(f"lost ({type(future.exception()).__name__}: "
                                     f"{future.exception()})", 0.0, {"worker": None})
        else:
            outcome = future.result()
        if "refused" in outcome:
            self._cancel_points()
            refused = outcome["refused"]
            self._end(_ok({"error": "input", "field": f"point {point.index}: "
                           f"{refused['field']}", "message": f"point {point.index}: "
                           f"{refused['field']}: {refused['message']}"}))
            return
        record = runner._record(point, self.study, outcome)  # as `toldesign study` stores it
        with self.lock:
            self.finished += 1
            last = self.finished == self.total
            progress = self._progress()
        self.emit("report", {"point": {"index": point.index, "ok": record["status"] == "ok",
                                       "rows": runner.point_rows(point, self.study.swept,
                                                                 record)},
                             "progress": progress})
        if last:
            self._end(_ok())

    def _expire(self, timeout: float) -> None:
        self._cancel_points()
        reject(self.done, TimeoutError(f"ran longer than {timeout:g} s"))

    def _end(self, answer: dict) -> None:
        self.timer.cancel()
        self.flags.drop(later=self.flags.stopped)
        resolve(self.done, answer)

    def _cancel_points(self) -> None:
        self.flags.set_cancel()
        for future in self.futures.values():
            future.cancel()
        self.flags.drop(later=True)

    def stop(self) -> None:
        self.timer.cancel()
        self._cancel_points()
        self.done.cancel()

    def progress(self) -> None:
        return None  # reported as points finish


def _ok(answer: dict | None = None) -> dict:
    return answer if answer is not None else {"ok": json.dumps(None)}
