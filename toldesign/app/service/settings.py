"""The service's settings: its limits, its store, where its work runs and who may call it.

Each is a flag of `toldesign serve` or the environment variable ``TOLDESIGN_<NAME>`` (upper
case; the workers' count is TOLDESIGN_SERVICE_WORKERS, TOLDESIGN_WORKERS being the kernels'
threads in every command). A time or a count that is not a finite positive number is
refused, naming it: a NaN age would keep every finished job for ever.
"""

import math
import os
from dataclasses import dataclass, fields
from pathlib import Path

from ...errors import InputError
from ...model import loader

__all__ = ["Settings", "default_store", "variable"]


def default_store() -> str:
    """The SQLite file under the user's data folder: ``$XDG_DATA_HOME/toldesign`` (else
    ``~/.local/share/toldesign``)``/service.sqlite3``."""
    root = os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share"
    return f"sqlite:///{Path(root) / 'toldesign' / 'service.sqlite3'}"


@dataclass(frozen=True)
class Settings:
    """The service's limits and set-up; `from_env` reads each from ``TOLDESIGN_<NAME>``."""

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
    body_seconds: float = 30.0  # a request's body must have arrived by then
    grace_seconds: float = 30.0  # SIGTERM: running synchronous requests may finish by then
    store: str | None = None  # a SQLAlchemy URL; None: `default_store()`
    scheduler: str | None = None  # a Dask scheduler's address; None: the local pool
    resume: bool = False  # run again the jobs a stopped server left interrupted
    require_keys: bool = False  # on loopback too (beyond it, keys are always required)

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in (int, float, "int", "float") and not (
                    isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise InputError(f.name, f"{value!r} is not a finite number above 0")

    @classmethod
    def from_env(cls, environ=os.environ, **given) -> "Settings":
        values = {}
        for f in fields(cls):
            text = environ.get(variable(f.name))
            if given.get(f.name) is not None:
                values[f.name] = given[f.name]
            elif text:
                if f.type in (bool, "bool"):
                    values[f.name] = text.strip().lower() in ("1", "true", "yes", "on")
                elif f.type in (int, float, "int", "float"):
                    kind = int if f.type in (int, "int") else float
                    try:
                        values[f.name] = kind(text)
                    except ValueError:
                        raise InputError(variable(f.name), f"{text!r} is not a number") \
                            from None
                else:
                    values[f.name] = text
        return cls(**values)

    @property
    def store_url(self) -> str:
        return self.store or default_store()

    def limits(self) -> dict:
        """What a worker holds a built problem to."""
        return {"max_joints": self.max_joints}


def variable(field: str) -> str:
    """A setting's environment variable: TOLDESIGN_<NAME>; the worker processes' count is
    TOLDESIGN_SERVICE_WORKERS (TOLDESIGN_WORKERS is the kernels' threads, in every command)."""
    return "TOLDESIGN_SERVICE_WORKERS" if field == "workers" else f"TOLDESIGN_{field.upper()}"
