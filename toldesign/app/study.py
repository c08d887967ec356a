"""`toldesign study`: run a design study's points on Dask distributed, store and plot them.

Each point is an independent solve. A task gets the point's problem as JSON (CasADi and
cvxpy objects do not pickle) and builds it on its worker; every finished point is written at
once to ``OUT/points/<hash>.json`` (the hash of its problem and options), so a study that is
interrupted resumes where it stopped, and a rerun never recomputes a stored point. A point
that fails is stored with its error; the others go on. A stored file is used only if it is
a record of the shape this module writes (else the point is solved again, with a note). A
scheduler lost midway ends the run (`distributed.SchedulerLost`) without storing the points
it took down, so a plain rerun solves them; one study at a time writes into a folder (a
second is refused while the first runs).

Dask (the `studies` extra) is imported when a study runs. By default an embedded
`LocalCluster` of one single-threaded worker process per core (or ``workers``) is started
and closed with the study; ``scheduler="tcp://host:8786"`` uses an existing cluster, whose
workers need toldesign installed.
"""

import csv
import json
import os
import signal
import socket
import sys
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError, Note, ToldesignError, install_hint
from ..kinematics import parallel
from ..kinematics.workspace import IN_MEMORY
from ..model.allocation import COST_UNIT
from ..model.schema import ProblemFile
from ..model.study import Point, Study
from ..units import SI_SYMBOL
from .distributed import SchedulerLost, connect, lost, quiet_logs, spreading, watching
from .workers import kept_problem

__all__ = ["StudyRun", "default_workers", "run_here", "run_study", "solve_point", "summary",
           "write_results"]

RECORD_VERSION = 1


def default_workers() -> int:
    """One worker process per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


# --- on a worker -------------------------------------------------------------------------

def solve_point(problem_json: str, name: str, certify: bool, semantics: str | None,
                spread=None, progress=None, prove: dict | None = None) -> dict:
    """Build the point's problem from its JSON and solve it (on a worker, or here with a
    streamed workspace's passes spread over the cluster; `progress` as `Problem.solve`'s,
    where an exception it raises ends the point: a cancel): the solution's `to_dict()`, each
    result's group tolerances and envelope utilisations (and, with `prove` {budget, gap},
    its proof: `proof`), and the time; or the error, never raised (a failed point is a
    result too). Problems and robots are kept per process (`workers.kept_problem`), so
    points on one robot build it once."""
    start = time.perf_counter()
    where = {"worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        problem = kept_problem(json.loads(problem_json), name)
        with parallel.one_blas_thread():
            solution = problem.solve(semantics, certify=certify, spread=spread,
                                     progress=progress)
        groups = problem.allocation.groups
        units = {g: ("m" if problem.robot.joints[members[0]].type == "prismatic" else "rad")
                 for g, members in zip(groups.names, groups.members, strict=True)}
        results = []
        for r in solution.results:
            analysis = problem.analyze(r.tolerances, solution.semantics)
            results.append({
                "groups": dict(zip(groups.names, map(float, r.group_tolerances),
                                   strict=True)),
                "utilisations": [float(e.utilisation) for e in analysis.envelopes]})
            if prove is not None:
                results[-1]["proof"] = _proof_columns(problem, r.tolerances, prove, progress)
        return {"status": "ok", "error": None, "solution": solution.to_dict(),
                "results": results, "group_units": units,
                "joint_units": {j.name: j.unit for j in problem.robot.joints},
                "time": time.perf_counter() - start, **where}
    except SchedulerLost:  # not the point's failure: the run ends, the point is not stored
        raise
    except ToldesignError as exc:
        return _failed(f"{type(exc).__name__}: {exc}", start, where)
    except Exception as exc:  # a bug in one point must not stop the study
        return _failed(f"internal error ({type(exc).__name__}: {exc})", start, where)


def _proof_columns(problem, tolerances, prove: dict, progress=None) -> dict:
    """The proof of one answer as a study's columns: its status, the largest upper and
    lower bounds over the envelopes (the largest utilisation lies between them), their
    relative gap (None when the lower bound is 0) and the seconds it took. `progress`
    (the solve's, a cancel check) is called after each step of the search."""
    shown = None if progress is None else (lambda state: progress("proving", 0, 1))
    with parallel.one_blas_thread():
        proof = problem.prove(tolerances, prove["budget"], prove["gap"], progress=shown)
    upper = max(e.upper for e in proof.envelopes)
    lower = max(e.lower for e in proof.envelopes)
    gap = max(0.0, upper - lower) / lower if lower > 0 else None
    return {"status": proof.status, "upper": upper, "lower": lower, "gap": gap,
            "seconds": proof.seconds}


def _failed(message: str, start: float, where: dict) -> dict:
    return {"status": "error", "error": message, "solution": None, "results": [],
            "group_units": {}, "time": time.perf_counter() - start, **where}


# --- storage -------------------------------------------------------------------------------

def _record_path(out: Path, point: Point) -> Path:
    return out / "points" / f"{point.hash}.json"


def _record(point: Point, study: Study, outcome: dict) -> dict:
    return {"version": RECORD_VERSION, "hash": point.hash, "inputs": point.inputs,
            "si_inputs": point.si, "options": study.options, "finished": time.time(),
            **outcome}


def _store(out: Path, point: Point, study: Study, outcome: dict) -> dict:
    """Write the point's record at once, atomically (a kill never leaves half a file)."""
    record = _record(point, study, outcome)
    target = _record_path(out, point)
    partial = target.with_suffix(f".{os.getpid()}.partial")
    partial.write_text(json.dumps(record, indent=1))
    os.replace(partial, target)
    return record


def _stored(out: Path, point: Point, unusable: list[str]) -> dict | None:
    """The point's stored record, or None: none yet, or one that is not a record of the
    shape `_record` writes (then what is wrong with it is added to `unusable`)."""
    path = _record_path(out, point)
    try:
        record = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:  # truncated, not UTF-8, unreadable
        unusable.append(f"point {point.index} ({path.name}: unreadable, "
                        f"{type(exc).__name__})")
        return None
    wrong = _not_a_record(record, point)
    if wrong:
        unusable.append(f"point {point.index} ({path.name}: {wrong})")
        return None
    return record


def _not_a_record(record, point: Point) -> str:
    """'' if `record` has the shape `_record` writes for `point`, else what is wrong."""
    if not isinstance(record, dict):
        return f"{type(record).__name__}, not a record"
    if record.get("version") != RECORD_VERSION or record.get("hash") != point.hash:
        return "another version's or another point's record"
    status, solution = record.get("status"), record.get("solution")
    if status not in ("ok", "error"):
        return f"status {status!r}, neither 'ok' nor 'error'"
    number = (int, float)
    results = record.get("results")
    if (not isinstance(record.get("time"), number) or isinstance(record.get("time"), bool)
            or not isinstance(record.get("group_units"), dict)
            or not isinstance(results, list)
            or not all(isinstance(r, dict) and isinstance(r.get("groups"), dict)
                       and isinstance(r.get("utilisations"), list) for r in results)):
        return "its time, group_units or results are missing or malformed"
    if status == "error":
        ok = isinstance(record.get("error"), str) and solution is None
        return "" if ok else "a failure without its error message"
    solved = solution.get("results") if isinstance(solution, dict) else None
    if (record.get("error") is not None or not isinstance(solved, list) or not solved
            or len(solved) != len(results) or not all(isinstance(r, dict) for r in solved)):
        return "status 'ok' without a solution"
    return ""


# --- the run -------------------------------------------------------------------------------

@dataclass
class StudyRun:
    """What a run did: every point's record (in the study's order) and what it computed."""

    study: Study
    out: Path
    records: list[dict]
    computed: int
    reused: int
    workers: int
    wall_time: float
    written: list[Path] = field(default_factory=list)

    @property
    def failed(self) -> int:
        return sum(r["status"] != "ok" for r in self.records)


def run_study(study: Study, out: Path, scheduler: str | None = None,
              workers: int | None = None, progress: bool = False,
              retry_failed: bool = False, figures: bool = True) -> StudyRun:
    """Solve every point not stored in `out` yet, on Dask; then write the tables and figures.

    Raises `InputError` if Dask is missing or the scheduler cannot be reached."""
    start = time.perf_counter()
    out = Path(out)
    try:
        (out / "points").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError("out", f"cannot make {str(out)!r} ({exc.strerror})") from None
    with _only_study_in(out):
        records: dict[int, dict] = {}
        todo, unusable = [], []
        for point in study.points:
            record = _stored(out, point, unusable)
            if record is not None and (record["status"] == "ok" or not retry_failed):
                records[point.index] = record
            else:
                todo.append(point)
        if unusable:
            shown = "; ".join(unusable[:3]) + ("; ..." if len(unusable) > 3 else "")
            warnings.warn(Note(f"{len(unusable)} stored point files are not records this "
                               f"study writes, so those points are solved again: {shown}"),
                          stacklevel=2)
        reused = len(records)
        used = 0
        if todo:
            try:
                used = _compute(study, out, todo, records, scheduler, workers, progress)
            except SchedulerLost as exc:
                left = len(study.points) - len(records)
                raise InputError(exc.field, f"{exc.message} ({len(records)} of "
                                            f"{len(study.points)} points are stored; the "
                                            f"rerun solves the other {left})") from None
        run = StudyRun(study, out, [records[p.index] for p in study.points], len(todo),
                       reused, used, time.perf_counter() - start)
        run.written = write_results(run, figures=figures)
    return run


@contextmanager
def _only_study_in(out: Path):
    """Hold `out`'s lock (OUT/.lock, flock: released when this process ends, however it
    ends) for the run, or refuse while another study's process holds it."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    path = out / ".lock"
    try:
        handle = open(path, "a+")  # noqa: SIM115 - held open for the whole run
    except OSError as exc:
        raise InputError("out", f"cannot write into {str(out)!r} ({exc.strerror})") from None
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "unknown"
            raise InputError("out", f"another study (process {holder}) is writing into "
                                    f"{str(out)!r}; wait for it to finish (its points are "
                                    "then stored for this one), or give another --out"
                             ) from None
        except OSError:  # a file system without locks: run unlocked
            pass
        handle.seek(0)
        handle.truncate()
        handle.write(str(os.getpid()))
        handle.flush()
        yield


def _compute(study: Study, out: Path, todo: list[Point], records: dict, scheduler,
             workers, progress) -> int:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise InputError("scheduler", f"studies run on Dask: {install_hint('studies')}") \
            from None
    bar = _bar(len(todo), progress)
    marks = [_streamed(p, study.name) for p in todo]
    streamed = [p for p, m in zip(todo, marks, strict=True) if m]
    whole = [p for p, m in zip(todo, marks, strict=True) if not m]
    # a cluster no larger than the points it runs, unless a streamed point uses every worker
    with _terminate_as_interrupt(), quiet_logs(), \
            _client(Client, LocalCluster, scheduler, workers,
                    None if streamed else len(whole)) as client:
        address = scheduler or client.scheduler.address
        used = len(client.nthreads())
        futures = {}
        try:
            with watching(client, address):
                for point in whole:  # the problem as JSON: built on the worker
                    future = client.submit(solve_point, point.to_json(), study.name,
                                           study.spec.certify, study.spec.semantics,
                                           prove=study.prove, pure=False,
                                           key=f"toldesign-point-{point.hash}")
                    futures[future] = point
                for future in as_completed(futures):
                    point = futures.pop(future)
                    try:
                        outcome = future.result()
                    except Exception as exc:  # the worker died (KilledWorker): the point's
                        if lost(client, exc):  # the scheduler went: not the point's failure
                            raise  # watching() makes it SchedulerLost
                        outcome = _failed(f"lost ({type(exc).__name__}: {exc})",
                                          time.perf_counter(), {"worker": None})
                    records[point.index] = _store(out, point, study, outcome)
                    if bar is not None:
                        bar.update(1)
                for point in streamed:  # one at a time, each pass over every worker
                    spread = spreading(client, point.problem, None, address)
                    outcome = solve_point(point.to_json(), study.name, study.spec.certify,
                                          study.spec.semantics, spread, prove=study.prove)
                    records[point.index] = _store(out, point, study, outcome)
                    if bar is not None:
                        bar.update(1)
        finally:
            if bar is not None:
                bar.close()
            if futures and not lost(client):
                client.cancel(list(futures))
    return used


def _streamed(point: Point, name: str) -> bool:
    """Whether the point's workspace is streamed (`Problem.streamed`): asked of the built
    problem only where its validated tables ask for more than IN_MEMORY samples (a grid's
    may still be held: it rounds the count down)."""
    workspace = ProblemFile.model_validate(point.problem).workspace
    if workspace.configurations is not None or (workspace.samples or 0) <= IN_MEMORY:
        return False
    try:
        return kept_problem(point.problem, name).streamed
    except ToldesignError:
        return False  # its worker records the error


def run_here(study: Study, progress=None, check=None, skip=(), finished=None) -> list[dict]:
    """The records of the points not in `skip` (indices), solved one after the other in
    this process and stored nowhere (a study job of the HTTP service, which writes no
    file); `check(point)` before each point is solved (it may raise, ending the run),
    `finished(point, record)` and `progress(done, total)` (`skip` counted done) after it."""
    records, skip = [], set(skip)
    for point in study.points:
        if point.index in skip:
            continue
        if check is not None:
            check(point)
        outcome = solve_point(point.to_json(), study.name, study.spec.certify,
                              study.spec.semantics, prove=study.prove)
        records.append(_record(point, study, outcome))
        if finished is not None:
            finished(point, records[-1])
        if progress is not None:
            progress(len(skip) + len(records), len(study.points))
    return records


@contextmanager
def _client(Client, LocalCluster, scheduler, workers, count):
    if scheduler is not None:
        with connect(scheduler) as client:
            yield client
        return
    n = min(workers or default_workers(), count or default_workers())
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        yield client


@contextmanager
def _terminate_as_interrupt():
    """SIGTERM ends a study as Ctrl-C does: its cluster closed, its stored points kept."""
    def interrupt(signum, frame):
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, interrupt)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _bar(total: int, progress: bool):
    if not progress:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, unit="point", file=sys.stderr, dynamic_ncols=True)


# --- tables and figures --------------------------------------------------------------------

def rows(study: Study, records: list[dict]) -> list[dict]:
    """One row per point (and per result, where a point's solve gives several: a ratio
    sweep): its inputs (SI), tolerances, cost, utilisations, active envelope, row and
    configuration, status, time."""
    return [row for point, record in zip(study.points, records, strict=True)
            for row in point_rows(point, study.swept, record)]


def point_rows(point: Point, swept: list[str], record: dict) -> list[dict]:
    """The rows of one point's record (one per result): see `rows`."""
    table = []
    head = {"point": point.index, "hash": point.hash}
    head.update({path: point.si.get(path) for path in swept})
    solution = record.get("solution") or {}
    results = solution.get("results") or [None]
    for k, result in enumerate(results):
        row = dict(head)
        row["result"] = k
        row["ratio"] = result.get("ratio") if result else None
        extra = record["results"][k] if result else {}
        for group, value in extra.get("groups", {}).items():
            row[f"tolerance.{group}"] = value
        for joint, value in (result or {}).get("tolerances", {}).items():
            row[f"t.{joint}"] = value
        row["cost"] = result.get("total_cost") if result else None
        row["utilisation"] = result.get("utilisation") if result else None
        for e, value in enumerate(extra.get("utilisations", [])):
            row[f"utilisation.{e}"] = value
        active = (result or {}).get("active") or {}
        row["active.envelope"] = active.get("envelope")
        row["active.component"] = active.get("component")
        row["active.configuration"] = active.get("configuration")
        for key, value in (extra.get("proof") or {}).items():
            row[f"prove.{key}"] = value
        row["status"] = record["status"]
        row["error"] = record["error"]
        row["time"] = record["time"]
        table.append(row)
    return table


def summary(study: Study, records: list[dict]) -> dict:
    """results.json (and a study job's result): the study, its options, every row (SI) and
    each column's unit (`units`)."""
    table = rows(study, records)
    return {"study": None if study.path is None else str(study.path),
            "title": study.spec.title, "problem": study.name, "options": study.options,
            "swept": study.swept, "points": len(study.points),
            "failed": sum(r["status"] != "ok" for r in records),
            "units": units(study, records, table), "rows": table}


def units(study: Study, records: list[dict], table: list[dict]) -> dict[str, str]:
    """Each column's unit, SI as its values are: "m" or "rad" (a swept length or angle, a
    tolerance), "1" (a ratio, a utilisation), the problem's cost unit, "s"; columns of
    no quantity (point, status, a name) have none."""
    groups = next((r["group_units"] for r in records if r.get("group_units")), {})
    joints = next((r["joint_units"] for r in records if r.get("joint_units")), {})
    cost = (ProblemFile.model_validate(study.points[0].problem).allocation.cost_unit
            if study.points else COST_UNIT)
    found: dict[str, str] = {}
    for column in dict.fromkeys(k for row in table for k in row):
        written = study.written(column) if column in study.swept else None
        unit = (SI_SYMBOL[written.kind] if written is not None
                else "1" if column in ("allocation.ratios", "ratio", "utilisation")
                or column.startswith("utilisation.")
                else groups.get(column.removeprefix("tolerance."))
                if column.startswith("tolerance.")
                else joints.get(column.removeprefix("t.")) if column.startswith("t.")
                else cost if column == "cost" else "s" if column == "time" else None)
        if unit:
            found[column] = unit
    return found


def write_results(run: StudyRun, figures: bool = True) -> list[Path]:
    """results.json, results.csv (values SI, each header with its unit: ``tolerance.q2
    [rad]``) and (with matplotlib) figures/*.png in the output folder."""
    content = summary(run.study, run.records)
    table, column_units = content["rows"], content["units"]
    out = run.out
    columns = list(dict.fromkeys(key for row in table for key in row))
    written = [out / "results.json", out / "results.csv"]
    written[0].write_text(json.dumps(content, indent=1))
    headers = {c: f"{c} [{column_units[c]}]" if c in column_units else c for c in columns}
    with written[1].open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=[headers[c] for c in columns])
        writer.writeheader()
        for row in table:
            writer.writerow({headers[k]: _cell(v) for k, v in row.items()})
    if figures:
        from .study_figures import draw_figures

        written += draw_figures(run.study, run.out, table, column_units)
    return written


def _cell(value):
    if isinstance(value, list | dict):
        return json.dumps(value)
    return "" if value is None else value
