"""Every answer that is not a result, in one shape (`ErrorResponse`), and the request log.

A `ServiceError` carries its status, its kind, a one-line message naming the field, and
pydantic-style locations (``detail[].loc``: ``["body", "envelopes", 0, ...]``, ``["query",
"samples"]``, a study's ``["body", "points", 3, "extends"]``). A bug is logged with an id,
and a traceback, under that id, which its 500 names; never a traceback in a body.
"""

import json
import logging
import re
import time
import uuid
from typing import Literal

from fastapi.responses import JSONResponse
from pydantic import BaseModel

__all__ = ["ErrorLocation", "ErrorResponse", "ServiceError", "field_path", "internal",
           "log_event", "refused", "worker_error"]

log = logging.getLogger("toldesign.service")

Kind = Literal["input", "infeasible", "unbounded", "solver", "too-large", "time-limit",
               "not-found", "too-many-jobs", "unsupported-media-type", "internal",
               "unauthorized", "quota", "method-not-allowed", "body-timeout", "interrupted",
               "unavailable"]


class ErrorLocation(BaseModel):
    loc: list[str | int]
    msg: str
    type: str


class ErrorResponse(BaseModel):
    """Every answer that is not a result: `error` says which kind, `message` says what."""

    error: Kind
    message: str
    detail: list[ErrorLocation] = []
    id: str | None = None  # an internal error's, as logged


class ServiceError(Exception):
    def __init__(self, status: int, error: str, message: str, detail=(), id=None,
                 headers: dict | None = None):
        super().__init__(message)
        self.status, self.error, self.message = status, error, message
        self.detail, self.id, self.headers = list(detail), id, headers

    def body(self) -> dict:
        return ErrorResponse(error=self.error, message=self.message, detail=self.detail,
                             id=self.id).model_dump()

    def response(self) -> JSONResponse:
        return JSONResponse(self.body(), status_code=self.status, headers=self.headers)


POINT = re.compile(r"^point (\d+) \(.*\): (.*)$", re.DOTALL)  # the last "): " ends the label


def field_path(field: str) -> list[str | int]:
    """A field's location: ``envelopes[0].radius`` -> ["envelopes", 0, "radius"]; a study
    point's ``point 3 (robot.tool.xyz[2] = "1 m"): extends`` -> ["points", 3, "extends"]."""
    point = POINT.match(field)
    if point:
        return ["points", int(point.group(1)), *field_path(point.group(2))]
    out: list[str | int] = []
    for part in field.replace("[", ".[").split("."):
        if part.startswith("[") and part.endswith("]"):
            inner = part[1:-1]
            out.append(int(inner) if inner.isdigit() else inner)
        elif part:
            out.append(part)
    return out


def refused(field: str, message: str, kind: str = "input", status: int = 422,
            where: str = "body") -> ServiceError:
    """A refused input: 422 naming `field` (in the body, or `where` "query")."""
    loc = [where, *field_path(field)] if field else [where]
    return ServiceError(status, kind, f"{field}: {message}" if field else message,
                        [{"loc": loc, "msg": message, "type": kind}])


def log_event(**fields) -> None:
    """One JSON line on the request log (logger ``toldesign.service``)."""
    log.info(json.dumps({"time": round(time.time(), 3), **fields}, default=str))


def internal(exc_text: str, traceback_text: str = "") -> ServiceError:
    """A bug: logged with an id (and its traceback) that the 500 names."""
    key = uuid.uuid4().hex[:12]
    log_event(event="internal-error", id=key, error=exc_text, traceback=traceback_text)
    return ServiceError(500, "internal", f"internal error {key}: please report it with this "
                                         "id (the server's log holds the details)", id=key)


STATUS = {"input": 422, "infeasible": 422, "unbounded": 422, "solver": 422}


def worker_error(out: dict) -> ServiceError:
    """A worker's answer that is no result (`workers.run`): its ServiceError, the field
    located in the query (an option) or the body; an internal one logged."""
    from .. import workers

    if "error" not in out:
        return internal(out.get("internal", "?"), out.get("traceback", ""))
    field = out.get("field") or ""
    head = field.split(" ")[0]
    query = set(workers.PARAMETERS.values()) | {"name", "problem"}
    loc = ["query", *field_path(head)] if head in query else ["body", *field_path(field)]
    detail = [{"loc": loc, "msg": out["message"], "type": out["error"]}] if field else []
    return ServiceError(STATUS[out["error"]], out["error"], out["message"], detail)
