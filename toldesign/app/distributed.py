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


def spreading(client, data: dict, samples: int | None, cancel: str | None = None):
    """A `spread` over the workers of the Dask `client`, for the problem of the tables `data`
    (self-contained: they name no file) with `samples`: pass `name` runs as one part per
    worker, gathered in part order. With `cancel`, the name of a `distributed.Event`, each
    part stops between two chunks once the event is set (Dask does not stop a running
    task), raising `Cancelled`."""
    def spread(name: str, arguments: tuple) -> list:
        count = max(1, len(client.nthreads()))  # every worker (scheduler_info caps it)
        futures = [client.submit(run_part, data, samples, k, count, name, arguments,
                                 cancel, pure=False) for k in range(count)]
        return client.gather(futures)

    return spread


def run_part(data: dict, samples: int | None, part: int, count: int, name: str,
             arguments: tuple, cancel: str | None = None):
    """On a worker: pass `name` over part `part` of `count` of the problem of `data`
    (built once per worker process, `workers.kept_problem`), checking the `cancel` event
    between chunks."""
    problem = kept_problem(data, samples=samples)
    setup = problem.allocation
    semantics, *rest = arguments
    sampler = problem.sampler.parts(count)[part]
    check = None if cancel is None else cancel_check(cancel)
    return scale.run_part(name, problem.robot, sampler, problem.envelopes, setup.groups,
                          semantics, setup.fixed, tuple(rest),
                          None if check is None else lambda stage, done, total: check())


CHECK_SECONDS = 0.5  # a cancel flag is asked of the scheduler at most this often


def cancel_check(name: str):
    """On a worker: a function that raises `Cancelled` once the Dask event `name` is set,
    asking the scheduler at most every CHECK_SECONDS (a pass calls it after each chunk)."""
    from distributed import Event

    event, last = Event(name), [0.0]

    def check() -> None:
        now = time.monotonic()
        if now - last[0] < CHECK_SECONDS:
            return
        last[0] = now
        if event.is_set():
            raise Cancelled(f"cancelled (the Dask event {name} is set)")

    return check
