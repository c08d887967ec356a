"""Both cores for one batch: a batch split into contiguous parts, one per worker thread.

The compiled kernels release the GIL (`compiled.Batch`), so threads evaluating disjoint parts
of a batch run at once. `workers()` is $TOLDESIGN_WORKERS if set (a whole number >= 1), else
the cores this process may use. Batches smaller than GRAIN per worker stay on the calling
thread: below that, starting threads costs more than it saves. So does a batch evaluated
inside `one_thread()`: a streamed pass already spreads its chunks over the workers, and
splitting each chunk again would only oversubscribe the cores.

The BLAS and OpenMP pools that numpy and scipy load (OpenBLAS's threads spin while they wait
for a core) are held to one thread inside `one_blas_thread()`, with threadpoolctl, wherever
the tool runs its own parallelism or many small linear-algebra calls: certification (some
16,000 L-BFGS-B steps, each a few tiny BLAS calls), a Dask task, a service worker's task.
Beside one busy-looping process, two spinning BLAS threads made certification 1.8x slower.
"""

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from functools import cache

from ..errors import InputError

__all__ = ["GRAIN", "one_blas_thread", "one_thread", "split", "workers"]

GRAIN = 4096  # configurations a worker gets at least
_serial = threading.local()


def workers() -> int:
    """How many threads share a batch: $TOLDESIGN_WORKERS, else the usable cores."""
    text = os.environ.get("TOLDESIGN_WORKERS", "").strip()
    if text:
        if not (text.isascii() and text.isdigit()) or int(text) < 1:
            raise InputError("TOLDESIGN_WORKERS", f"must be a whole number >= 1, got {text!r}")
        return int(text)
    usable = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    return max(len(usable) if usable else (os.cpu_count() or 1), 1)


def split(count: int, work: Callable[[int, int], None], threads: int | None = None,
          grain: int = GRAIN) -> None:
    """work(start, stop) over [0, count) in at most `threads` (default `workers()`)
    contiguous parts of at least `grain` items (default GRAIN; fewer for costlier items,
    e.g. a pose's inverse kinematics), at once; the first error is raised."""
    threads = min(threads or workers(), max(count // grain, 1))
    if threads <= 1 or getattr(_serial, "on", False):
        work(0, count)
        return
    bounds = [count * k // threads for k in range(threads + 1)]
    futures = [_pool(threads).submit(work, a, b)
               for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    errors = [f.exception() for f in futures]  # every part finished before anything is raised
    for error in errors:
        if error is not None:
            raise error


@contextmanager
def one_thread():
    """Batches split on this thread stay on it while inside."""
    before = getattr(_serial, "on", False)
    _serial.on = True
    try:
        yield
    finally:
        _serial.on = before


@contextmanager
def one_blas_thread():
    """The BLAS and OpenMP pools of the libraries loaded now held to one thread while
    inside (threadpoolctl; the limits before are restored on leaving, so enter it once the
    libraries the work uses are imported)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        yield


@cache
def _pool(threads: int) -> ThreadPoolExecutor:
    return ThreadPoolExecutor(threads, thread_name_prefix="toldesign-kernel")


if hasattr(os, "register_at_fork"):  # a forked child has none of the pools' threads
    os.register_at_fork(after_in_child=_pool.cache_clear)
