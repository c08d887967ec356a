"""``POST /v1/analyze``, ``solve``, ``validate``, ``domain``, ``yield``, ``pareto``, ``map``:
what ``toldesign COMMAND --json`` prints, answered while the client waits (each solve held
to --solve-seconds). The problem is the body, or ``?problem=NAME`` for a bundled one."""

from typing import Annotated

from fastapi import APIRouter, Depends, Query, Request

from ....model.responses import (
    AnalysisResponse,
    CapabilityResponse,
    DomainResponse,
    ParetoResponse,
    SolutionResponse,
    UtilisationMapResponse,
    ValidationResponse,
)
from .. import bodies
from ..errors import refused
from ..keys import caller as caller_of
from ..state import state_of
from ..store import Caller
from .common import BODY, SYNC_ERRORS, Name, Samples, Semantics, Tolerances, Unknown, bundled, named

__all__ = ["router"]

router = APIRouter(prefix="/v1", dependencies=[Depends(caller_of), Unknown])
Who = Annotated[Caller, Depends(caller_of)]


async def _run(request: Request, who: Caller, command: str, samples: int | None,
               problem: str | None, options: dict):
    state = state_of(request)
    data = await bodies.problem(request, state.settings, samples, who, problem)
    return await state.run(command, data, {**options, "samples": samples,
                                           "name": named(options.get("name"), problem)})


@router.post("/analyze", response_model=AnalysisResponse, responses=SYNC_ERRORS,
             openapi_extra=BODY, summary="Direct analysis (toldesign analyze --json)")
async def analyze(request: Request, who: Who, t: Tolerances = (),
                  semantics: Semantics = "worst-case", samples: Samples = None,
                  contributions: Annotated[bool, Query(
                      description="Each contributor's share, at the worst configuration "
                                  "and over the workspace (median, largest)")] = False,
                  name: Name = None, problem: bundled = None):
    return await _run(request, who, "analyze", samples, problem, {
        "t": list(t), "semantics": semantics, "name": name, "contributions": contributions})


@router.post("/solve", response_model=SolutionResponse, responses=SYNC_ERRORS,
             openapi_extra=BODY, summary="Inverse analysis (toldesign solve --json)")
async def solve(request: Request, who: Who, semantics: Semantics | None = None,
                certify: bool = False, samples: Samples = None, name: Name = None,
                problem: bundled = None):
    return await _run(request, who, "solve", samples, problem, {
        "semantics": semantics, "certify": certify, "name": name})


@router.post("/validate", response_model=ValidationResponse, responses=SYNC_ERRORS,
             openapi_extra=BODY, summary="Nonlinear check (toldesign validate --json)")
async def validate(request: Request, who: Who, t: Tolerances = (),
                   uniform: Annotated[int, Query(ge=0, le=10_000)] = 0,
                   seed: Annotated[int, Query(ge=0, le=2**63 - 1)] = 0,
                   samples: Samples = None, name: Name = None, problem: bundled = None):
    return await _run(request, who, "validate", samples, problem, {
        "t": list(t), "uniform": uniform, "seed": seed, "name": name})


@router.post("/domain", response_model=DomainResponse, responses=SYNC_ERRORS,
             openapi_extra=BODY, summary="Feasible domain of two groups "
                                         "(toldesign domain --json)")
async def domain(request: Request, who: Who, x: Annotated[str, Query(max_length=200)],
                 y: Annotated[str, Query(max_length=200)],
                 hold: Annotated[list[str], Query(max_length=256)] = (),
                 semantics: Semantics | None = None, name: Name = None,
                 problem: bundled = None):
    return await _run(request, who, "domain", None, problem, {
        "x": x, "y": y, "hold": list(hold), "semantics": semantics, "name": name})


@router.post("/yield", response_model=CapabilityResponse, responses=SYNC_ERRORS,
             openapi_extra=BODY, summary="Yield and capability (toldesign yield --json)")
async def capability(request: Request, who: Who, t: Tolerances = (),
                     precision: Annotated[float, Query(gt=0, le=0.5)] = 1e-3,
                     relative_precision: Annotated[float | None, Query(gt=0, le=1)] = None,
                     max_draws: Annotated[int, Query(ge=10_000, le=100_000_000)] = 1_000_000,
                     seed: Annotated[int, Query(ge=0, le=2**63 - 1)] = 0,
                     samples: Samples = None, name: Name = None, problem: bundled = None):
    return await _run(request, who, "yield", samples, problem, {
        "t": list(t), "precision": precision, "relative_precision": relative_precision,
        "max_draws": max_draws, "seed": seed, "name": name})


@router.post("/pareto", response_model=ParetoResponse, responses=SYNC_ERRORS,
             openapi_extra=BODY, summary="The cost trade-off of one envelope's size "
                                         "(toldesign pareto --json)")
async def pareto(request: Request, who: Who,
                 envelope: Annotated[int, Query(ge=0, le=10_000)],
                 start: Annotated[str, Query(alias="from", max_length=100)],
                 to: Annotated[str, Query(max_length=100)],
                 steps: Annotated[int, Query(ge=2, le=200)] = 11, log: bool = False,
                 semantics: Semantics | None = None, samples: Samples = None,
                 name: Name = None, problem: bundled = None):
    return await _run(request, who, "pareto", samples, problem, {
        "envelope": envelope, "from": start, "to": to, "steps": steps, "log": log,
        "semantics": semantics, "name": name})


@router.post("/map", response_model=UtilisationMapResponse, responses=SYNC_ERRORS,
             openapi_extra=BODY, summary="Where the envelopes bind over two joints "
                                         "(toldesign map --json)")
async def utilisation_map(
        request: Request, who: Who, x: Annotated[str, Query(max_length=200)],
        y: Annotated[str, Query(max_length=200)], t: Tolerances = (),
        grid: Annotated[int, Query(ge=2, le=401)] = 41,
        hold: Annotated[list[str], Query(max_length=256)] = (),
        samples_per_cell: Annotated[int | None, Query(ge=1, le=10_000)] = None,
        seed: Annotated[int, Query(ge=0, le=2**63 - 1)] = 0,
        semantics: Semantics = "worst-case",
        x_range: Annotated[list[str], Query(min_length=2, max_length=2)] = None,
        y_range: Annotated[list[str], Query(min_length=2, max_length=2)] = None,
        name: Name = None, problem: bundled = None):
    settings = state_of(request).settings
    draws = grid * grid * (samples_per_cell or 16)
    cells = f"{grid} x {grid} cells of {samples_per_cell or 16} draws are {draws:,} " \
            "configurations, more than"
    if draws > settings.max_samples:
        raise refused("grid", f"{cells} {settings.max_samples:,}, this service's cap "
                              "(--max-samples, TOLDESIGN_MAX_SAMPLES)", where="query")
    if who.max_samples is not None and draws > who.max_samples:
        raise refused("grid", f"{cells} {who.max_samples:,}, the quota of key "
                              f"{who.name!r} (toldesign keys add --max-samples)",
                      kind="quota", status=429, where="query")
    return await _run(request, who, "map", None, problem, {
        "t": list(t), "x": x, "y": y, "grid": grid, "hold": list(hold),
        "samples_per_cell": samples_per_cell, "seed": seed, "semantics": semantics,
        "x_range": x_range, "y_range": y_range, "name": name})
