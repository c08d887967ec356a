"""The service's own response models, beside the results' (`model.responses`): jobs and
health. The OpenAPI document states them; the answers are checked against it (schemathesis)."""

from typing import Any, Literal

from pydantic import BaseModel

from ...model.responses import ProofResponse, SolutionResponse
from .errors import ErrorResponse

__all__ = ["EnvelopeBounds", "HealthResponse", "JobResponse", "Progress", "StudyResponse"]

STATUSES = ("queued", "running", "done", "failed", "cancelled", "interrupted")
Status = Literal[STATUSES]


class EnvelopeBounds(BaseModel):
    """A proof's search on one envelope so far: its leaf boxes and both bounds."""

    envelope: int
    boxes: int
    upper: float | None
    lower: float | None


class Progress(BaseModel):
    """How far a job has gone: `done` of `total` (samples, rounds, points; a proof's
    seconds of its budget) at `stage`; a proof's also its boxes and bounds: `upper` the
    largest upper bound and `lower` the largest lower bound over its envelopes (so the
    largest utilisation is between them), and each envelope's."""

    stage: str
    done: int
    total: int
    boxes: int | None = None
    upper: float | None = None
    lower: float | None = None
    envelopes: list[EnvelopeBounds] | None = None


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
    command: Literal["solve", "study", "prove"]
    options: dict[str, Any]
    status: Status
    created: float
    started: float | None
    finished: float | None
    worker_pid: int | None
    progress: Progress | None
    result: SolutionResponse | StudyResponse | ProofResponse | None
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
