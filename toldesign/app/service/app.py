"""The FastAPI application: its routers, its error handlers and its documentation.

Swagger UI (``/docs``) and ReDoc (``/redoc``) are served from the package (fastapi-offline's
bundled assets) and may load nothing from another host: their Content-Security-Policy says
so to the browser (ReDoc's sidebar would fetch Redocly's logo from its CDN, and Swagger UI
asks validator.swagger.io to check any document not on localhost, which is turned off). The
OpenAPI document states the problem and study file schemas (`ProblemFile`, `StudyFile`)
beside the results'.
"""

import asyncio
import contextlib
from importlib.metadata import PackageNotFoundError, version

from fastapi import FastAPI
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from fastapi_offline import FastAPIOffline
from starlette.exceptions import HTTPException

from ...model.schema import ProblemFile
from ...model.study import StudyFile
from .errors import ServiceError
from .requestlog import RequestLog
from .routers import commands, health, jobs, problems, proofs
from .settings import Settings
from .state import State

__all__ = ["create_app"]

DESCRIPTION = ("Joint-tolerance design for robot manipulators, over HTTP: the commands "
               "analyze, solve, validate, domain, yield, pareto and map, and solves, "
               "design studies and proofs (POST /v1/prove) as jobs kept in a store. "
               "Results are exactly the CLI's `--json` (SI units). Send an API key as "
               "`Authorization: Bearer KEY` (`toldesign keys add NAME`).")


class OwnHostOnly:
    """Pure ASGI: the documentation pages' Content-Security-Policy, this host's resources
    only (inline scripts and styles, and ReDoc's workers from blobs, are the pages' own)."""

    POLICY = (b"default-src 'self'; img-src 'self' data:; style-src 'self' 'unsafe-inline'; "
              b"script-src 'self' 'unsafe-inline'; worker-src 'self' blob:; "
              b"connect-src 'self'; font-src 'self' data:")

    def __init__(self, app, paths: tuple[str, ...]):
        self.app, self.paths = app, paths

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["path"] not in self.paths:
            return await self.app(scope, receive, send)

        async def sending(message):
            if message["type"] == "http.response.start":
                message.setdefault("headers", []).append((b"content-security-policy",
                                                          self.POLICY))
            await send(message)

        await self.app(scope, receive, sending)


def create_app(settings: Settings | None = None, state: State | None = None) -> FastAPI:
    """The service's app; its lifespan starts and stops `state` (made from `settings` if
    not given)."""
    state = state or State(settings or Settings.from_env())

    @contextlib.asynccontextmanager
    async def lifespan(app):
        await asyncio.to_thread(state.start)
        try:
            yield
        finally:
            await asyncio.to_thread(state.stop)

    try:
        release = version("toldesign")
    except PackageNotFoundError:
        release = "0"
    app = FastAPIOffline(title="toldesign", version=release, lifespan=lifespan,
                         description=DESCRIPTION, swagger_ui_parameters={"validatorUrl": None})
    app.state.toldesign = state
    app.add_middleware(OwnHostOnly, paths=("/docs", "/redoc"))
    app.add_middleware(RequestLog, metrics=state.metrics)
    for router in (commands.router, jobs.router, proofs.router, problems.router,
                   health.router):
        app.include_router(router)

    @app.exception_handler(ServiceError)
    async def service_error(request, exc: ServiceError):
        return exc.response()

    @app.exception_handler(RequestValidationError)
    async def bad_query(request, exc: RequestValidationError):
        detail = [{"loc": list(e.get("loc", ())), "msg": str(e.get("msg", "")),
                   "type": str(e.get("type", ""))} for e in exc.errors()]
        first = detail[0] if detail else {"loc": [], "msg": "invalid request"}
        where = ".".join(str(p) for p in first["loc"][1:]) or "request"
        return ServiceError(422, "input", f"{where}: {first['msg']}", detail).response()

    @app.exception_handler(HTTPException)
    async def http_error(request, exc: HTTPException):
        if exc.status_code == 404:
            error = ServiceError(404, "not-found", f"no such resource: {request.url.path}")
        elif exc.status_code == 405:
            error = ServiceError(405, "method-not-allowed", f"{request.method} is not "
                                 f"allowed on {request.url.path}", headers=exc.headers)
        else:
            error = ServiceError(exc.status_code, "input", str(exc.detail),
                                 headers=exc.headers)
        return error.response()

    def openapi():
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version,
                                 description=app.description, routes=app.routes)
            components = schema.setdefault("components", {}).setdefault("schemas", {})
            for model in (ProblemFile, StudyFile):
                found = model.model_json_schema(ref_template="#/components/schemas/{model}")
                components.update(found.pop("$defs", {}))
                components[model.__name__] = found
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi
    return app
