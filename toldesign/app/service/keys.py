"""API keys: who calls a ``/v1`` route, and what they may do.

`toldesign keys add NAME [--max-jobs N] [--max-samples M]` prints a key once; the store
keeps its SHA-256 only (`store.KeyRow`). A request names its key as ``Authorization:
Bearer KEY``. Keys are required on every ``/v1`` route when the server binds beyond loopback
(it refuses to start with none) or with ``--require-keys``; on loopback without that, a
request without a key is anonymous. A job belongs to the key that made it: another key (or
none) gets 404 for it. 401 without a valid key, 429 past a key's quota, both in the
`ErrorResponse` shape. The request log names the key, never shows it.
"""

import ipaddress
import socket
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.concurrency import run_in_threadpool

from .errors import ServiceError
from .store import ANONYMOUS, Caller

__all__ = ["bearer", "caller", "loopback"]

bearer = HTTPBearer(auto_error=False, scheme_name="key",
                    description="An API key from `toldesign keys add NAME`")


def unauthorized(message: str) -> ServiceError:
    return ServiceError(401, "unauthorized", message, headers={"WWW-Authenticate": "Bearer"})


async def caller(request: Request, credentials: Annotated[
        HTTPAuthorizationCredentials | None, Depends(bearer)]) -> Caller:
    """The request's caller (a dependency of every /v1 route), named in its log line."""
    state = request.app.state.toldesign
    if credentials is None:
        if state.keys_required:
            raise unauthorized("this service needs an API key: send it as "
                               "`Authorization: Bearer KEY` (toldesign keys add NAME makes "
                               "one)")
        found = ANONYMOUS
    else:
        found = await run_in_threadpool(state.store.caller, credentials.credentials)
        if found is None:
            raise unauthorized("the API key is not valid (unknown, or removed)")
    request.scope.setdefault("toldesign", {})["key"] = found.name
    return found


def loopback(host: str) -> bool:
    """Whether every address `host` names is a loopback one (127.0.0.0/8, ::1): only then
    may a server run without keys. Raises socket.gaierror for a name that resolves to
    nothing."""
    infos = socket.getaddrinfo(host, None, type=socket.SOCK_STREAM)
    return all(ipaddress.ip_address(info[4][0].split("%")[0]).is_loopback for info in infos)
