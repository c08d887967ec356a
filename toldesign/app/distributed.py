"""One huge workspace over a Dask cluster: the streamed passes of a solve on its workers.

A streamed workspace is counter-based: each chunk is made alone from the seed and its index
(`workspace.chunk_at`). `Sampler.parts(n)` splits it into n parts of every n-th chunk;
each worker gets the problem as JSON (CasADi kernels and cvxpy programs do not pickle),
builds it once (robots kept by the loader's hash of their spec), draws its part's chunks
itself and returns only what the pass keeps: a ray's scale and the configurations that set
it, the screened candidates, the worst and the violated configurations. The client merges
them as one pass in order would (`synthesis.scale.solve_streaming`), so the tolerances are
the single-process ones. Needs the `studies` extra (dask[distributed]).

A cluster fails cleanly (`connect`, `watching`): an address that is no Dask address, or a
server there that does not answer as a Dask scheduler does (a web server, say), is refused
within CONNECT_SECONDS, naming `scheduler`; a scheduler lost while it works is
`SchedulerLost`, one line, and the work it took down is not taken for the answer. Each task
runs with the BLAS pools on one thread (`parallel.one_blas_thread`): a cluster's workers run
side by side, one per core.
"""

import asyncio
import contextlib
import logging
import os
import threading
import time

from ..errors import InputError, install_hint
from ..kinematics import parallel
from ..model import bundled, loader
from ..synthesis import scale
from .workers import Cancelled, kept_problem

__all__ = ["CONNECT_SECONDS", "SchedulerLost", "cancel_check", "connect", "lost",
           "on_cluster", "quiet_logs", "run_part", "spreading", "watching"]

CONNECT_SECONDS = 10  # to reach a scheduler and hear it answer as one


class SchedulerLost(InputError):
    """The Dask scheduler went away while it had work (killed, its machine gone)."""

    def __init__(self, address: str, detail: str = ""):
        super().__init__("scheduler", f"lost the Dask scheduler at {address!r} while it "
                                      f"worked{detail}; start it again (or another) and rerun")


def checked_address(address: str) -> str:
    """`address` if Dask can read it as a scheduler's (tcp://host:port, tls://..., or
    host:port, taken as tcp); else `InputError` naming `scheduler`."""
    from distributed.comm import parse_address, parse_host_port
    from distributed.comm.registry import get_backend

    try:
        scheme, location = parse_address(address)
        get_backend(scheme)
        if scheme != "inproc":
            _, port = parse_host_port(location)
            if not 0 < int(port) < 65536:
                raise ValueError(f"port {port} is not between 1 and 65535")
    except (ValueError, TypeError) as exc:
        raise InputError("scheduler", f"{address!r} is not a Dask scheduler's address "
                                      f"({exc}); write e.g. tcp://host:8786") from None
    return address


def _identity(address: str, timeout: float) -> dict:
    """What the server at `address` says it is (Dask's `identity`), within `timeout` seconds
    in all: connecting, the handshake and the answer. Runs its own event loop on a thread of
    its own (a caller's loop, if any, is left alone)."""
    from distributed.comm import connect as dask_connect
    from distributed.security import Security

    async def ask():
        comm = await dask_connect(address, timeout=timeout,
                                  **Security().get_connection_args("client"))
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    answer: dict = {}

    def run():
        try:
            answer["identity"] = asyncio.run(asyncio.wait_for(ask(), timeout))
        except BaseException as exc:  # noqa: BLE001 - reported to the caller below
            answer["error"] = exc

    probe = threading.Thread(target=run, daemon=True, name="toldesign-scheduler-probe")
    probe.start()
    probe.join(timeout + 1)
    if probe.is_alive() or isinstance(answer.get("error"), asyncio.TimeoutError | TimeoutError):
        raise InputError("scheduler", f"nothing at {address!r} answered as a Dask scheduler "
                                      f"within {timeout:g} s (something may listen there that "
                                      "speaks another protocol, e.g. a web server)")
    if "error" in answer:
        exc = answer["error"]
        raise InputError("scheduler", f"cannot reach the Dask scheduler at {address!r} "
                                      f"({type(exc).__name__}: {exc})")
    return answer["identity"]


def connect(address: str, timeout: float | None = None):
    """A `distributed.Client` of the Dask scheduler at `address`, once the server there has
    answered as a scheduler within `timeout` seconds (default CONNECT_SECONDS). Raises
    `InputError` naming `scheduler` otherwise: a bad address, nobody there, or a server of
    another kind."""
    timeout = CONNECT_SECONDS if timeout is None else timeout
    try:
        from distributed import Client
    except ImportError as exc:
        raise InputError("scheduler", f"needs the studies extra ({exc.name} is missing): "
                                      f"{install_hint('studies')}") from None
    checked_address(address)
    identity = _identity(address, timeout)
    kind = identity.get("type") if isinstance(identity, dict) else None
    if kind != "Scheduler":
        raise InputError("scheduler", f"{address!r} answers as Dask's {kind or 'unknown'}, "
                                      "not as a scheduler: give the scheduler's address")
    try:
        return Client(address, timeout=f"{timeout}s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError("scheduler", f"cannot reach the Dask scheduler at {address!r} "
                                      f"({exc})") from None


def lost(client, error: BaseException | None = None) -> bool:
    """Whether `client` has lost its scheduler (reconnecting, or closed for it), or `error`
    says so: a future cancelled for that reason, or a connection closed (Dask's
    CommClosedError is an OSError) before the client has noticed."""
    return (client.status != "running" or isinstance(error, OSError)
            or getattr(error, "reason", None) == "scheduler-connection-lost")


@contextlib.contextmanager
def watching(client, address: str):
    """Raise `SchedulerLost` for any error that comes while `client`'s scheduler is gone
    (the futures it cancels, a closed connection)."""
    try:
        yield
    except SchedulerLost:
        raise
    except Exception as exc:
        if lost(client, exc):
            _close(client)
            raise SchedulerLost(address) from None
        raise


def _close(client) -> None:
    """Close a client whose scheduler is gone now, rather than after its attempts to
    reconnect (as long as its connect timeout)."""
    with contextlib.suppress(Exception):
        client.close(timeout=2)


@contextlib.contextmanager
def quiet_logs():
    """distributed's own log (a lost scheduler's tracebacks from its event loop) kept off
    stderr while inside, unless TOLDESIGN_DEBUG is set: the user gets one line. (Each of
    its loggers: dask's configuration gives some their own level.)"""
    if os.environ.get("TOLDESIGN_DEBUG"):
        yield
        return
    with contextlib.suppress(ImportError):  # its loggers made (and configured) now
        import distributed  # noqa: F401
    names = ["distributed"] + [name for name in list(logging.root.manager.loggerDict)
                               if name.startswith("distributed.")]
    loggers = [logging.getLogger(name) for name in names]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels, strict=True):
            logger.setLevel(level)


@contextlib.contextmanager
def on_cluster(address: str, problem: str, samples: int | None):
    """A `spread` for `Problem.solve` running on the Dask scheduler at `address`, for the
    problem file or bundled name `problem` (its tables sent self-contained)."""
    data = loader.self_contained(bundled.resolve(problem))
    with quiet_logs():
        client = connect(address)
        with client, watching(client, address):
            yield spreading(client, data, samples, address)


def spreading(client, data: dict, samples: int | None, address: str = "",
              cancel: str | None = None, progress=None):
    """A `spread` over the workers of the Dask `client`, for the problem of the tables `data`
    (self-contained: they name no file) with `samples`: pass `name` runs as one part per
    worker, gathered in part order. A scheduler lost meanwhile is `SchedulerLost`. With
    `cancel`, the name of a `distributed.Event`, each part stops between two chunks once
    the event is set (Dask does not stop a running task), raising `Cancelled`; and
    `progress(stage, done, total)` (if given) is called every CHECK_SECONDS with the
    configurations the parts have done, which each publishes as it goes."""
    address = address or client.scheduler.address

    def spread(name: str, arguments: tuple) -> list:
        with watching(client, address):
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
    check = None if cancel is None else cancel_check(cancel, f"{cancel}/{part}")
    with parallel.one_blas_thread():
        return scale.run_part(name, problem.robot, sampler, problem.envelopes, setup.groups,
                              semantics, setup.fixed, tuple(rest), check)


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
