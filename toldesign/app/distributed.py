"""One huge workspace over a Dask cluster: the streamed passes of a solve on its workers.

A streamed workspace is counter-based: each chunk is made alone from the seed and its index
(`workspace.chunk_at`). `Sampler.parts(n)` splits it into n parts of every n-th chunk;
each worker gets the problem as JSON (CasADi kernels and cvxpy programs do not pickle),
builds it once (robots kept by the loader's hash of their spec), draws its part's chunks
itself and returns only what the pass keeps: a ray's scale and the configurations that set
it, the screened candidates, the worst and the violated configurations. The client merges
them as one pass in order would (`synthesis.scale.solve_streaming`), so the answer is the
single-process one. Needs the `studies` extra (dask[distributed]).
"""

import contextlib
import time

from ..errors import InputError
from ..model import bundled, loader
from ..synthesis import scale
from .workers import Cancelled, kept_problem

__all__ = ["cancel_check", "on_cluster", "run_part", "spreading"]


@contextlib.contextmanager
def on_cluster(address: str, problem: str, samples: int | None):
    """A `spread` for `Problem.solve` running on the Dask scheduler at `address`, for the
    problem file or bundled name `problem` (its tables sent self-contained)."""
    try:
        from distributed import Client
    except ImportError as exc:
        raise InputError("scheduler", f"needs the studies extra ({exc.name} is missing): "
                                      "pip install 'toldesign[studies]'") from None
    data = loader.self_contained(bundled.resolve(problem))
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise InputError("scheduler", f"cannot reach the Dask scheduler at {address!r}: "
                                      f"{exc}") from None
    with client:
        yield spreading(client, data, samples)


def spreading(client, data: dict, samples: int | None, cancel: str | None = None,
              progress=None):
    """A `spread` over the workers of the Dask `client`, for the problem of the tables `data`
    (self-contained: they name no file) with `samples`: pass `name` runs as one part per
    worker, gathered in part order. With `cancel`, the name of a `distributed.Event`, each
    part stops between two chunks once the event is set (Dask does not stop a running
    task), raising `Cancelled`; and `progress(stage, done, total)` (if given) is called
    every CHECK_SECONDS with the configurations the parts have done, which each publishes
    as it goes."""
    def spread(name: str, arguments: tuple) -> list:
        count = max(1, len(client.nthreads()))  # every worker (scheduler_info caps it)
        futures = [client.submit(run_part, data, samples, k, count, name, arguments,
                                 cancel, pure=False) for k in range(count)]
        if cancel is not None and progress is not None:
            _follow(client, futures, [f"{cancel}/{k}" for k in range(count)], progress)
        return client.gather(futures)

    return spread


def _follow(client, futures, names: list[str], progress) -> None:
    """Until `futures` are done: the parts' progress (their Variables `names`) summed."""
    from distributed import Variable, wait

    parts = [Variable(name, client=client) for name in names]
    while True:
        try:
            wait(futures, timeout=CHECK_SECONDS)
            break
        except TimeoutError:
            pass
        shown = []
        for part in parts:
            try:
                shown.append(part.get(timeout=0.05))
            except TimeoutError:
                pass
        if shown:  # each part counts its own chunks, of the whole workspace's size
            progress(shown[0]["stage"], sum(p["done"] for p in shown),
                     max(p["total"] for p in shown))
    for part in parts:
        part.delete()


def run_part(data: dict, samples: int | None, part: int, count: int, name: str,
             arguments: tuple, cancel: str | None = None):
    """On a worker: pass `name` over part `part` of `count` of the problem of `data`
    (built once per worker process, `workers.kept_problem`), checking the `cancel` event
    between chunks and publishing its progress (the Variable ``cancel/part``)."""
    problem = kept_problem(data, samples=samples)
    setup = problem.allocation
    semantics, *rest = arguments
    sampler = problem.sampler.parts(count)[part]
    return scale.run_part(name, problem.robot, sampler, problem.envelopes, setup.groups,
                          semantics, setup.fixed, tuple(rest),
                          None if cancel is None else cancel_check(cancel, f"{cancel}/{part}"))


CHECK_SECONDS = 0.5  # a cancel flag is asked of the scheduler at most this often


def cancel_check(name: str, shown: str | None = None):
    """On a worker: a `progress(stage, done, total)` that raises `Cancelled` once the Dask
    event `name` is set and sets the Variable `shown` (if given) to the progress, asking the
    scheduler at most every CHECK_SECONDS (a pass calls it after each chunk)."""
    from distributed import Event, Variable

    event, last = Event(name), [0.0]
    variable = None if shown is None else Variable(shown)

    def check(stage: str = "", done: int = 0, total: int = 0) -> None:
        now = time.monotonic()
        if now - last[0] < CHECK_SECONDS:
            return
        last[0] = now
        if event.is_set():
            raise Cancelled(f"cancelled (the Dask event {name} is set)")
        if variable is not None:
            variable.set({"stage": stage, "done": int(done), "total": int(total)})

    return check
