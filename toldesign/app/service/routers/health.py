"""``GET /healthz`` (what is really there: the workers alive and busy, the store answering,
the limits, the jobs by status) and ``GET /metrics`` (Prometheus). Both open without a key,
as the documentation is."""

from dataclasses import asdict

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, Response
from prometheus_client import CONTENT_TYPE_LATEST
from starlette.concurrency import run_in_threadpool

from ..models import HealthResponse, Limits
from ..state import state_of
from .common import Unknown

__all__ = ["router"]

router = APIRouter(dependencies=[Unknown])


def _health(state, version: str) -> tuple[dict, bool]:
    pool = state.executor.health()
    try:
        counts, reachable = state.store.counts(), True
    except Exception:  # noqa: BLE001 - the store does not answer: that is the news
        counts, reachable = {}, False
    settings = state.settings
    ok = reachable and pool["alive"] > 0 and not state.stopping
    return {"status": "ok" if ok else "degraded", "version": version,
            "workers": pool["alive"], "pool": pool,
            "store": state.store.kind, "keys": "required" if state.keys_required else "optional",
            "limits": {k: v for k, v in asdict(settings).items() if k in Limits.model_fields},
            "jobs": {"count": sum(counts.values()), "max_jobs": settings.max_jobs,
                     "max_age_seconds": settings.job_age_seconds,
                     **{k: counts.get(k, 0) for k in ("queued", "running", "done", "failed",
                                                      "cancelled", "interrupted")}}}, ok


@router.get("/healthz", response_model=HealthResponse,
            responses={503: {"model": HealthResponse,
                             "description": "no worker alive, or the store does not answer"}},
            summary="Liveness: workers, store, limits and jobs")
async def healthz(request: Request):
    body, ok = await run_in_threadpool(_health, state_of(request), request.app.version)
    return JSONResponse(body, status_code=200 if ok else 503)


@router.get("/metrics", response_class=Response,
            responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}},
                             "description": "The Prometheus text format"}},
            summary="Metrics in the Prometheus text format")
async def metrics(request: Request):
    body = await run_in_threadpool(state_of(request).metrics.exposition)
    return Response(body, media_type=CONTENT_TYPE_LATEST)
