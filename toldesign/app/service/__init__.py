"""`toldesign serve`: the HTTP service (FastAPI on uvicorn), for a team.

Requests' problems arrive as JSON or TOML, are checked on the event loop (`bodies`) and run
in worker processes (`pool`, `executors.Local`) or on a Dask cluster (`executors.Cluster`),
which answer what the CLI's ``--json`` prints. Jobs live in a database (`store`: SQLite by
default, PostgreSQL for several servers on one store; Alembic `migrations/`) and are run by
each server's `runner`; API keys and quotas in `keys`; `/metrics` in `metrics`; the routes in
`routers/`, the app in `app`, the start-up in `server`. The package imports its parts
lazily: a worker process imports `app.workers` alone.
"""

__all__ = ["Settings", "create_app", "serve"]


def __getattr__(name: str):
    if name == "Settings":
        from .settings import Settings

        return Settings
    if name == "create_app":
        from .app import create_app

        return create_app
    if name == "serve":
        from .server import serve

        return serve
    raise AttributeError(name)
