"""What the HTTP service's worker processes run: a problem's JSON in, the CLI's JSON out.

The service never sends objects to a worker (CasADi kernels and cvxpy programs do not pickle
reliably): each task carries the problem as plain data (the problem file's tables) and the
command's options; the worker builds the problem itself and answers with the text that
`toldesign COMMAND --json` prints (`to_dict()` as JSON), or with a plain description of the
error. Built robots are kept per process, keyed by a hash of their spec (the `[robot]` table
and the geometric contributors), so repeated requests on one robot never rebuild its kernels.

Everything here runs in the worker: `initialize` once per process (from the pool), `run` per
task, with the BLAS pools on one thread (`parallel.one_blas_thread`: the pool has a process
per core, and spinning BLAS threads would fight the other workers for them). Nothing reads
or writes a file: the service refuses any path before a task is made.
"""

import hashlib
import json
import os
import time
import traceback
import warnings
from collections import OrderedDict

from ..errors import InfeasibleError, InputError, SolverError, ToldesignError, UnboundedError
from ..kinematics import parallel
from ..model import loader

__all__ = ["COMMANDS", "ROBOT_CACHE_SIZE", "initialize", "kept_problem", "run"]

COMMANDS = ("analyze", "solve", "validate", "domain", "yield", "pareto", "map", "study")
ROBOT_CACHE_SIZE = 16  # built robots kept per worker, least recently used out
PROBLEM_CACHE_SIZE = 8  # whole problems (with their sampled workspaces) kept per worker

_problems: OrderedDict[str, object] = OrderedDict()
_progress_queue = None


def initialize(progress_queue=None) -> None:
    """Once per worker process: the queue that progress goes to, warnings off, the kernels
    on one thread (the pool has a process per core) unless TOLDESIGN_WORKERS says otherwise,
    and the analysis and synthesis layers imported, cvxpy and scipy with the programs that
    use them (not at the first request: the command line imports them lazily)."""
    global _progress_queue
    _progress_queue = progress_queue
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


_last_progress: dict[str, dict] = {}  # per job, its last progress report


def _report(job: str | None, **fields) -> None:
    if job is not None and _progress_queue is not None:
        _progress_queue.put({"job": job, **fields})
        if "stage" in fields:
            _last_progress[job] = fields


def run(command: str, data: dict, options: dict, limits: dict, job: str | None = None) -> dict:
    """Build the problem from `data` and run `command` with `options`.

    Returns ``{"ok": JSON text}`` (what the CLI's ``--json`` prints), ``{"error": kind,
    "field": ..., "message": ...}`` for a `ToldesignError` (kind: input, infeasible,
    unbounded, solver) or ``{"internal": ..., "traceback": ...}`` for anything else: never an
    exception, whose pickling could fail."""
    _report(job, state="running", pid=os.getpid(), started=time.time())
    try:
        with parallel.one_blas_thread():
            answer = json.dumps(_run(command, data, options, limits, job))
        # the last progress report travels with the answer: the queue may deliver it later
        return {"ok": answer, "progress": _last_progress.pop(job, None)}
    except ToldesignError as exc:
        kind = "input"
        for cls, name in ((InputError, "input"), (InfeasibleError, "infeasible"),
                          (UnboundedError, "unbounded"), (SolverError, "solver")):
            if isinstance(exc, cls):
                kind = name
                break
        return {"error": kind, "field": getattr(exc, "field", None), "message": str(exc)}
    except Exception as exc:  # a bug: the service logs it with an id, never a traceback out
        return {"internal": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}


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


def _run(command: str, data: dict, options: dict, limits: dict, job: str | None) -> dict:
    from ..model.tolerances import parse_assignments

    if command == "study":
        return _study(data, job, limits)
    try:
        problem = _problem(data, options.get("name") or "problem", options.get("samples"),
                           limits)
        progress = None
        if job is not None:
            def progress(stage, done, total):
                _report(job, stage=stage, done=done, total=total)
        if command == "analyze":
            result = problem.analyze(parse_assignments(options.get("t", []), "t"),
                                     options.get("semantics") or "worst-case", progress,
                                     contributions=options.get("contributions", False))
        elif command == "solve":
            result = problem.solve(options.get("semantics"), certify=options.get("certify",
                                                                                 False),
                                   progress=progress)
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
        elif command == "domain":
            result = problem.domain(options["x"], options["y"],
                                    parse_assignments(options.get("hold", []), "hold"),
                                    options.get("semantics"))
        else:
            raise InputError("command", f"unknown command {command!r}")
    except InputError as exc:
        raise _named(exc) from None
    return result.to_dict()


def _study(data: dict, job: str | None, limits: dict) -> dict:
    """A study's points solved here one after the other (a job's: its progress counts
    points); the answer is what `toldesign study` writes to results.json. A point whose
    built robot has more joints than the cap (a URDF's are only known once it is read)
    fails the job, as a solve of it would be refused."""
    from ..model.study import build_study
    from .study import run_here, summary

    study = build_study(data)

    def progress(done, total):
        _report(job, stage="points", done=done, total=total)

    def within(point):
        try:
            problem = kept_problem(point.problem, study.name)
        except ToldesignError:
            return  # a point that cannot be built is a failed point: solve_point records it
        try:
            _within_cap(problem, limits)
        except InputError as exc:
            raise InputError(f"point {point.index}: {exc.field}", exc.message) from None

    progress(0, len(study.points))
    return summary(study, run_here(study, progress, within))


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


def list_problems() -> dict:
    """`toldesign list --json`: the bundled problems."""
    return loader.bundled_summaries()


def ping() -> int:
    """A worker's process id (a worker answers: the pool is up)."""
    return os.getpid()
