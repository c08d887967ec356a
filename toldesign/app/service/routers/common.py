"""What the routers share: the query parameters, the documented bodies and errors, and the
refusal of a query parameter no route takes (a misspelt ``certfy=true`` would otherwise be
ignored and the answer silently not what was asked)."""

from typing import Annotated, Literal

from fastapi import Depends, Query, Request

from ....model.semantics import SEMANTICS
from ..errors import ErrorResponse, ServiceError

__all__ = ["BODY", "ERRORS", "JOB_BODY", "SYNC_ERRORS", "Name", "Samples", "Semantics",
           "Tolerances", "Unknown", "bundled", "named"]

BODY = {"requestBody": {"required": False, "description": "The problem (or none, with "
                                                          "?problem=NAME)", "content": {
    "application/json": {"schema": {"$ref": "#/components/schemas/ProblemFile"}},
    "application/toml": {"schema": {"type": "string",
                                    "description": "a problem file's TOML text"}}}}}
JOB_BODY = {"requestBody": {"required": False, "content": {
    "application/json": {"schema": {"anyOf": [{"$ref": "#/components/schemas/ProblemFile"},
                                              {"$ref": "#/components/schemas/StudyFile"}]}},
    "application/toml": {"schema": {"type": "string",
                                    "description": "a problem file's TOML text (a solve), "
                                                   "or a study file's (a study)"}}}}}


def _error(text: str) -> dict:
    return {"model": ErrorResponse, "description": text}


ERRORS = {401: _error("no valid API key (Authorization: Bearer KEY)"),
          408: _error("the body did not arrive within --body-seconds"),
          413: _error("the body is over its size cap"), 415: _error("neither JSON nor TOML"),
          422: _error("bad input, a cap passed, an infeasible or unbounded problem"),
          429: _error("past the key's quota"),
          500: _error("an internal error, logged with the id the body names"),
          503: _error("the solve passed its time limit, or the server is stopping")}
SYNC_ERRORS = ERRORS

Semantics = Literal[SEMANTICS]
Tolerances = Annotated[list[str], Query(description="A joint tolerance JOINT=VALUE, e.g. "
                                                    "q1=0.5mm (repeat for each joint; bare "
                                                    "numbers: m, rad); joints not given are "
                                                    "exact", max_length=256)]
Samples = Annotated[int | None, Query(ge=1, description="Sample this many configurations "
                                                        "instead of workspace.samples")]
Name = Annotated[str | None, Query(max_length=200, description="The problem's name in the "
                                                               "answer (the CLI's: the "
                                                               "file's stem; default: the "
                                                               "bundled problem's, else "
                                                               "`problem`)")]
bundled = Annotated[str | None, Query(max_length=200, description="A bundled problem's name "
                                                                  "(GET /v1/problems), "
                                                                  "instead of a body")]


def named(name: str | None, problem: str | None) -> str:
    """The answer's problem name: as given, else the bundled problem's, else `problem`."""
    return name or problem or "problem"


async def _known_query(request: Request) -> None:
    """422 naming every query parameter the route's OpenAPI operation does not state."""
    route = request.scope.get("route")
    state = request.app.state.toldesign
    key = (request.method, getattr(route, "path", ""))
    if key not in state.query_names:
        operation = request.app.openapi().get("paths", {}).get(key[1], {}).get(
            key[0].lower(), {})
        state.query_names[key] = {p["name"] for p in operation.get("parameters", [])
                                  if p.get("in") == "query"}
    allowed = state.query_names[key]
    unknown = [k for k in dict.fromkeys(request.query_params.keys()) if k not in allowed]
    if unknown:
        listed = ", ".join(unknown)
        takes = ", ".join(sorted(allowed)) or "none"
        raise ServiceError(422, "input", f"{listed}: unknown query parameter"
                                         f"{'s' if len(unknown) > 1 else ''} (this route "
                                         f"takes: {takes})",
                           [{"loc": ["query", k], "msg": "unknown query parameter",
                             "type": "input"} for k in unknown])


Unknown = Depends(_known_query)
