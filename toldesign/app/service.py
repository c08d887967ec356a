"""`toldesign serve`: the HTTP service (FastAPI on uvicorn), its limits and its jobs.

Each request's problem arrives as JSON (the problem file's schema, `ProblemFile`) or as TOML
text (``Content-Type: application/toml``); it is parsed, refused if it names a file
(`extends`, `robot.urdf`), validated and held to the limits here, on the event loop (all
cheap), then sent as plain data to a worker process (`workers.run`, a pebble process pool),
which builds the problem, runs the command and answers the JSON text the CLI's ``--json``
prints. A synchronous solve over its time limit has its worker stopped and answers 503; a
job (`/v1/jobs`) runs under its own, longer limit and can be cancelled, which stops its
worker too. Every response that is not a result is an `ErrorResponse`; every request is one
JSON line on stderr (logger ``toldesign.service``); an internal error is logged with an id
that its 500 names, never with a traceback in the body.
"""

import asyncio
import contextlib
import json
import logging
import multiprocessing
import os
import sys
import threading
import time
import tomllib
import uuid
from dataclasses import asdict, dataclass, fields
from typing import Annotated, Any, Literal

from fastapi import FastAPI, Query, Request
from fastapi import Path as InPath
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, ValidationError

from ..model import bundled, loader, task_specs
from ..model.responses import (
    AnalysisResponse,
    CapabilityResponse,
    DomainResponse,
    ParetoResponse,
    ProblemListResponse,
    SolutionResponse,
    UtilisationMapResponse,
    ValidationResponse,
)
from ..model.schema import ProblemFile
from ..model.semantics import SEMANTICS
from ..model.study import StudyFile
from . import workers
from .jobs import ACTIVE, Job, JobStore, StoreFull

__all__ = ["Settings", "create_app", "serve"]

log = logging.getLogger("toldesign.service")


@dataclass(frozen=True)
class Settings:
    """The service's limits; `from_env` reads each from ``TOLDESIGN_<NAME>`` (upper case;
    the workers from TOLDESIGN_SERVICE_WORKERS)."""

    workers: int = max(1, os.cpu_count() or 1)
    max_body_bytes: int = loader.MAX_FILE_BYTES  # 1 MiB, as a problem file
    max_samples: int = 1_000_000
    max_joints: int = 32
    max_envelopes: int = 64
    max_study_points: int = 1000  # a study job's points
    solve_seconds: float = 60.0  # a synchronous request's solve (not its wait in the queue)
    job_seconds: float = 3600.0  # a job's run
    max_jobs: int = 1000
    job_age_seconds: float = 3600.0  # a finished job is kept this long

    @classmethod
    def from_env(cls, environ=os.environ, **given) -> "Settings":
        values = {}
        for f in fields(cls):
            text = environ.get(_variable(f.name))
            if given.get(f.name) is not None:
                values[f.name] = given[f.name]
            elif text:
                kind = int if f.type in (int, "int") else float
                try:
                    values[f.name] = kind(text)
                except ValueError:
                    raise ValueError(f"{_variable(f.name)}={text!r} is not a number") \
                        from None
        return cls(**values)

    def limits(self) -> dict:
        return {"max_joints": self.max_joints}


def _variable(field: str) -> str:
    """A setting's environment variable: TOLDESIGN_<NAME>; the worker processes' count is
    TOLDESIGN_SERVICE_WORKERS (TOLDESIGN_WORKERS is the kernels' threads, in every command)."""
    return "TOLDESIGN_SERVICE_WORKERS" if field == "workers" else f"TOLDESIGN_{field.upper()}"


# --- the response models beside the results' (responses.py) --------------------------------

class ErrorLocation(BaseModel):
    loc: list[str | int]
    msg: str
    type: str


class ErrorResponse(BaseModel):
    """Every answer that is not a result: `error` says which kind, `message` says what."""

    error: Literal["input", "infeasible", "unbounded", "solver", "too-large", "time-limit",
                   "not-found", "too-many-jobs", "unsupported-media-type", "internal"]
    message: str
    detail: list[ErrorLocation] = []
    id: str | None = None  # an internal error's, as logged


class Progress(BaseModel):
    stage: str
    done: int
    total: int


class StudyResponse(BaseModel):
    """A study job's result: what `toldesign study` writes to results.json (one row per
    point and result: inputs in SI, group tolerances, cost, utilisations, active envelope,
    status, error, time)."""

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
    status: Literal["queued", "running", "done", "failed", "cancelled"]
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


class Limits(BaseModel):
    max_body_bytes: int
    max_samples: int
    max_joints: int
    max_envelopes: int
    max_study_points: int
    solve_seconds: float
    job_seconds: float


class HealthResponse(BaseModel):
    status: Literal["ok"]
    workers: int
    limits: Limits
    jobs: JobsHealth


class ServiceError(Exception):
    def __init__(self, status: int, error: str, message: str, detail=(), id=None):
        super().__init__(message)
        self.status, self.error, self.message = status, error, message
        self.detail, self.id = list(detail), id

    def response(self) -> JSONResponse:
        body = ErrorResponse(error=self.error, message=self.message, detail=self.detail,
                             id=self.id)
        return JSONResponse(body.model_dump(), status_code=self.status)


def _refused(field: str, message: str, kind: str = "input", status: int = 422) -> ServiceError:
    loc = ["body", *_path(field)] if field else ["body"]
    return ServiceError(status, kind, f"{field}: {message}" if field else message,
                        [{"loc": loc, "msg": message, "type": kind}])


def _path(field: str) -> list[str | int]:
    out: list[str | int] = []
    for part in field.replace("[", ".[").split("."):
        if part.startswith("[") and part.endswith("]"):
            inner = part[1:-1]
            out.append(int(inner) if inner.isdigit() else inner)
        elif part:
            out.append(part)
    return out


# --- the request log and the last line of defence ------------------------------------------

def _log(**fields) -> None:
    log.info(json.dumps({"time": round(time.time(), 3), **fields}, default=str))


def _internal(exc_text: str, traceback_text: str = "") -> ServiceError:
    """A bug: logged with an id (and its traceback) that the 500 names."""
    key = uuid.uuid4().hex[:12]
    _log(event="internal-error", id=key, error=exc_text, traceback=traceback_text)
    return ServiceError(500, "internal", f"internal error {key}: please report it with this "
                                         "id (the server's log holds the details)", id=key)


class RequestLog:
    """Pure ASGI: one JSON line per request; an exception escaping a route becomes a 500
    `ErrorResponse` naming a logged id."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        start, state = time.perf_counter(), {"status": None}
        request_id = uuid.uuid4().hex[:12]

        async def sending(message):
            if message["type"] == "http.response.start":
                state["status"] = message["status"]
                message.setdefault("headers", []).append((b"x-request-id",
                                                          request_id.encode()))
            await send(message)

        try:
            await self.app(scope, receive, sending)
        except Exception as exc:
            import traceback

            error = _internal(f"{type(exc).__name__}: {exc}", traceback.format_exc())
            if state["status"] is None:
                await error.response()(scope, receive, sending)
        finally:
            client = scope.get("client")
            _log(request=request_id, method=scope["method"], path=scope["path"],
                 query=scope.get("query_string", b"").decode("latin-1"),
                 status=state["status"], ms=round(1e3 * (time.perf_counter() - start), 2),
                 client=f"{client[0]}:{client[1]}" if client else None)


# --- the request's problem -------------------------------------------------------------------

TOML_TYPES = ("application/toml", "text/toml", "application/x-toml")


async def _body(request: Request, cap: int) -> bytes:
    length = request.headers.get("content-length")
    too_large = ServiceError(413, "too-large", f"the body is larger than {cap:,} bytes, this "
                                               "service's cap (--max-body-bytes, "
                                               "TOLDESIGN_MAX_BODY_BYTES)")
    if length is not None and length.isdigit() and int(length) > cap:
        raise too_large
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > cap:
            raise too_large
        chunks.append(chunk)
    return b"".join(chunks)


def _parse(body: bytes, content_type: str) -> dict:
    kind = content_type.split(";")[0].strip().lower()
    if kind in TOML_TYPES:
        try:
            data = tomllib.loads(body.decode("utf-8").removeprefix("\ufeff"))
        except UnicodeDecodeError:
            raise _refused("", "the TOML body is not UTF-8 text") from None
        except tomllib.TOMLDecodeError as exc:
            raise _refused("", f"invalid TOML: {exc}") from None
        except RecursionError:
            raise _refused("", "invalid TOML: nested too deeply to read") from None
    elif kind in ("application/json", "") or kind.endswith("+json"):
        try:
            data = json.loads(body)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise _refused("", f"invalid JSON: {exc}") from None
        except RecursionError:
            raise _refused("", "invalid JSON: nested too deeply to read") from None
    else:
        raise ServiceError(415, "unsupported-media-type",
                           f"the body must be a problem as JSON (application/json) or TOML "
                           f"(application/toml), not {kind}")
    if not isinstance(data, dict):
        raise _refused("", f"the body must be a problem (a JSON object), not "
                           f"{type(data).__name__}")
    return data


def _no_files(data: dict) -> None:
    """No request may make the server read a file: `extends` and a URDF path are refused."""
    if "extends" in data:
        raise _refused("extends", "a problem sent to the service can name no file: send the "
                                  "whole problem (GET /v1/problems/{name} gives a bundled one "
                                  "with `extends` resolved)")
    robot = data.get("robot")
    if isinstance(robot, dict) and "urdf" in robot:
        raise _refused("robot.urdf", "a problem sent to the service can name no file: send "
                                     "the URDF's XML itself as robot.urdf_text")
    workspace = data.get("workspace")
    for kind in ("poses", "trajectory"):  # CSV tables: inline only
        table = workspace.get(kind) if isinstance(workspace, dict) else None
        if isinstance(table, dict) and "file" in table:
            raise _refused(f"workspace.{kind}.file", "a problem sent to the service can name "
                                                     "no file: send the table as `csv` text, "
                                                     "or `columns` and `rows`")


def _validated(data: dict) -> ProblemFile:
    try:
        return ProblemFile.model_validate(data)
    except ValidationError as exc:
        first = loader._first_error(exc, "")
        detail = [{"loc": ["body", *e["loc"]], "msg": e["msg"], "type": e["type"]}
                  for e in exc.errors(include_url=False)]
        raise ServiceError(422, "input", str(first), detail) from None
    except RecursionError:
        raise _refused("", "the problem is nested too deeply to read") from None


def _held_to_limits(spec: ProblemFile, settings: Settings, samples: int | None) -> None:
    def over(field: str, count: int, cap: int, what: str, flag: str):
        if count > cap:
            raise _refused(field, f"{count:,} {what} is more than {cap:,}, this service's cap "
                                  f"(--{flag}, TOLDESIGN_{flag.upper().replace('-', '_')})")

    if spec.workspace.task is not None:  # poses x the branches they may resolve to
        from ..errors import InputError

        try:
            field, count, what = task_specs.at_most(spec.workspace, samples)
        except InputError as exc:  # a path that cannot be made: named as the loader does
            raise _refused(exc.field, exc.message) from None
        over(field, count, settings.max_samples, what, "max-samples")
    elif samples is not None:
        over("samples", samples, settings.max_samples, "samples", "max-samples")
    elif spec.workspace.configurations is not None:
        over("workspace.configurations", len(spec.workspace.configurations),
             settings.max_samples, "configurations", "max-samples")
    else:
        over("workspace.samples", spec.workspace.samples or 500, settings.max_samples,
             "samples", "max-samples")
    over("robot.joints", len(spec.robot.joints), settings.max_joints, "joints", "max-joints")
    over("tolerances.geometric", len(spec.tolerances.geometric), settings.max_joints,
         "geometric contributors", "max-joints")
    over("envelopes", len(spec.envelopes), settings.max_envelopes, "envelopes",
         "max-envelopes")


async def _problem(request: Request, settings: Settings, samples: int | None) -> dict:
    data = _parse(await _body(request, settings.max_body_bytes),
                  request.headers.get("content-type", "application/json"))
    _no_files(data)
    _held_to_limits(_validated(data), settings, samples)
    return data


STUDY_BYTES = 64  # a study job's points may hold at most this many bodies' worth of problems


def _study(data: dict, size: int, settings: Settings):
    """The study of a job's body (`size` bytes), every point validated and held to the
    limits (a point that names a file is refused by `build_study`, which reads none without
    a path). Before any point is built: at most `max_study_points` points, and at most
    STUDY_BYTES x `max_body_bytes` of problems in all (each point holds a copy of its
    problem: 1000 points of a 1 MB problem would be 1 GB and minutes of validation)."""
    from ..errors import InputError
    from ..model.study import build_study

    try:
        spec = StudyFile.model_validate(data)
    except ValidationError as exc:
        first = loader._first_error(exc, "")
        raise _refused(first.field, first.message) from None
    except RecursionError:
        raise _refused("", "the study is nested too deeply to read") from None
    count = spec.count()
    if count > settings.max_study_points:
        raise _refused(spec.counted, f"make {count:,} points, more than "
                                     f"{settings.max_study_points:,}, this service's cap "
                                     "(--max-study-points, TOLDESIGN_MAX_STUDY_POINTS)")
    if count * size > STUDY_BYTES * settings.max_body_bytes:
        raise _refused(spec.counted, f"{count:,} points of a {size:,}-byte study would hold "
                                     f"{count * size / 2**20:,.0f} MiB of problems, more than "
                                     f"{STUDY_BYTES} bodies' worth (--max-body-bytes): "
                                     "send fewer points, or run it with toldesign study")

    def limited(k: int, spec: ProblemFile) -> None:
        try:
            _held_to_limits(spec, settings, None)
        except ServiceError as exc:
            exc.message = f"point {k}: {exc.message}"
            raise

    try:
        return build_study(data, check=limited)
    except InputError as exc:
        raise _refused(exc.field, exc.message) from None
    except RecursionError:
        raise _refused("", "the study is nested too deeply to read") from None


STATUS = {"input": 422, "infeasible": 422, "unbounded": 422, "solver": 422}


def _answer(out: dict) -> Response:
    if "ok" in out:
        return Response(out["ok"], media_type="application/json")
    if "error" in out:
        field = out.get("field") or ""
        detail = [{"loc": ["query" if field.split(" ")[0] in QUERY else "body",
                           *_path(field.split(" ")[0])], "msg": out["message"],
                   "type": out["error"]}] if field else []
        raise ServiceError(STATUS[out["error"]], out["error"], out["message"], detail)
    raise _internal(out.get("internal", "?"), out.get("traceback", ""))


QUERY = set(workers.PARAMETERS.values()) | {"name"}


# --- the app ---------------------------------------------------------------------------------

class _State:
    def __init__(self, settings: Settings):
        self.settings = settings
        self.jobs = JobStore(settings.max_jobs, settings.job_age_seconds)
        self.pool = None
        self.progress = None
        self.problems: dict | None = None

    def start(self) -> None:
        from pebble import ProcessPool

        context = multiprocessing.get_context("spawn")
        self.progress = context.Queue()
        self.pool = ProcessPool(max_workers=self.settings.workers,
                                initializer=workers.initialize, initargs=(self.progress,),
                                context=context)
        threading.Thread(target=self._follow, name="job-progress", daemon=True).start()

    def stop(self) -> None:
        if self.pool is not None:
            self.pool.stop()
            self.pool.join(timeout=10)
        if self.progress is not None:
            self.progress.put(None)

    def _follow(self) -> None:
        """The workers' reports on jobs: running (and in which process), progress."""
        while True:
            try:
                report = self.progress.get()
            except (EOFError, OSError, ValueError):
                return
            if report is None:
                return
            job = self.jobs.get(report.get("job", ""))
            if job is None or job.status not in ACTIVE:
                continue
            if report.get("state") == "running":
                job.status, job.worker_pid = "running", report["pid"]
                job.started = report["started"]
            elif "stage" in report:
                job.progress = {k: report[k] for k in ("stage", "done", "total")}

    def submit(self, command: str, data: dict, options: dict, timeout: float,
               job: str | None = None):
        return self.pool.schedule(workers.run, args=(command, data, options,
                                                     self.settings.limits(), job),
                                  timeout=timeout)


def _time_limit(settings: Settings) -> ServiceError:
    return ServiceError(503, "time-limit", f"the solve ran longer than {settings.solve_seconds:g} "
                                           "s, this service's limit for a synchronous request "
                                           "(--solve-seconds, TOLDESIGN_SOLVE_SECONDS): submit "
                                           "it as a job, POST /v1/jobs, and poll "
                                           "GET /v1/jobs/{id}")


async def _run(state: _State, command: str, data: dict, options: dict) -> Response:
    from pebble import ProcessExpired

    future = state.submit(command, data, options, state.settings.solve_seconds)
    try:
        out = await asyncio.wrap_future(future)
    except TimeoutError:
        raise _time_limit(state.settings) from None
    except ProcessExpired as exc:
        raise _internal(f"the worker process ended ({exc})") from None
    return _answer(out)


BODY = {"requestBody": {"required": True, "content": {
    "application/json": {"schema": {"$ref": "#/components/schemas/ProblemFile"}},
    "application/toml": {"schema": {"type": "string",
                                    "description": "a problem file's TOML text"}}}}}
JOB_BODY = {"requestBody": {"required": True, "content": {
    "application/json": {"schema": {"anyOf": [{"$ref": "#/components/schemas/ProblemFile"},
                                              {"$ref": "#/components/schemas/StudyFile"}]}},
    "application/toml": {"schema": {"type": "string",
                                    "description": "a problem file's TOML text (a solve), "
                                                   "or a study file's (a study)"}}}}}
ERRORS = {status: {"model": ErrorResponse, "description": text} for status, text in (
    (413, "the body is over its size cap"), (415, "neither JSON nor TOML"),
    (422, "bad input, a cap passed, an infeasible or unbounded problem"),
    (500, "an internal error, logged with the id the body names"))}
SYNC_ERRORS = {**ERRORS, 503: {"model": ErrorResponse,
                               "description": "the solve passed its time limit"}}

Semantics = Literal[SEMANTICS]
Tolerances = Annotated[list[str], Query(description="A joint tolerance JOINT=VALUE, e.g. "
                                                    "q1=0.5mm (repeat for each joint; bare "
                                                    "numbers: m, rad); joints not given are "
                                                    "exact", max_length=256)]
Samples = Annotated[int | None, Query(ge=1, description="Sample this many configurations "
                                                        "instead of workspace.samples")]
Name = Annotated[str, Query(max_length=200, description="The problem's name in the answer "
                                                        "(the CLI's: the file's stem)")]


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings.from_env()
    state = _State(settings)

    @contextlib.asynccontextmanager
    async def lifespan(app):
        state.start()
        try:
            yield
        finally:
            await asyncio.get_running_loop().run_in_executor(None, state.stop)

    app = FastAPI(title="toldesign", version=_version(), lifespan=lifespan,
                  description="Joint-tolerance design for robot manipulators, over HTTP: the "
                              "commands analyze, solve, validate, domain, yield, pareto and "
                              "map, and solves and design studies as jobs. Results are "
                              "exactly the CLI's `--json` (SI units).")
    app.state.toldesign = state
    app.add_middleware(RequestLog)

    @app.exception_handler(ServiceError)
    async def service_error(request, exc: ServiceError):
        return exc.response()

    @app.exception_handler(RequestValidationError)
    async def bad_query(request, exc: RequestValidationError):
        errors = exc.errors()
        detail = [{"loc": list(e.get("loc", ())), "msg": str(e.get("msg", "")),
                   "type": str(e.get("type", ""))} for e in errors]
        first = detail[0] if detail else {"loc": [], "msg": "invalid request"}
        where = ".".join(str(p) for p in first["loc"][1:]) or "request"
        return ServiceError(422, "input", f"{where}: {first['msg']}", detail).response()

    @app.exception_handler(404)
    async def not_found(request, exc):
        return ServiceError(404, "not-found", f"no such resource: {request.url.path}").response()

    @app.exception_handler(405)
    async def not_allowed(request, exc):
        return JSONResponse({"error": "input", "message": f"{request.method} is not allowed "
                             f"on {request.url.path}", "detail": []}, status_code=405)

    @app.post("/v1/analyze", response_model=AnalysisResponse, responses=SYNC_ERRORS,
              openapi_extra=BODY, summary="Direct analysis (toldesign analyze --json)")
    async def analyze(request: Request, t: Tolerances = (),
                      semantics: Semantics = "worst-case", samples: Samples = None,
                      contributions: Annotated[bool, Query(
                          description="Each contributor's share, at the worst configuration "
                                      "and over the workspace (median, largest)")] = False,
                      name: Name = "problem"):
        data = await _problem(request, settings, samples)
        return await _run(state, "analyze", data, {"t": list(t), "semantics": semantics,
                                                   "samples": samples, "name": name,
                                                   "contributions": contributions})

    @app.post("/v1/solve", response_model=SolutionResponse, responses=SYNC_ERRORS,
              openapi_extra=BODY, summary="Inverse analysis (toldesign solve --json)")
    async def solve(request: Request, semantics: Semantics | None = None,
                    certify: bool = False, samples: Samples = None, name: Name = "problem"):
        data = await _problem(request, settings, samples)
        return await _run(state, "solve", data, {"semantics": semantics, "certify": certify,
                                                 "samples": samples, "name": name})

    @app.post("/v1/validate", response_model=ValidationResponse, responses=SYNC_ERRORS,
              openapi_extra=BODY, summary="Nonlinear check (toldesign validate --json)")
    async def validate(request: Request, t: Tolerances = (),
                       uniform: Annotated[int, Query(ge=0, le=10_000)] = 0,
                       seed: Annotated[int, Query(ge=0, le=2**63 - 1)] = 0,
                       samples: Samples = None, name: Name = "problem"):
        data = await _problem(request, settings, samples)
        return await _run(state, "validate", data, {"t": list(t), "uniform": uniform,
                                                    "seed": seed, "samples": samples,
                                                    "name": name})

    @app.post("/v1/domain", response_model=DomainResponse, responses=SYNC_ERRORS,
              openapi_extra=BODY, summary="Feasible domain of two groups "
                                          "(toldesign domain --json)")
    async def domain(request: Request, x: Annotated[str, Query(max_length=200)],
                     y: Annotated[str, Query(max_length=200)],
                     hold: Annotated[list[str], Query(max_length=256)] = (),
                     semantics: Semantics | None = None, name: Name = "problem"):
        data = await _problem(request, settings, None)
        return await _run(state, "domain", data, {"x": x, "y": y, "hold": list(hold),
                                                  "semantics": semantics, "name": name})

    @app.post("/v1/yield", response_model=CapabilityResponse, responses=SYNC_ERRORS,
              openapi_extra=BODY, summary="Yield and capability (toldesign yield --json)")
    async def capability(request: Request, t: Tolerances = (),
                         precision: Annotated[float, Query(gt=0, le=0.5)] = 1e-3,
                         relative_precision: Annotated[float | None, Query(gt=0, le=1)] = None,
                         max_draws: Annotated[int, Query(ge=10_000, le=100_000_000)] = 1_000_000,
                         seed: Annotated[int, Query(ge=0, le=2**63 - 1)] = 0,
                         samples: Samples = None, name: Name = "problem"):
        data = await _problem(request, settings, samples)
        return await _run(state, "yield", data, {
            "t": list(t), "precision": precision, "relative_precision": relative_precision,
            "max_draws": max_draws, "seed": seed, "samples": samples, "name": name})

    @app.post("/v1/pareto", response_model=ParetoResponse, responses=SYNC_ERRORS,
              openapi_extra=BODY, summary="The cost trade-off of one envelope's size "
                                          "(toldesign pareto --json)")
    async def pareto(request: Request, envelope: Annotated[int, Query(ge=0, le=10_000)],
                     start: Annotated[str, Query(alias="from", max_length=100)],
                     to: Annotated[str, Query(max_length=100)],
                     steps: Annotated[int, Query(ge=2, le=200)] = 11, log: bool = False,
                     semantics: Semantics | None = None, samples: Samples = None,
                     name: Name = "problem"):
        data = await _problem(request, settings, samples)
        return await _run(state, "pareto", data, {
            "envelope": envelope, "from": start, "to": to, "steps": steps, "log": log,
            "semantics": semantics, "samples": samples, "name": name})

    @app.post("/v1/map", response_model=UtilisationMapResponse, responses=SYNC_ERRORS,
              openapi_extra=BODY, summary="Where the envelopes bind over two joints "
                                          "(toldesign map --json)")
    async def utilisation_map(
            request: Request, x: Annotated[str, Query(max_length=200)],
            y: Annotated[str, Query(max_length=200)], t: Tolerances = (),
            grid: Annotated[int, Query(ge=2, le=401)] = 41,
            hold: Annotated[list[str], Query(max_length=256)] = (),
            samples_per_cell: Annotated[int | None, Query(ge=1, le=10_000)] = None,
            seed: Annotated[int, Query(ge=0, le=2**63 - 1)] = 0,
            semantics: Semantics = "worst-case",
            x_range: Annotated[list[str], Query(min_length=2, max_length=2)] = None,
            y_range: Annotated[list[str], Query(min_length=2, max_length=2)] = None,
            name: Name = "problem"):
        draws = grid * grid * (samples_per_cell or 16)
        if draws > settings.max_samples:
            raise _refused("grid", f"{grid} x {grid} cells of {samples_per_cell or 16} draws "
                                   f"are {draws:,} configurations, more than "
                                   f"{settings.max_samples:,}, this service's cap "
                                   "(--max-samples, TOLDESIGN_MAX_SAMPLES)")
        data = await _problem(request, settings, None)
        return await _run(state, "map", data, {
            "t": list(t), "x": x, "y": y, "grid": grid, "hold": list(hold),
            "samples_per_cell": samples_per_cell, "seed": seed, "semantics": semantics,
            "x_range": x_range, "y_range": y_range, "name": name})

    @app.get("/v1/problems", response_model=ProblemListResponse, responses={500: ERRORS[500]},
             summary="The bundled problems (toldesign list --json)")
    async def problems():
        if state.problems is None:
            future = state.pool.schedule(workers.list_problems, timeout=120)
            state.problems = await asyncio.wrap_future(future)
        return JSONResponse(state.problems)

    @app.get("/v1/problems/{name}", response_model=dict[str, Any],
             responses={404: {"model": ErrorResponse, "description": "no such problem"},
                        500: ERRORS[500]},
             summary="A bundled problem as JSON, `extends` resolved and a URDF inline, "
                     "which the POST endpoints take as it is")
    async def problem(name: Annotated[str, InPath(max_length=200)]):
        path = bundled.bundled_problems().get(name)
        if path is None:
            raise ServiceError(404, "not-found", f"no bundled problem {name!r}; GET "
                                                 "/v1/problems lists them")
        return JSONResponse(loader.self_contained(path))

    @app.get("/healthz", response_model=HealthResponse, summary="Liveness, limits and jobs")
    async def healthz():
        counts = state.jobs.counts()
        return {"status": "ok", "workers": settings.workers,
                "limits": {k: v for k, v in asdict(settings).items()
                           if k in Limits.model_fields},
                "jobs": {"count": sum(counts.values()), "max_jobs": settings.max_jobs,
                         "max_age_seconds": settings.job_age_seconds, **counts}}

    @app.post("/v1/jobs", response_model=JobResponse, status_code=202,
              responses={**ERRORS, 429: {"model": ErrorResponse,
                                         "description": "the job store is full"}},
              openapi_extra=JOB_BODY,
              summary="Start a solve, a certified solve or a design study as a job")
    async def create_job(request: Request,
                         command: Annotated[Literal["solve", "study"], Query(
                             description="solve: the body is a problem; study: the body is "
                                         "a study (toldesign study's file: `problem` the "
                                         "problem's tables or a bundled name), its points "
                                         "solved one after the other")] = "solve",
                         semantics: Semantics | None = None, certify: bool = False,
                         samples: Samples = None, name: Name = "problem"):
        if command == "study":
            given = [k for k, v in (("semantics", semantics), ("certify", certify),
                                    ("samples", samples), ("name", name != "problem")) if v]
            if given:
                raise _refused(given[0], "a study says its own options (semantics, certify "
                                         "and any field of its points) in its body")
            body = await _body(request, settings.max_body_bytes)
            data = _parse(body, request.headers.get("content-type", "application/json"))
            # every point validated off the event loop (1000 small points: about 2 s)
            study = await asyncio.to_thread(_study, data, len(body), settings)
            options = {"points": len(study.points)}
        else:
            data = await _problem(request, settings, samples)
            options = {"semantics": semantics, "certify": certify, "samples": samples,
                       "name": name}
        job = Job(command, options)
        try:
            state.jobs.add(job)
        except StoreFull:
            raise ServiceError(429, "too-many-jobs", f"{settings.max_jobs} jobs are queued or "
                                                     "running, this service's cap (--max-jobs,"
                                                     " TOLDESIGN_MAX_JOBS): try again later")\
                from None
        job.future = state.submit(command, data, options, settings.job_seconds, job.id)
        job.future.add_done_callback(lambda future: _finished(job, future, settings))
        return JSONResponse(job.to_dict(), status_code=202)

    @app.get("/v1/jobs/{job_id}", response_model=JobResponse,
             responses={404: {"model": ErrorResponse, "description": "no such job"}},
             summary="A job's status, progress and, once done, its result")
    async def get_job(job_id: Annotated[str, InPath(max_length=64)]):
        return JSONResponse(_job(state, job_id).to_dict())

    @app.delete("/v1/jobs/{job_id}", response_model=JobResponse,
                responses={404: {"model": ErrorResponse, "description": "no such job"}},
                summary="Cancel a job (its worker process is stopped); a finished one is "
                        "dropped")
    async def delete_job(job_id: Annotated[str, InPath(max_length=64)]):
        job = _job(state, job_id)
        if job.status in ACTIVE:
            job.future.cancel()
            job.status, job.finished = "cancelled", time.time()
        else:
            state.jobs.remove(job_id)
        return JSONResponse(job.to_dict())

    def openapi():
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version,
                                 description=app.description, routes=app.routes)
            problem = ProblemFile.model_json_schema(ref_template="#/components/schemas/{model}")
            components = schema.setdefault("components", {}).setdefault("schemas", {})
            components.update(problem.pop("$defs", {}))
            components["ProblemFile"] = problem
            study = StudyFile.model_json_schema(ref_template="#/components/schemas/{model}")
            components.update(study.pop("$defs", {}))
            components["StudyFile"] = study
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi
    return app


def _job(state: _State, job_id: str) -> Job:
    job = state.jobs.get(job_id)
    if job is None:
        raise ServiceError(404, "not-found", f"no job {job_id!r} (finished jobs are kept "
                                             f"{state.settings.job_age_seconds:g} s)")
    return job


def _finished(job: Job, future, settings: Settings) -> None:
    """A job's future is done (in pebble's thread): its result or error, once."""
    from concurrent.futures import CancelledError

    from pebble import ProcessExpired

    job.finished = job.finished or time.time()
    try:
        out = future.result()
    except CancelledError:
        job.status = "cancelled"
        return
    except TimeoutError:
        job.status = "failed"
        job.error = {"error": "time-limit", "message": f"the job ran longer than "
                     f"{settings.job_seconds:g} s, this service's limit (--job-seconds, "
                     "TOLDESIGN_JOB_SECONDS)", "detail": [], "id": None}
        return
    except ProcessExpired as exc:
        out = {"internal": f"the worker process ended ({exc})"}
    except Exception as exc:  # noqa: BLE001 - logged with an id
        out = {"internal": f"{type(exc).__name__}: {exc}"}
    if "ok" in out:
        job.result, job.status = json.loads(out["ok"]), "done"
        if out.get("progress") is not None:  # the worker's last report (the queue's may lag)
            job.progress = {k: out["progress"][k] for k in ("stage", "done", "total")}
        return
    job.status = "failed"
    try:
        _answer(out)
    except ServiceError as exc:
        job.error = {"error": exc.error, "message": exc.message, "detail": exc.detail,
                     "id": exc.id}


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("toldesign")
    except Exception:  # noqa: BLE001
        return "0"


def serve(settings: Settings, host: str = "127.0.0.1", port: int = 8000) -> None:
    """Run the service until interrupted (uvicorn; one process, `settings.workers` workers)."""
    import uvicorn

    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s"))
    log.handlers[:] = [handler]
    log.setLevel(logging.INFO)
    log.propagate = False
    uvicorn.run(create_app(settings), host=host, port=port, access_log=False,
                log_level="warning", timeout_graceful_shutdown=5)
