"""``POST /v1/prove``: `toldesign prove --json` as a job in the store.

A proof runs for its budget (seconds), far longer than a synchronous request may: it is a
job, answered 202 with its ``Location`` at once, polled with ``GET /v1/jobs/{id}`` (its
progress: the seconds of the budget, the leaf boxes and both bounds of every envelope) and
cancelled with ``DELETE``, as the solve jobs of ``/v1/jobs``. What the worker would refuse
is refused before the 202, naming the field: a semantics other than worst-case (`paper`
and `abs-bound` are defined on the linearised errors, `statistical` is no worst case), a
task-space workspace (its joint box would overstate it), malformed tolerances, and a
budget the job could not finish within (--job-seconds).
"""

from typing import Annotated

from fastapi import APIRouter, Depends, Query, Request

from ....errors import InputError
from ....model.schema import ProblemFile
from ....model.tolerances import parse_assignments
from .. import bodies
from ..errors import refused
from ..keys import caller as caller_of
from ..models import JobResponse
from ..state import state_of
from ..store import Caller
from .common import BODY, Name, Semantics, Tolerances, Unknown, bundled, named
from .jobs import JOB_ERRORS, queued

__all__ = ["router"]

router = APIRouter(prefix="/v1", dependencies=[Depends(caller_of), Unknown])
Who = Annotated[Caller, Depends(caller_of)]
DEFAULT_BUDGET = 60.0  # as `toldesign prove`'s
MAX_BUDGET = 7 * 86400.0  # the query's own bound; the service's is --job-seconds

Budget = Annotated[float | None, Query(gt=0, le=MAX_BUDGET, description=(
    "Seconds for all the envelopes together, at most --job-seconds (the job's limit, "
    "which its build counts against too); default 60 s, or half the limit if less"))]
Gap = Annotated[float, Query(gt=0, le=1, description=(
    "Stop when each upper bound is within this fraction of its lower bound"))]


@router.post("/prove", response_model=JobResponse, status_code=202,
             responses=JOB_ERRORS, openapi_extra=BODY,
             summary="Prove bounds over the whole joint and error boxes, as a job "
                     "(toldesign prove --json)")
async def prove(request: Request, who: Who, t: Tolerances = (), budget: Budget = None,
                gap: Gap = 1e-3, semantics: Semantics = "worst-case", name: Name = None,
                problem: bundled = None):
    state = state_of(request)
    settings = state.settings
    data = await bodies.problem(request, settings, None, who, problem)
    if budget is None:
        budget = min(DEFAULT_BUDGET, settings.job_seconds / 2)
    checked(data, list(t), budget, semantics, settings.job_seconds)
    options = {"t": list(t), "budget": budget, "gap": gap, "semantics": semantics,
               "name": named(name, problem)}
    return await queued(request, who, "prove", options, data)


def checked(data: dict, t: list[str], budget: float, semantics: str,
            job_seconds: float) -> None:
    """Refuse, naming the field, what `Problem.prove` would refuse once the job ran (the
    joints' names are the worker's to check: a URDF's are known once it is read)."""
    if semantics != "worst-case":
        why = ("is no worst case: its joint errors are random" if semantics == "statistical"
               else "is defined on the linearised errors J dq, not the exact kinematics")
        raise refused("semantics", f"prove bounds the worst case through fk(q + dq); the "
                                   f"{semantics} semantics {why}", where="query")
    if budget > job_seconds:
        raise refused("budget", f"{budget:g} s is more than {job_seconds:g} s, this "
                                "service's limit on a job's run (--job-seconds, "
                                "TOLDESIGN_JOB_SECONDS)", where="query")
    try:
        parse_assignments(t, "t")
    except InputError as exc:
        raise refused(exc.field, exc.message, where="query") from None
    if ProblemFile.model_validate(data).workspace.task is not None:
        raise refused("workspace", "prove bounds a joint box or listed configurations; a "
                                   "task-space workspace (poses solved by IK) is not proved: "
                                   "its joint box would overstate it")
