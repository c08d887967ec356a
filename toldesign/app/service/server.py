"""`toldesign serve`: the service on uvicorn, started so that every mistake in its set-up
is one line and exit code 2, before anything listens.

In order: the store is opened and migrated (a bad --store), the keys are required when the
server binds beyond loopback (or with --require-keys) and there must be one, the socket is
bound here (a port in use, a host that does not resolve), the Dask scheduler is reached
(--scheduler). Then one line says where the server listens. SIGTERM (and Ctrl-C) stop it
gracefully: it stops accepting, lets running requests finish for --grace-seconds, marks
its running jobs interrupted (the queue stays in the store), and ends its workers.
"""

import logging
import socket
import sys

import uvicorn

from ...errors import InputError
from .app import create_app
from .keys import loopback
from .settings import Settings
from .state import State, make_executor
from .store import Store

__all__ = ["serve"]


def _listening(host: str, port: int) -> socket.socket:
    """A socket bound to (host, port) and listening, or InputError naming the flag."""
    try:
        family, kind, proto, _, address = socket.getaddrinfo(
            host, port, type=socket.SOCK_STREAM, proto=socket.IPPROTO_TCP,
            flags=socket.AI_PASSIVE)[0]
    except socket.gaierror as exc:
        raise InputError("--host", f"cannot resolve {host!r} ({exc.strerror})") from None
    # proto IPPROTO_TCP, not 0: asyncio turns Nagle's algorithm off (TCP_NODELAY) only on
    # connections it sees are TCP, and with it on, a response written in two parts waits
    # for the client's delayed ACK: 40 ms a request
    sock = socket.socket(family, kind, proto)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    try:
        sock.bind(address)
        sock.listen(2048)
    except OSError as exc:
        sock.close()
        flag = "--port" if exc.errno in (98, 13, 48) else "--host"  # in use, denied
        raise InputError(flag, f"cannot listen on {host}:{port} ({exc.strerror})") from None
    sock.set_inheritable(True)
    return sock


def serve(settings: Settings, host: str = "127.0.0.1", port: int = 8000) -> None:
    """Run the service until SIGTERM or Ctrl-C (uvicorn; one process and its workers)."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s"))
    log = logging.getLogger("toldesign.service")
    log.handlers[:] = [handler]
    log.setLevel(logging.INFO)
    log.propagate = False

    store = Store(settings.store_url)
    store.migrate()
    try:
        beyond = not loopback(host)
    except socket.gaierror as exc:
        raise InputError("--host", f"cannot resolve {host!r} ({exc.strerror})") from None
    required = beyond or settings.require_keys
    if required and not store.has_keys():
        why = f"--host {host} is beyond loopback" if beyond else "--require-keys"
        raise InputError("--host" if beyond else "--require-keys",
                         f"{why}: every /v1 request needs an API key, and the store has none"
                         f" (add one: toldesign keys add NAME --store {store.shown()})")
    sock = _listening(host, port)
    state = State(settings, store, keys_required=required)
    try:
        state.executor = make_executor(settings, state.metrics)
    except InputError:
        sock.close()
        raise
    where = sock.getsockname()
    shown = f"[{where[0]}]" if ":" in where[0] else where[0]
    url = f"http://{shown}:{where[1]}"
    config = uvicorn.Config(create_app(settings, state), log_level="warning",
                            access_log=False, lifespan="on",
                            timeout_graceful_shutdown=settings.grace_seconds)
    _Server(config, f"toldesign: serving on {url} ({_where_work_runs(settings)}; store "
                    f"{store.shown()}; keys {'required' if required else 'optional'})"
            ).run(sockets=[sock])


def _where_work_runs(settings: Settings) -> str:
    if settings.scheduler is not None:
        return f"the Dask cluster at {settings.scheduler}"
    return f"{settings.workers} worker{'s' if settings.workers != 1 else ''}"


class _Server(uvicorn.Server):
    """uvicorn's server, which prints `line` once it has started."""

    def __init__(self, config, line: str):
        super().__init__(config)
        self.line = line

    async def startup(self, sockets=None):
        await super().startup(sockets)
        if self.started:
            print(self.line, file=sys.stderr, flush=True)
