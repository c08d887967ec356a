"""One JSON line per request on stderr (logger ``toldesign.service``), its metrics, and the
last line of defence: an exception escaping a route becomes a 500 `ErrorResponse` naming a
logged id. Not an error of the server's, and so logged without a traceback: a client that
went away before its body arrived (status 499, as nginx logs it) and a request still
running when the server stopped past its grace period."""

import asyncio
import time
import traceback
import uuid

from starlette.requests import ClientDisconnect

from .bodies import ClientGone
from .errors import internal, log_event

__all__ = ["RequestLog"]

GONE = 499  # the client closed the connection (nginx's code: no response was sent)


class RequestLog:
    """Pure ASGI middleware around the app."""

    def __init__(self, app, metrics):
        self.app, self.metrics = app, metrics

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        start, state = time.perf_counter(), {"status": None}
        request_id = uuid.uuid4().hex[:12]
        found = scope.setdefault("toldesign", {})
        event = None

        async def sending(message):
            if message["type"] == "http.response.start":
                state["status"] = message["status"]
                message.setdefault("headers", []).append((b"x-request-id",
                                                          request_id.encode()))
            await send(message)

        try:
            await self.app(scope, receive, sending)
        except (ClientGone, ClientDisconnect):
            state["status"], event = GONE, "client-disconnected"
        except asyncio.CancelledError:
            event = "stopped-with-the-server"
            raise
        except Exception as exc:
            error = internal(f"{type(exc).__name__}: {exc}", traceback.format_exc())
            if state["status"] is None:
                await error.response()(scope, receive, sending)
        finally:
            seconds = time.perf_counter() - start
            route = scope.get("route")
            template = getattr(route, "path", None) or (
                "/static-offline-docs" if scope["path"].startswith("/static-offline-docs")
                else "unmatched")
            client = scope.get("client")
            fields = {"request": request_id, "method": scope["method"], "path": scope["path"],
                      "query": scope.get("query_string", b"").decode("latin-1"),
                      "status": state["status"], "ms": round(1e3 * seconds, 2),
                      "client": f"{client[0]}:{client[1]}" if client else None,
                      "key": found.get("key")}
            if event is not None:
                fields["event"] = event
            log_event(**fields)
            self.metrics.observe(template, scope["method"], state["status"] or "none", seconds)
