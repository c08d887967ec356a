"""The service's worker processes: a pool that outlives any of its workers, and whose
workers do not outlive it.

Each worker is a spawned process with a pipe of its own to the server: the task goes down
it, the worker's reports (a job's progress, a study's finished points) and its answer come
back up it (`workers.serve_tasks` is the other end). One thread here waits on every pipe and
every process's sentinel at once, so a worker that dies, however it dies (`kill -9`, the
kernel's OOM killer), is seen at once: the task it ran fails with `WorkerDied`, and a new
process takes its place. A cancel or a time limit kills the worker running the task
(SIGKILL: a solve in C cannot be interrupted otherwise) and starts another. A worker dies
with the server, even by `kill -9`: it asks the kernel for SIGKILL when the thread that
started it ends (PR_SET_PDEATHSIG), and exits when its pipe closes.

Why not a pool from a library: pebble's workers share one channel and its locks, so a
worker killed while idle breaks the whole pool (every request then answered "Unexpected
error within the Pool") and its locks are the semaphores the resource tracker reported
leaked at SIGTERM; concurrent.futures' pool breaks for good when one worker dies and cannot
stop one task. Pipes and sentinels need no lock and no semaphore. A worker says when it
has a task: one that dies before (killed while idle, the task already in its pipe) leaves
the task to another worker.
"""

import itertools
import multiprocessing
import os
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from multiprocessing.connection import wait

from .. import workers

__all__ = ["Pool", "PoolStopped", "Task", "WorkerDied", "reject", "resolve"]

RESTART_PAUSE = (0.0, 1.0, 5.0, 30.0)  # before a new worker, after 0, 1, 2, 3+ in a row
# that died before they were ready (an import that fails would otherwise spin)


class WorkerDied(Exception):
    """The worker process running the task ended (its exit code is in the message)."""


class PoolStopped(Exception):
    """The pool stopped (the server is stopping) before the task finished."""


_ids = itertools.count(1)


@dataclass(eq=False)
class Task:
    """A call of `function(*args)` in a worker (with ``report=`` a `workers.Reporter` when
    `on_report` is given, and `on_start(pid)` when a worker takes it); `future` gets its
    answer, or WorkerDied, TimeoutError (after `timeout` seconds of running, not of
    waiting), PoolStopped, or is cancelled (it stays pending while it runs)."""

    function: Callable
    args: tuple
    timeout: float
    on_report: Callable[[dict], None] | None = None
    on_start: Callable[[int], None] | None = None
    future: Future = field(default_factory=Future)
    id: int = field(default_factory=lambda: next(_ids))
    deadline: float | None = None
    cancel: bool = False
    taken: bool = False  # the worker said it has it (else its death leaves it to another)


@dataclass(eq=False)
class _Worker:
    process: multiprocessing.process.BaseProcess
    conn: multiprocessing.connection.Connection
    ready: bool = False
    task: Task | None = None
    killed: str | None = None  # why this server killed it: "cancelled", "time-limit"


class Pool:
    """`size` worker processes; `on_restart(reason)` each time one is replaced (reason:
    "died", "cancelled", "time-limit")."""

    def __init__(self, size: int, on_restart: Callable[[str], None] | None = None):
        self.size, self.on_restart = size, on_restart
        self._context = multiprocessing.get_context("spawn")
        self._workers: list[_Worker] = []
        self._queue: deque[Task] = deque()
        self._lock = threading.Lock()
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        self._stopping = False
        self._failures = 0  # workers in a row that died before they were ready
        self._next_start = 0.0
        self.restarts = 0
        self._thread = threading.Thread(target=self._loop, name="toldesign-pool",
                                        daemon=True)

    def start(self) -> None:
        self._thread.start()

    # --- what the server calls ------------------------------------------------------------

    def submit(self, function: Callable, args: tuple, timeout: float,
               on_report: Callable[[dict], None] | None = None,
               on_start: Callable[[int], None] | None = None) -> Task:
        task = Task(function, args, timeout, on_report, on_start)
        with self._lock:
            if self._stopping:
                task.future.set_exception(PoolStopped("the server is stopping"))
                return task
            self._queue.append(task)
        self._wake()
        return task

    def cancel(self, task: Task) -> None:
        """Stop the task: dropped if it waits, its worker killed if it runs."""
        with self._lock:
            if task in self._queue:
                self._queue.remove(task)
                task.future.cancel()
                return
            task.cancel = True
        self._wake()

    def idle(self) -> int:
        """Workers ready and free, less the tasks waiting for one."""
        with self._lock:
            free = sum(w.ready and w.task is None for w in self._workers)
            return free - len(self._queue)

    def health(self) -> dict:
        with self._lock:
            alive = [w for w in self._workers if w.process.is_alive()]
            return {"kind": "local", "workers": self.size,
                    "alive": sum(w.ready for w in alive),
                    "busy": sum(w.task is not None for w in alive),
                    "queued": len(self._queue), "restarts": self.restarts,
                    "scheduler": None}

    def stop(self, timeout: float = 10.0) -> None:
        """Every worker ended (a busy one killed), every task not finished failed with
        PoolStopped."""
        with self._lock:
            self._stopping = True
        self._wake()
        if self._thread.is_alive():
            self._thread.join(timeout)

    # --- the pool's thread ----------------------------------------------------------------

    def _wake(self) -> None:
        try:
            os.write(self._wake_w, b"x")
        except OSError:
            pass

    def _loop(self) -> None:
        fired: list[Callable[[], None]] = []
        while True:
            with self._lock:
                if self._stopping:
                    break
                self._fill()
                self._dispatch(fired)
                waits = [self._wake_r] + [w.conn for w in self._workers] + \
                    [w.process.sentinel for w in self._workers]
                deadlines = [w.task.deadline for w in self._workers
                             if w.task is not None and w.task.deadline is not None]
                pause = 0.5 if len(self._workers) == self.size else 0.1
                timeout = max(0.0, min([pause] + [d - time.monotonic() for d in deadlines]))
            for call in fired:  # outside the lock: a callback may call the pool
                call()
            fired.clear()
            ready = set(wait(waits, timeout))
            with self._lock:
                if self._wake_r in ready:
                    self._drain_wake()
                for w in list(self._workers):
                    if w.conn in ready:
                        self._read(w, fired)
                for w in list(self._workers):
                    if w.process.sentinel in ready or not w.process.is_alive():
                        self._ended(w, fired)
                self._expire(fired)
            for call in fired:
                call()
            fired.clear()
        self._shut_down()

    def _drain_wake(self) -> None:
        try:
            while os.read(self._wake_r, 4096):
                pass
        except BlockingIOError:
            pass

    def _fill(self) -> None:
        """Start workers up to `size` (from this thread: a worker dies when it ends)."""
        while len(self._workers) < self.size and time.monotonic() >= self._next_start:
            parent, child = self._context.Pipe(duplex=True)
            process = self._context.Process(target=workers.serve_tasks,
                                            args=(child, os.getpid()),
                                            name="toldesign-worker", daemon=True)
            process.start()
            child.close()
            self._workers.append(_Worker(process, parent))

    def _dispatch(self, fired: list) -> None:
        for w in self._workers:
            if not self._queue:
                return
            if w.ready and w.task is None and w.killed is None:
                task = self._queue.popleft()
                if task.future.done():  # cancelled while it waited
                    continue
                try:
                    w.conn.send((task.id, task.function, task.args, task.on_report is not None))
                except OSError:  # it died meanwhile: the task goes back, the death is seen
                    self._queue.appendleft(task)
                    return
                task.deadline = time.monotonic() + task.timeout
                w.task = task
                if task.on_start is not None:
                    fired.append(lambda t=task, pid=w.process.pid: t.on_start(pid))

    def _read(self, w: _Worker, fired: list) -> None:
        try:
            while w.conn.poll():
                kind, *rest = w.conn.recv()
                if kind == "ready":
                    w.ready = True
                    self._failures = 0
                elif kind == "took" and w.task is not None and w.task.id == rest[0]:
                    w.task.taken = True
                elif kind == "report" and w.task is not None and w.task.id == rest[0] \
                        and w.task.on_report is not None:
                    fired.append(lambda t=w.task, m=rest[1]: t.on_report(m))
                elif kind == "done" and w.task is not None and w.task.id == rest[0]:
                    task, w.task = w.task, None
                    if not task.future.done():
                        fired.append(lambda t=task, out=rest[1]: resolve(t.future, out))
        except (EOFError, OSError):
            pass  # it ended: its sentinel says so

    def _ended(self, w: _Worker, fired: list) -> None:
        w.process.join(0)
        if w.process.is_alive():
            return
        self._read(w, fired)  # what it said before it died ("took", even "done")
        self._workers.remove(w)
        w.conn.close()
        reason = w.killed or "died"
        if w.task is not None and not w.task.future.done():
            if not w.task.taken:  # sent to a worker already dead: another one runs it
                self._queue.appendleft(w.task)
            else:
                error = WorkerDied(f"the worker process ended (exit code "
                                   f"{w.process.exitcode})")
                fired.append(lambda f=w.task.future, e=error: reject(f, e))
        if not w.ready and w.killed is None:
            self._failures += 1
            self._next_start = time.monotonic() + RESTART_PAUSE[
                min(self._failures, len(RESTART_PAUSE) - 1)]
        self.restarts += 1
        if self.on_restart is not None:
            fired.append(lambda: self.on_restart(reason))

    def _expire(self, fired: list) -> None:
        now = time.monotonic()
        for w in self._workers:
            task = w.task
            if task is None or w.killed is not None:
                continue
            if task.cancel:
                w.killed = "cancelled"
                fired.append(task.future.cancel)
            elif task.deadline is not None and now >= task.deadline:
                w.killed = "time-limit"
                fired.append(lambda f=task.future, t=task.timeout:
                             reject(f, TimeoutError(f"ran longer than {t:g} s")))
            else:
                continue
            w.task = None
            w.process.kill()

    def _shut_down(self) -> None:
        with self._lock:
            waiting, self._queue = list(self._queue), deque()
            running = [w.task for w in self._workers if w.task is not None]
            for w in self._workers:
                if w.task is not None or not w.ready:
                    w.process.kill()
                else:
                    try:
                        w.conn.send(None)  # an idle worker ends on its own
                    except OSError:
                        pass
        for task in waiting + running:
            reject(task.future, PoolStopped("the server stopped"))
        deadline = time.monotonic() + 5
        for w in self._workers:
            w.process.join(max(0.0, deadline - time.monotonic()))
            if w.process.is_alive():
                w.process.kill()
                w.process.join(1)
            w.conn.close()
        self._workers.clear()
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass


def resolve(future: Future, value) -> None:
    """`future`'s result, unless it has one (or was cancelled) already."""
    if not future.done():
        future.set_result(value)


def reject(future: Future, error: BaseException) -> None:
    """`future`'s exception, unless it has an outcome already."""
    if not future.done():
        future.set_exception(error)
