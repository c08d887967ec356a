"""The service's store: jobs, their study points, API keys and the servers sharing them.

SQLAlchemy (2.0-style ORM) over SQLite by default (a file under the user's data folder) or
PostgreSQL by URL (psycopg), where several servers share one store; the schema is Alembic's
(`migrations/`, upgraded at every start). A job's request, status, progress, result and error
are rows, so a restarted server keeps every finished result and its queue.

A server claims the oldest queued job in one statement, ``UPDATE jobs ... WHERE id =
(SELECT id ... WHERE status = 'queued' ORDER BY created LIMIT 1 FOR UPDATE SKIP LOCKED)``:
on PostgreSQL two servers never take the same row and neither waits for the other's lock;
SQLite, which has no row locks, runs the statement under its one writer lock (every
transaction here begins IMMEDIATE), which is as exclusive. A cancel is a write (status
``cancelled``), which the server running the job sees when it next reads its jobs' states.
Each server beats in `servers`; a job still ``running`` whose server stopped beating (or,
on the same host, whose process is gone) was interrupted: it is marked so, or put back in
the queue when the sweeping server resumes (`serve --resume`). A study job's finished
points are rows of `points`, stored as each finishes: a cancel or a crash keeps them.
"""

import hashlib
import os
import secrets
import socket
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import (
    JSON,
    Boolean,
    Float,
    ForeignKey,
    Integer,
    String,
    create_engine,
    delete,
    event,
    func,
    select,
    text,
    update,
)
from sqlalchemy.engine import make_url
from sqlalchemy.exc import ArgumentError, IntegrityError, OperationalError
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, sessionmaker

from ...errors import InputError, install_hint

__all__ = ["ACTIVE", "ANONYMOUS", "Caller", "QuotaReached", "Store", "StoreFull"]

ACTIVE = ("queued", "running")
FINISHED = ("done", "failed", "cancelled", "interrupted")
STATUSES = ACTIVE + FINISHED
DELETED = "deleted"  # a finished job dropped by DELETE: its id answers so until it expires
STALE_SECONDS = 10.0  # a server that has not beaten for this long has stopped
KEY_PREFIX = "tdk_"


class Base(DeclarativeBase):
    pass


class KeyRow(Base):
    """An API key: only its SHA-256 is kept (a key is 32 random bytes: no salt or slow hash
    is needed against guessing, and a lookup is one index probe)."""

    __tablename__ = "keys"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    digest: Mapped[str] = mapped_column(String(64), unique=True)
    max_jobs: Mapped[int | None] = mapped_column(Integer)
    max_samples: Mapped[int | None] = mapped_column(Integer)
    created: Mapped[float] = mapped_column(Float)
    revoked: Mapped[float | None] = mapped_column(Float)


class JobRow(Base):
    __tablename__ = "jobs"
    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    key_id: Mapped[int | None] = mapped_column(ForeignKey("keys.id"), index=True)
    command: Mapped[str] = mapped_column(String(16))
    options: Mapped[dict] = mapped_column(JSON)
    request: Mapped[dict | None] = mapped_column(JSON)  # the body: a problem or a study
    header: Mapped[dict | None] = mapped_column(JSON)  # a study's result but its rows
    status: Mapped[str] = mapped_column(String(16), index=True)
    created: Mapped[float] = mapped_column(Float, index=True)
    started: Mapped[float | None] = mapped_column(Float)
    finished: Mapped[float | None] = mapped_column(Float, index=True)
    server: Mapped[str | None] = mapped_column(String(32), index=True)
    worker_pid: Mapped[int | None] = mapped_column(Integer)
    progress: Mapped[dict | None] = mapped_column(JSON)
    result: Mapped[dict | None] = mapped_column(JSON)
    error: Mapped[dict | None] = mapped_column(JSON)


class PointRow(Base):
    """A study job's finished point: its rows (`study.point_rows`), as they will stay."""

    __tablename__ = "points"
    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"),
                                        primary_key=True)
    point: Mapped[int] = mapped_column(Integer, primary_key=True)
    ok: Mapped[bool] = mapped_column(Boolean)
    rows: Mapped[list] = mapped_column(JSON)


class ServerRow(Base):
    __tablename__ = "servers"
    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    host: Mapped[str] = mapped_column(String(255))  # hostname and PID namespace
    pid: Mapped[int] = mapped_column(Integer)
    started: Mapped[float] = mapped_column(Float)
    heartbeat: Mapped[float] = mapped_column(Float, index=True)


@dataclass(frozen=True)
class Caller:
    """Who calls: a key's id, name and quotas, or nobody (on loopback, without a key)."""

    key_id: int | None = None
    name: str | None = None
    max_jobs: int | None = None
    max_samples: int | None = None


ANONYMOUS = Caller()


class StoreFull(Exception):
    """Every slot of the store holds a job still queued or running."""


class QuotaReached(Exception):
    """The caller's key has its --max-jobs jobs queued or running."""


def this_host() -> str:
    """The hostname and PID namespace: where a process id means one process."""
    try:
        namespace = os.stat("/proc/self/ns/pid").st_ino
    except OSError:
        namespace = 0
    return f"{socket.gethostname()}:{namespace}"


def digest(key: str) -> str:
    return hashlib.sha256(key.encode()).hexdigest()


def _engine(url: str):
    try:
        parsed = make_url(url)
    except ArgumentError:
        raise InputError("store", f"{url!r} is no database URL: sqlite:///PATH or "
                                  "postgresql://USER@HOST/DATABASE") from None
    backend = parsed.get_backend_name()
    if backend == "sqlite":
        if parsed.database in (None, "", ":memory:"):
            raise InputError("store", "a store in memory keeps nothing: give a file, "
                                      "sqlite:///PATH")
        try:
            Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError("store", f"cannot make the folder of {parsed.database!r} "
                                      f"({exc.strerror})") from None
        engine = create_engine(parsed, connect_args={"check_same_thread": False,
                                                     "timeout": 30})

        @event.listens_for(engine, "connect")
        def connect(dbapi, record):
            dbapi.isolation_level = None  # transactions begin as below, not as pysqlite does
            for pragma in ("journal_mode=WAL", "synchronous=NORMAL", "foreign_keys=ON",
                           "busy_timeout=30000"):
                dbapi.execute(f"PRAGMA {pragma}")

        @event.listens_for(engine, "begin")
        def begin(connection):
            connection.exec_driver_sql("BEGIN IMMEDIATE")  # one writer at a time, at once

        return engine
    if backend == "postgresql":
        if parsed.drivername == "postgresql":
            parsed = parsed.set(drivername="postgresql+psycopg")
        try:
            return create_engine(parsed, pool_pre_ping=True)
        except ImportError as exc:
            raise InputError("store", f"a PostgreSQL store needs psycopg ({exc.name} is "
                                      f"missing): {install_hint('service')}") from None
    raise InputError("store", f"{backend} is not supported: sqlite:///PATH or "
                              "postgresql://USER@HOST/DATABASE")


class Store:
    """The store at `url` (`migrate` brings its schema up to date)."""

    def __init__(self, url: str):
        self.url = url
        self.engine = _engine(url)
        self.kind = self.engine.dialect.name  # "sqlite" or "postgresql"
        self.session = sessionmaker(self.engine, expire_on_commit=False)

    def shown(self) -> str:
        """The URL without its password (for the start-up line and errors)."""
        return self.engine.url.render_as_string(hide_password=True)

    def migrate(self) -> None:
        """Alembic's upgrade to the newest schema, under a PostgreSQL advisory lock (two
        servers starting at once migrate one after the other)."""
        from alembic import command
        from alembic.config import Config

        config = Config()
        config.set_main_option("script_location", "toldesign.app.service:migrations")
        try:
            with self.engine.begin() as connection:
                if self.kind == "postgresql":
                    connection.execute(text("SELECT pg_advisory_xact_lock(20231987)"))
                config.attributes["connection"] = connection
                command.upgrade(config, "head")
        except OperationalError as exc:
            raise InputError("store", f"cannot open {self.shown()}: "
                                      f"{_first_line(exc)}") from None

    def close(self) -> None:
        self.engine.dispose()

    # --- keys ---------------------------------------------------------------------------

    def add_key(self, name: str, max_jobs: int | None = None,
                max_samples: int | None = None) -> str:
        """A new key named `name` (printed once by `toldesign keys add`; only its hash is
        kept)."""
        key = KEY_PREFIX + secrets.token_urlsafe(32)
        try:
            with self.session.begin() as s:
                s.add(KeyRow(name=name, digest=digest(key), max_jobs=max_jobs,
                             max_samples=max_samples, created=time.time()))
        except IntegrityError:
            raise InputError("NAME", f"a key named {name!r} exists (a removed key keeps its "
                                     "name, as its jobs do): choose another name") from None
        return key

    def keys(self) -> list[dict]:
        with self.session() as s:
            rows = s.scalars(select(KeyRow).order_by(KeyRow.id)).all()
        return [{"name": r.name, "max_jobs": r.max_jobs, "max_samples": r.max_samples,
                 "created": r.created, "revoked": r.revoked} for r in rows]

    def revoke_key(self, name: str) -> bool:
        with self.session.begin() as s:
            done = s.execute(update(KeyRow).where(KeyRow.name == name,
                                                  KeyRow.revoked.is_(None))
                             .values(revoked=time.time()))
        return done.rowcount == 1

    def has_keys(self) -> bool:
        with self.session() as s:
            return s.scalar(select(func.count()).select_from(KeyRow)
                            .where(KeyRow.revoked.is_(None))) > 0

    def caller(self, key: str) -> Caller | None:
        """The caller whose key this is, or None (no such key, or a removed one)."""
        with self.session() as s:
            row = s.scalars(select(KeyRow).where(KeyRow.digest == digest(key),
                                                 KeyRow.revoked.is_(None))).first()
        return None if row is None else Caller(row.id, row.name, row.max_jobs,
                                               row.max_samples)

    # --- servers ------------------------------------------------------------------------

    def register(self) -> str:
        """This server's row: its id, beaten by `beat`."""
        server = uuid.uuid4().hex
        now = time.time()
        with self.session.begin() as s:
            s.add(ServerRow(id=server, host=this_host(), pid=os.getpid(), started=now,
                            heartbeat=now))
        return server

    def beat(self, server: str) -> None:
        with self.session.begin() as s:
            s.execute(update(ServerRow).where(ServerRow.id == server)
                      .values(heartbeat=time.time()))

    def leave(self, server: str) -> None:
        with self.session.begin() as s:
            s.execute(delete(ServerRow).where(ServerRow.id == server))

    def sweep(self, server: str, resume: bool, message: str) -> tuple[int, int]:
        """Jobs left `running` by a server that has stopped: marked interrupted (with
        `message`), or queued again when `resume`. Returns (interrupted, queued)."""
        now, host = time.time(), this_host()
        with self.session.begin() as s:
            gone = [r.id for r in s.scalars(select(ServerRow)).all()
                    if r.id != server and (now - r.heartbeat > STALE_SECONDS
                                           or (r.host == host and not _alive(r.pid)))]
            if gone:
                s.execute(delete(ServerRow).where(ServerRow.id.in_(gone)))
            living = select(ServerRow.id)
            orphans = s.scalars(select(JobRow.id).where(
                JobRow.status == "running",
                JobRow.server.is_(None) | JobRow.server.not_in(living))).all()
            if not orphans:
                return 0, 0
            s.execute(update(JobRow).where(JobRow.id.in_(orphans), JobRow.status == "running")
                      .values(**(_requeued() if resume else _interrupted(now, message))))
        return (0, len(orphans)) if resume else (len(orphans), 0)

    def requeue_interrupted(self) -> int:
        """Every interrupted job back in the queue (`serve --resume`, at start)."""
        with self.session.begin() as s:
            done = s.execute(update(JobRow).where(JobRow.status == "interrupted")
                             .values(**_requeued()))
        return done.rowcount

    def interrupt(self, server: str, message: str) -> int:
        """This server's running jobs marked interrupted (it is stopping)."""
        with self.session.begin() as s:
            done = s.execute(update(JobRow).where(JobRow.server == server,
                                                  JobRow.status == "running")
                             .values(**_interrupted(time.time(), message)))
        return done.rowcount

    # --- jobs ---------------------------------------------------------------------------

    def add_job(self, caller: Caller, command: str, options: dict, request: dict,
                header: dict | None, max_jobs: int, max_age: float) -> dict:
        """A new queued job; the oldest finished job makes room when `max_jobs` are kept.
        Raises QuotaReached (the caller's key has its jobs active), StoreFull (every job
        kept is active)."""
        job = JobRow(id=uuid.uuid4().hex, key_id=caller.key_id, command=command,
                     options=options, request=request, header=header, status="queued",
                     created=time.time())
        self.prune(max_age)
        with self.session.begin() as s:
            if caller.max_jobs is not None:
                active = s.scalar(select(func.count()).select_from(JobRow).where(
                    JobRow.key_id == caller.key_id, JobRow.status.in_(ACTIVE)))
                if active >= caller.max_jobs:
                    raise QuotaReached
            kept = s.scalar(select(func.count()).select_from(JobRow)
                            .where(JobRow.status != DELETED))
            if kept >= max_jobs:
                oldest = s.scalar(select(JobRow.id).where(JobRow.status.in_(FINISHED))
                                  .order_by(JobRow.finished).limit(1))
                if oldest is None:
                    raise StoreFull
                s.execute(delete(JobRow).where(JobRow.id == oldest))
            s.add(job)
        return self._shown(job, [])

    def job(self, job_id: str, caller: Caller) -> dict | str | None:
        """The job as `JobResponse` has it; DELETED if it was deleted; None if there is no
        such job of this caller's."""
        with self.session() as s:
            row = s.get(JobRow, job_id)
            if row is None or row.key_id != caller.key_id:
                return None
            if row.status == DELETED:
                return DELETED
            points = (s.execute(select(PointRow.rows, PointRow.ok)
                                .where(PointRow.job_id == job_id)
                                .order_by(PointRow.point)).all()
                      if row.command == "study" else [])
        return self._shown(row, points)

    def cancel(self, job_id: str, caller: Caller) -> dict | str | None:
        """DELETE: a queued or running job cancelled (the server running it stops its
        worker when it sees the status), a finished one dropped (its id then answers
        DELETED). The job as it was, then; DELETED or None as `job`."""
        now = time.time()
        with self.session.begin() as s:
            row = s.get(JobRow, job_id, with_for_update=True)
            if row is None or row.key_id != caller.key_id:
                return None
            if row.status == DELETED:
                return DELETED
            if row.status in ACTIVE:
                row.status, row.finished = "cancelled", now
            else:
                s.execute(delete(PointRow).where(PointRow.job_id == job_id))
                shown = self._shown(row, [])
                row.status, row.request, row.result, row.header = DELETED, None, None, None
                row.progress, row.error = None, None
                return shown
        return self.job(job_id, caller)

    def claim(self, server: str) -> dict | None:
        """The oldest queued job, now this server's (see the module's docstring): its id,
        command, options, request and the points a study already has."""
        pick = (select(JobRow.id).where(JobRow.status == "queued")
                .order_by(JobRow.created, JobRow.id).limit(1)
                .with_for_update(skip_locked=True).scalar_subquery())
        with self.session.begin() as s:
            row = s.execute(update(JobRow).where(JobRow.id == pick, JobRow.status == "queued")
                            .values(status="running", server=server, started=None,
                                    worker_pid=None)
                            .returning(JobRow.id, JobRow.command, JobRow.options,
                                       JobRow.request)).first()
            if row is None:
                return None
            done = s.scalars(select(PointRow.point).where(PointRow.job_id == row.id)).all()
        return {"id": row.id, "command": row.command, "options": row.options,
                "request": row.request, "points_done": sorted(done)}

    def started(self, job_id: str, pid: int | None) -> None:
        with self.session.begin() as s:
            s.execute(update(JobRow).where(JobRow.id == job_id, JobRow.status == "running")
                      .values(worker_pid=pid, started=time.time()))

    def set_progress(self, progress: dict[str, dict]) -> None:
        if not progress:
            return
        with self.session.begin() as s:
            for job_id, shown in progress.items():
                s.execute(update(JobRow).where(JobRow.id == job_id,
                                               JobRow.status == "running")
                          .values(progress=shown))

    def add_point(self, job_id: str, point: int, rows: list, ok: bool,
                  progress: dict | None = None) -> None:
        """A study's finished point (whatever the job's status: a cancel keeps it), and the
        job's progress with it."""
        with self.session.begin() as s:
            if s.get(PointRow, (job_id, point)) is None:
                s.add(PointRow(job_id=job_id, point=point, rows=rows, ok=ok))
            if progress is not None:
                s.execute(update(JobRow).where(JobRow.id == job_id,
                                               JobRow.status == "running")
                          .values(progress=progress))

    def finish(self, job_id: str, server: str, status: str, result: dict | None = None,
               error: dict | None = None, progress: dict | None = None) -> bool:
        """The job's end, if it is still this server's and running (not cancelled)."""
        values = {"status": status, "finished": time.time(), "result": result,
                  "error": error}
        if progress is not None:
            values["progress"] = progress
        with self.session.begin() as s:
            done = s.execute(update(JobRow).where(JobRow.id == job_id,
                                                  JobRow.status == "running",
                                                  JobRow.server == server).values(**values))
        return done.rowcount == 1

    def still_mine(self, server: str, job_ids) -> set[str]:
        """Which of `job_ids` are still running on this server (the others were cancelled,
        or swept as interrupted)."""
        if not job_ids:
            return set()
        with self.session() as s:
            return set(s.scalars(select(JobRow.id).where(JobRow.id.in_(list(job_ids)),
                                                         JobRow.status == "running",
                                                         JobRow.server == server)).all())

    def prune(self, max_age: float) -> None:
        """Finished (and deleted) jobs older than `max_age` seconds dropped, points too."""
        with self.session.begin() as s:
            s.execute(delete(JobRow).where(JobRow.status.in_(FINISHED + (DELETED,)),
                                           JobRow.finished < time.time() - max_age))

    def counts(self) -> dict[str, int]:
        with self.session() as s:
            found = dict(s.execute(select(JobRow.status, func.count())
                                   .group_by(JobRow.status)).all())
        return {status: found.get(status, 0) for status in STATUSES}

    @staticmethod
    def _shown(row: JobRow, points: list) -> dict:
        result = row.result
        if row.command == "study" and row.header is not None and points:
            result = {**row.header, "failed": sum(not ok for _, ok in points),
                      "rows": [r for rows, _ in points for r in rows]}
        return {"id": row.id, "command": row.command, "options": row.options,
                "status": row.status, "created": row.created, "started": row.started,
                "finished": row.finished, "worker_pid": row.worker_pid,
                "progress": row.progress, "result": result, "error": row.error}


def _requeued() -> dict:
    return {"status": "queued", "server": None, "started": None, "finished": None,
            "worker_pid": None, "progress": None, "error": None}


def _interrupted(now: float, message: str) -> dict:
    return {"status": "interrupted", "finished": now,
            "error": {"error": "interrupted", "message": message, "detail": [], "id": None}}


def _alive(pid: int) -> bool:
    """Whether process `pid` of this host runs (a zombie, dead but not reaped, does not)."""
    if Path("/proc/self").exists():
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            return False
        return state not in ("Z", "X")
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


def _first_line(exc: Exception) -> str:
    return str(getattr(exc, "orig", exc)).strip().splitlines()[0]
