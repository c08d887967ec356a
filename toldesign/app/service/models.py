"""The service's own response models, beside the results' (`model.responses`): jobs and
health. The OpenAPI document states them; the answers are checked against it (schemathesis)."""

from typing import Any, Literal

from pydantic import BaseModel

from ...model.responses import SolutionResponse
from .errors import ErrorResponse

__all__ = ["HealthResponse", "JobResponse", "Progress", "StudyResponse"]

STATUSES = ("queued", "running", "done", "failed", "cancelled", "interrupted")
Status = Literal[STATUSES]


class Progress(BaseModel):
    stage: str
    done: int
    total: int


class StudyResponse(BaseModel):
    """A study job's result: what `toldesign study` writes to results.json (one row per
    point and result: inputs in SI, group tolerances, cost, utilisations, active envelope,
    status, error, time). While the job runs, and once it is cancelled or interrupted, the
    rows of the points finished so far."""

    study: str | None
    title: str
    problem: str
    options: dict[str, Any]
    swept: list[str]
    points: int
    failed: int
    rows: list[dict[str, Any]]


class JobResponse(BaseModel):
    id: str
    command: Literal["solve", "study"]
    options: dict[str, Any]
    status: Status
    created: float
    started: float | None
    finished: float | None
    worker_pid: int | None
    progress: Progress | None
    result: SolutionResponse | StudyResponse | None
    error: ErrorResponse | None


class JobsHealth(BaseModel):
    count: int
    max_jobs: int
    max_age_seconds: float
    queued: int
    running: int
    done: int
    failed: int
    cancelled: int
    interrupted: int


class Limits(BaseModel):
    max_body_bytes: int
    max_samples: int
    max_joints: int
    max_envelopes: int
    max_study_points: int
    solve_seconds: float
    job_seconds: float
    body_seconds: float


class WorkersHealth(BaseModel):
    """What runs the work: the local pool's processes as they are (alive: started and
    answering; busy: running a task; restarts: replaced after they died, a cancel or a time
    limit), or the Dask cluster's workers."""

    kind: Literal["local", "cluster"]
    workers: int  # asked for (local), or the cluster's worker threads
    alive: int
    busy: int
    queued: int  # tasks waiting for a worker
    restarts: int
    scheduler: str | None


class HealthResponse(BaseModel):
    """`ok` when the store answers and at least one worker is alive; else `degraded` (503);
    `version` is the package's, as `toldesign --version` and a report's footer say it."""

    status: Literal["ok", "degraded"]
    version: str
    workers: int  # alive
    pool: WorkersHealth
    store: Literal["sqlite", "postgresql", "other"]
    keys: Literal["required", "optional"]
    limits: Limits
    jobs: JobsHealth
