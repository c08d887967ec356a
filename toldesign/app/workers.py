"""What the HTTP service's worker processes run: a problem's JSON in, the CLI's JSON out.

The service never sends objects to a worker (CasADi kernels and cvxpy programs do not pickle
reliably): each task carries the problem as plain data (the problem file's tables) and the
command's options; the worker builds the problem itself and answers with the text that
`toldesign COMMAND --json` prints (`to_dict()` as JSON), or with a plain description of the
error. Built robots are kept per process, keyed by a hash of their spec (the `[robot]` table
and the geometric contributors), so repeated requests on one robot never rebuild its kernels.

A job's task reports as it goes (`Reporter`): its progress, and each finished point of a
study, which the service stores at once. In the service's own worker processes the reports
travel over the worker's pipe; on a Dask cluster (`serve --scheduler`, `run_on_cluster`)
progress goes to a `distributed.Variable` the server reads, a cancel comes as a
`distributed.Event` checked between chunks (Dask does not stop a running task), and a
streamed solve spreads its passes over every worker of the cluster (`distributed.spreading`,
as `solve --scheduler` does).

Everything here runs in the worker: `initialize` once per process, `run` per task, with the
BLAS pools on one thread (`parallel.one_blas_thread`: the pool has a process per core, and
spinning BLAS threads would fight the other workers for them). Nothing reads or writes a
file: the service refuses any path before a task is made.
"""

import contextlib
import hashlib
import json
import math
import os
import time
import traceback
import warnings
from collections import OrderedDict

from ..errors import InfeasibleError, InputError, SolverError, ToldesignError, UnboundedError
from ..kinematics import parallel
from ..model import loader

__all__ = ["COMMANDS", "ROBOT_CACHE_SIZE", "Cancelled", "Reporter", "initialize",
           "kept_problem", "run", "run_on_cluster", "serve_tasks"]

COMMANDS = ("analyze", "solve", "validate", "domain", "yield", "pareto", "map", "study",
            "prove", "list")
ROBOT_CACHE_SIZE = 16  # built robots kept per worker, least recently used out
PROBLEM_CACHE_SIZE = 8  # whole problems (with their sampled workspaces) kept per worker

_problems: OrderedDict[str, object] = OrderedDict()


class Cancelled(Exception):  # noqa: N818 - what happened, as KeyboardInterrupt says it
    """A job's cancel flag was seen between two chunks of its pass (on a Dask cluster; an
    Exception, not a BaseException, which a Dask worker would not survive)."""


def initialize() -> None:
    """Once per worker process: warnings off, the kernels on one thread (the pool has a
    process per core) unless TOLDESIGN_WORKERS says otherwise, and the analysis and
    synthesis layers imported, cvxpy and scipy with the programs that use them (not at the
    first request: the command line imports them lazily)."""
    warnings.simplefilter("ignore")
    os.environ.setdefault("TOLDESIGN_WORKERS", "1")
    from ..analysis import direct, validate  # noqa: F401
    from ..synthesis import catalogue, certify, domain, inverse, objectives  # noqa: F401


class _KeptRobots(OrderedDict):
    """The robots this worker built, by the loader's hash of their spec: the ROBOT_CACHE_SIZE
    most recently used."""

    def __getitem__(self, key):
        self.move_to_end(key)
        return super().__getitem__(key)

    def __setitem__(self, key, robot):
        super().__setitem__(key, robot)
        while len(self) > ROBOT_CACHE_SIZE:
            self.popitem(last=False)


_robots = _KeptRobots()


class Reporter:
    """Where a job's task reports: `send(message)` takes ``{"progress": {stage, done,
    total}}`` and ``{"point": {index, rows, ok}}`` (a study's finished point)."""

    def __init__(self, send):
        self.send = send

    def progress(self, stage: str, done: int, total: int, **more) -> None:
        """`done` of `total` at `stage`; `more`: what else the stage shows (a proof's
        boxes and bounds, `proof_progress`)."""
        self.send({"progress": {"stage": stage, "done": int(done), "total": int(total),
                                **more}})

    def point(self, index: int, rows: list, ok: bool, done: int, total: int) -> None:
        """A study's point finished: its rows, and the points done of `total` with it (one
        message: the store shows both at once)."""
        self.send({"point": {"index": index, "rows": rows, "ok": ok},
                   "progress": {"stage": "points", "done": done, "total": total}})

    @contextlib.contextmanager
    def spreading(self, data: dict, samples: int | None):
        """A streamed solve's `spread` (None: its passes run here, on this process's
        threads)."""
        yield None


class ClusterReporter(Reporter):
    """A task's reports on a Dask worker: progress to the Variable `progress` (at most every
    CHECK_SECONDS, and the last one), the Event `cancel` checked at each report, and a
    streamed solve's passes spread over the cluster's workers, each checking it too."""

    def __init__(self, progress: str, cancel: str):
        from distributed import Variable

        from .distributed import CHECK_SECONDS, cancel_check

        self.variable, self.cancel = Variable(progress), cancel
        self.check, self.every, self.last = cancel_check(cancel), CHECK_SECONDS, 0.0
        super().__init__(self._set)

    def _set(self, message: dict) -> None:
        self.check()  # raises Cancelled once the job's event is set
        now = time.monotonic()
        shown = message.get("progress")
        if shown is not None and (now - self.last >= self.every
                                  or shown["done"] >= shown["total"]):
            self.last = now
            self.variable.set(shown)

    @contextlib.contextmanager
    def spreading(self, data: dict, samples: int | None):
        from distributed import worker_client

        from .distributed import spreading

        with worker_client() as client:  # this task seceded: the parts may use its thread
            yield spreading(client, data, samples, cancel=self.cancel,
                            progress=self.progress)


def run(command: str, data: dict, options: dict, limits: dict,
        report: Reporter | None = None) -> dict:
    """Build the problem from `data` and run `command` with `options`, reporting to
    `report` (a job's task).

    Returns ``{"ok": JSON text}`` (what the CLI's ``--json`` prints), ``{"error": kind,
    "field": ..., "message": ...}`` for a `ToldesignError` (kind: input, infeasible,
    unbounded, solver) or ``{"internal": ..., "traceback": ...}`` for anything else: never an
    exception (whose pickling could fail), but `Cancelled`."""
    try:
        with parallel.one_blas_thread():
            return {"ok": json.dumps(_run(command, data, options, limits, report))}
    except ToldesignError as exc:
        kind = "input"
        for cls, name in ((InputError, "input"), (InfeasibleError, "infeasible"),
                          (UnboundedError, "unbounded"), (SolverError, "solver")):
            if isinstance(exc, cls):
                kind = name
                break
        return {"error": kind, "field": getattr(exc, "field", None), "message": str(exc)}
    except Cancelled:
        raise
    except Exception as exc:  # a bug: the service logs it with an id, never a traceback out
        return {"internal": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}


def run_on_cluster(command: str, data: dict, options: dict, limits: dict, progress: str,
                   cancel: str) -> dict:
    """`run` as a Dask task (`serve --scheduler`): reports to the Variable `progress`,
    stops once the Event `cancel` is set (raising `Cancelled`)."""
    initialize_once()
    return run(command, data, options, limits, ClusterReporter(progress, cancel))


def solve_point_on_cluster(problem_json: str, name: str, certify: bool,
                           semantics: str | None, cancel: str, limits: dict,
                           prove: dict | None = None) -> dict:
    """A study job's point as a Dask task (`study.solve_point`), its passes checking the
    Event `cancel` (a cancelled point's outcome is dropped by the server); a point whose
    robot has more joints than the cap answers ``{"refused": {field, message}}`` (the job
    fails, as the service's own workers fail it)."""
    from .distributed import cancel_check
    from .study import solve_point

    initialize_once()
    try:
        _within_cap(kept_problem(json.loads(problem_json), name), limits)
    except InputError as exc:
        return {"refused": {"field": exc.field, "message": exc.message}}
    except ToldesignError:
        pass  # a point that cannot be built: solve_point records its error
    return solve_point(problem_json, name, certify, semantics,
                       progress=cancel_check(cancel), prove=prove)


def serve_tasks(conn, parent: int) -> None:
    """A worker process of the service's pool (`service.pool`): tasks from its pipe, one
    at a time, ``(id, function, args, reports)``; answers ``("took", id)`` at once,
    ``("done", id, answer)`` at the end and, for a task that reports, ``("report", id,
    message)`` as it goes; ``("ready", pid)`` once initialised. Ends when the pipe closes
    or says None, and with the server (SIGKILL when the thread that started it ends, on
    Linux); Ctrl-C is the server's to handle."""
    import signal

    _die_with(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    initialize_once()
    conn.send(("ready", os.getpid()))
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        key, function, args, reports = task
        conn.send(("took", key))
        try:
            if reports:
                answer = function(*args, report=Reporter(
                    lambda message, key=key: conn.send(("report", key, message))))
            else:
                answer = function(*args)
        except Exception as exc:  # noqa: BLE001 - answered as an internal error
            answer = {"internal": f"{type(exc).__name__}: {exc}",
                      "traceback": traceback.format_exc()}
        try:
            conn.send(("done", key, answer))
        except (BrokenPipeError, OSError):
            return


def _die_with(parent: int) -> None:
    """SIGKILL for this process when the server thread that started it ends (Linux's
    PR_SET_PDEATHSIG), or at once if the server has gone already; elsewhere a thread that
    watches the parent's id."""
    import ctypes
    import signal
    import sys
    import threading

    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    else:
        def watch():
            while os.getppid() == parent:
                time.sleep(0.5)
            os._exit(1)

        threading.Thread(target=watch, daemon=True).start()
    if os.getppid() != parent:
        os._exit(1)


_initialized = False


def initialize_once() -> None:
    """`initialize`, once per process (a Dask worker runs many tasks)."""
    global _initialized
    if not _initialized:
        initialize()
        _initialized = True


# the core's parameter names -> the service's query parameters
PARAMETERS = {"tolerances": "t", "held": "hold", "samples": "samples", "certify": "certify",
              "x": "x", "y": "y", "semantics": "semantics", "uniform": "uniform",
              "seed": "seed", "contributions": "contributions", "precision": "precision",
              "relative_precision": "relative_precision", "max_draws": "max_draws",
              "envelope": "envelope", "from": "from", "to": "to", "steps": "steps",
              "grid": "grid", "samples_per_cell": "samples_per_cell", "x_range": "x_range",
              "y_range": "y_range"}


def _named(exc: InputError) -> InputError:
    head, sep, rest = exc.field.partition(" ")
    if head in PARAMETERS and head != PARAMETERS[head]:
        return InputError(PARAMETERS[head] + sep + rest, exc.message)
    return exc


def _run(command: str, data: dict, options: dict, limits: dict,
         report: Reporter | None) -> dict:
    from ..model.tolerances import parse_assignments

    if command == "study":
        return _study(data, limits, report, options.get("skip", ()))
    if command == "list":
        return loader.bundled_summaries()
    try:
        problem = _problem(data, options.get("name") or "problem", options.get("samples"),
                           limits)
        progress = None if report is None else report.progress
        if command == "analyze":
            result = problem.analyze(parse_assignments(options.get("t", []), "t"),
                                     options.get("semantics") or "worst-case", progress,
                                     contributions=options.get("contributions", False))
        elif command == "solve":
            if progress is not None:  # streamed passes and certification rounds say more
                progress("solving", 0, 1)
            spreading = (report.spreading(data, options.get("samples"))
                         if report is not None and problem.streamed
                         else contextlib.nullcontext())
            with spreading as spread:
                result = problem.solve(options.get("semantics"),
                                       certify=options.get("certify", False),
                                       progress=progress, spread=spread)
        elif command == "validate":
            result = problem.validate(parse_assignments(options.get("t", []), "t"),
                                      options.get("uniform", 0), options.get("seed", 0))
        elif command == "yield":
            result = problem.capability(parse_assignments(options.get("t", []), "t"),
                                        options["precision"], options.get("relative_precision"),
                                        options["max_draws"], options.get("seed", 0))
        elif command == "pareto":
            from ..synthesis.pareto import envelope_sizes

            sizes = envelope_sizes(problem, options["envelope"], options["from"],
                                   options["to"], options["steps"], options.get("log", False))
            result = problem.pareto(options["envelope"], sizes, options.get("semantics"))
        elif command == "map":
            result = problem.utilisation_map(
                parse_assignments(options.get("t", []), "t"), options["x"], options["y"],
                options["grid"], parse_assignments(options.get("hold", []), "hold"),
                options.get("samples_per_cell"), options.get("seed", 0),
                options.get("semantics") or "worst-case", options.get("x_range"),
                options.get("y_range"))
        elif command == "prove":
            result = problem.prove(parse_assignments(options.get("t", []), "t"),
                                   options["budget"], options["gap"],
                                   options.get("semantics") or "worst-case",
                                   None if report is None else proof_progress(report,
                                                                              options["budget"]))
        elif command == "domain":
            result = problem.domain(options["x"], options["y"],
                                    parse_assignments(options.get("hold", []), "hold"),
                                    options.get("semantics"))
        else:
            raise InputError("command", f"unknown command {command!r}")
    except InputError as exc:
        raise _named(exc) from None
    return result.to_dict()


def proof_progress(report: Reporter, budget: float):
    """`Problem.prove`'s progress (one envelope's state after each step) as a job's: the
    seconds of the budget, the leaf boxes of every envelope, and the largest upper and lower
    bounds over the envelopes (the largest utilisation lies between them)."""
    seen: dict[int, dict] = {}

    def bound(x: float) -> float | None:
        return float(x) if math.isfinite(x) else None

    def show(state: dict) -> None:
        seen[state["envelope"]] = {"envelope": int(state["envelope"]),
                                   "boxes": int(state["boxes"]),
                                   "upper": bound(state["upper"]),
                                   "lower": bound(state["lower"])}
        envelopes = [seen[k] for k in sorted(seen)]
        uppers = [e["upper"] for e in envelopes]
        lowers = [e["lower"] for e in envelopes if e["lower"] is not None]
        report.progress("proving", min(state["seconds"], budget), math.ceil(budget),
                        boxes=sum(e["boxes"] for e in envelopes),
                        upper=None if None in uppers else max(uppers),
                        lower=max(lowers, default=None), envelopes=envelopes)

    return show


def _study(data: dict, limits: dict, report: Reporter | None, skip=()) -> dict:
    """A study's points not in `skip` (indices: stored before an interruption) solved here
    one after the other, each point's rows (`study.point_rows`, as `toldesign study` writes
    them to results.json) reported as soon as it is solved, the progress counting points.
    A point whose built robot has more joints than the cap (a URDF's are only known once it
    is read) fails the job, as a solve of it would be refused."""
    from ..model.study import build_study
    from .study import point_rows, run_here

    study = build_study(data)

    def within(point):
        try:
            problem = kept_problem(point.problem, study.name)
        except ToldesignError:
            return  # a point that cannot be built is a failed point: solve_point records it
        try:
            _within_cap(problem, limits)
        except InputError as exc:
            raise InputError(f"point {point.index}: {exc.field}", exc.message) from None

    done = [len(set(skip))]

    def finished(point, record):
        done[0] += 1
        if report is not None:
            report.point(point.index, point_rows(point, study.swept, record),
                         record["status"] == "ok", done[0], len(study.points))

    if report is not None:
        report.progress("points", done[0], len(study.points))
    records = run_here(study, None, within, skip, finished)
    return {"solved": len(records), "failed": sum(r["status"] != "ok" for r in records)}


def kept_problem(data: dict, name: str = "problem", samples: int | None = None):
    """The problem of `data` (with `samples`), built once per process for the same data,
    name and samples: the last PROBLEM_CACHE_SIZE, their robots among the last
    ROBOT_CACHE_SIZE (the service's workers and a Dask cluster's both keep them)."""
    key = hashlib.sha256(json.dumps([data, name, samples], sort_keys=True).encode()).hexdigest()
    if key in _problems:
        _problems.move_to_end(key)
        return _problems[key]
    problem = loader.problem_from_dict(data, name=name, robots=_robots)
    if samples is not None:
        problem = problem.with_samples(samples)
    _problems[key] = problem
    while len(_problems) > PROBLEM_CACHE_SIZE:
        _problems.popitem(last=False)
    return problem


def _problem(data: dict, name: str, samples: int | None, limits: dict):
    """`kept_problem`, within this service's cap on joints."""
    problem = kept_problem(data, name, samples)
    _within_cap(problem, limits)
    return problem


def _within_cap(problem, limits: dict) -> None:
    joints = len(problem.robot.moving)
    if joints > limits["max_joints"]:
        raise InputError("robot.joints", f"the robot has {joints} joints, more than "
                                         f"{limits['max_joints']}, this service's cap")
