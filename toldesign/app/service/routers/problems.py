"""``GET /v1/problems`` (``toldesign list --json``) and ``GET /v1/problems/{name}``: a
bundled problem's tables as JSON, ``extends`` resolved and a URDF inline, which every POST
takes as it is (or name it: ``?problem=NAME``)."""

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Request
from fastapi import Path as InPath
from fastapi.responses import JSONResponse, Response

from ....model import bundled, loader
from ....model.responses import ProblemListResponse
from ..errors import ErrorResponse, ServiceError
from ..keys import caller as caller_of
from ..state import state_of
from .common import ERRORS, Unknown

__all__ = ["router"]

router = APIRouter(prefix="/v1", dependencies=[Depends(caller_of), Unknown])
LIST_SECONDS = 120.0  # building every bundled robot, once: not held to --solve-seconds


@router.get("/problems", response_model=ProblemListResponse,
            responses={401: ERRORS[401], 500: ERRORS[500], 503: ERRORS[503]},
            summary="The bundled problems (toldesign list --json)")
async def problems(request: Request):
    state = state_of(request)
    if state.problems is None:  # every bundled robot built: a worker's work, once
        state.problems = (await state.run("list", {}, {}, LIST_SECONDS)).body
    return Response(state.problems, media_type="application/json")


@router.get("/problems/{name}", response_model=dict[str, Any],
            responses={401: ERRORS[401],
                       404: {"model": ErrorResponse, "description": "no such problem"},
                       500: ERRORS[500]},
            summary="A bundled problem as JSON, `extends` resolved and a URDF inline, "
                    "which the POST endpoints take as it is")
async def problem(name: Annotated[str, InPath(max_length=200)]):
    path = bundled.bundled_problems().get(name)
    if path is None:
        raise ServiceError(404, "not-found", f"no bundled problem {name!r}; GET "
                                             "/v1/problems lists them")
    return JSONResponse(loader.self_contained(path))
