"""``/v1/jobs``: solves, certified solves and design studies as jobs in the store.

``POST`` checks the job whole (its body, its options, its points) and answers 202 with the
job and its ``Location`` at once; any server sharing the store may run it. ``GET`` shows its
status, progress and result (a study's rows as its points finish); ``DELETE`` cancels a
queued or running job (the server running it stops its worker) and drops a finished one.
A job is its key's: through another key (or none) it is not found.
"""

import asyncio
from typing import Annotated, Literal

from fastapi import APIRouter, Depends, Query, Request
from fastapi import Path as InPath
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool

from .. import bodies
from ..errors import ErrorResponse, ServiceError, refused
from ..keys import caller as caller_of
from ..models import JobResponse
from ..state import state_of
from ..store import DELETED, Caller, QuotaReached, StoreFull
from .common import ERRORS, JOB_BODY, Name, Samples, Semantics, Unknown, bundled, named

__all__ = ["JOB_ERRORS", "queued", "router"]

router = APIRouter(prefix="/v1", dependencies=[Depends(caller_of), Unknown])
Who = Annotated[Caller, Depends(caller_of)]
JobId = Annotated[str, InPath(max_length=64)]
JOB_ERRORS = {**ERRORS, 429: {"model": ErrorResponse,
                              "description": "the job store is full, or past the key's quota"}}
NOT_FOUND = {404: {"model": ErrorResponse, "description": "no such job of this key's"}}


@router.post("/jobs", response_model=JobResponse, status_code=202,
             responses=JOB_ERRORS, openapi_extra=JOB_BODY,
             summary="Start a solve, a certified solve or a design study as a job")
async def create_job(request: Request, who: Who,
                     command: Annotated[Literal["solve", "study"], Query(
                         description="solve: the body is a problem (or ?problem=NAME); "
                                     "study: the body is a study (toldesign study's file: "
                                     "`problem` the problem's tables or a bundled name), its "
                                     "points solved one after the other")] = "solve",
                     semantics: Semantics | None = None, certify: bool = False,
                     samples: Samples = None, name: Name = None, problem: bundled = None):
    state = state_of(request)
    settings = state.settings
    header = None
    if command == "study":
        given = [k for k, v in (("semantics", semantics), ("certify", certify),
                                ("samples", samples), ("name", name),
                                ("problem", problem)) if v]
        if given:
            raise refused(given[0], "a study says its own options (semantics, certify, its "
                                    "problem and any field of its points) in its body",
                          where="query")
        body = await bodies.read_body(request, settings)
        data = bodies.parse(body, request.headers.get("content-type", "application/json"))
        # every point validated off the event loop (1000 small points: about 2 s)
        study = await asyncio.to_thread(bodies.study, data, len(body), settings, who)
        options = {"points": len(study.points)}
        header = {"study": None, "title": study.spec.title, "problem": study.name,
                  "options": study.options, "swept": study.swept,
                  "points": len(study.points)}
    else:
        data = await bodies.problem(request, settings, samples, who, problem)
        bodies.job_options_checked(data, semantics, certify, samples)
        options = {"semantics": semantics, "certify": certify, "samples": samples,
                   "name": named(name, problem)}
    return await queued(request, who, command, options, data, header)


async def queued(request: Request, who: Caller, command: str, options: dict, data: dict,
                 header: dict | None = None) -> JSONResponse:
    """The job added to the store (queued; any server sharing it may run it): its 202 and
    ``Location``, or a 429 when the store is full or the key is at its quota."""
    state = state_of(request)
    settings = state.settings
    try:
        job = await run_in_threadpool(state.store.add_job, who, command, options, data, header,
                                      settings.max_jobs, settings.job_age_seconds)
    except QuotaReached:
        raise ServiceError(429, "quota", f"key {who.name!r} has {who.max_jobs} jobs queued "
                                         "or running, its quota (toldesign keys add "
                                         "--max-jobs): try again once one has finished") \
            from None
    except StoreFull:
        raise ServiceError(429, "too-many-jobs", f"{settings.max_jobs} jobs are queued or "
                                                 "running, this service's cap (--max-jobs, "
                                                 "TOLDESIGN_MAX_JOBS): try again later") \
            from None
    state.runner.wake()
    return JSONResponse(job, status_code=202, headers={"Location": f"/v1/jobs/{job['id']}"})


def _found(found, job_id: str, request: Request) -> dict:
    if found == DELETED:
        raise ServiceError(404, "not-found", f"job {job_id!r} was deleted (DELETE "
                                             f"/v1/jobs/{job_id})")
    if found is None:
        age = state_of(request).settings.job_age_seconds
        raise ServiceError(404, "not-found", f"no job {job_id!r} of this key's (a finished "
                                             f"job is kept {age:g} s after it finished)")
    return found


@router.get("/jobs/{job_id}", response_model=JobResponse, responses={**ERRORS, **NOT_FOUND},
            summary="A job's status, progress and, once done, its result")
async def get_job(request: Request, who: Who, job_id: JobId):
    found = await run_in_threadpool(state_of(request).store.job, job_id, who)
    return JSONResponse(_found(found, job_id, request))


@router.delete("/jobs/{job_id}", response_model=JobResponse,
               responses={**ERRORS, **NOT_FOUND},
               summary="Cancel a job (its worker is stopped, by whichever server runs it); a "
                       "finished one is dropped")
async def delete_job(request: Request, who: Who, job_id: JobId):
    state = state_of(request)
    found = await run_in_threadpool(state.store.cancel, job_id, who)
    state.runner.wake()  # if this server runs it, its worker stops now
    return JSONResponse(_found(found, job_id, request))
