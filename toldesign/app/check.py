"""`toldesign check`: a problem file's expectations, evaluated, one line each; JUnit XML for CI.

Solves are shared: one solve per semantics (all of a sweep's ratios at once), one certified
solve per semantics, one analysis per expectation of given tolerances. Problems are
independent, so `check_problems` spreads them over forked worker processes, one per core
(`parallel.workers()`), and gives back what a serial run gives, in the same order.
"""

import multiprocessing
import signal
import sys
import time
import tomllib
import warnings
import xml.etree.ElementTree as ET
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

from ..errors import InputError, ToldesignError
from ..model import bundled
from ..model.expectations import (
    Budget,
    CertifiedWithin,
    Expectation,
    GroupTolerance,
    Proved,
    Tolerates,
)
from ..model.loader import read_text_file
from ..model.problem import Problem
from . import report
from .printable import printable

__all__ = ["Outcome", "check_problem", "check_problems", "ensure_writable", "problem_files",
           "summary", "write_junit"]


@dataclass(frozen=True)
class Outcome:
    """One expectation, evaluated: what was measured against what was expected."""

    problem: str  # the file's name
    name: str
    passed: bool
    measured: str
    expected: str
    why: str
    seconds: float
    error: str = ""  # the problem could not be solved: the reason


def problem_files(targets: list[str]) -> tuple[list[Path], list[Path]]:
    """The problem files the targets name, and the TOML files they name that are not
    problem files (no [robot] table and no `extends` key: a study, pyproject.toml), which
    are skipped: a target is a path, a bundled name, or a folder searched recursively (so a
    pre-commit hook may pass every changed .toml)."""
    files: list[Path] = []
    for target in targets:
        path = Path(target)
        try:
            if target.strip() and path.is_dir():
                files += sorted(path.rglob("*.toml"))
            else:
                files.append(bundled.resolve(target))
        except InputError as exc:  # the target, as the command names it
            raise InputError("targets", exc.message) from None
    problems = [p for p in files if _is_problem_file(p)]
    if not problems:
        raise InputError("targets", f"no problem files in {', '.join(targets)}")
    return problems, [p for p in files if p not in problems]


def _is_problem_file(path: Path) -> bool:
    try:
        data = tomllib.loads(read_text_file(path))  # capped, and never a FIFO's wait
    except (InputError, tomllib.TOMLDecodeError, RecursionError):
        return True  # a broken problem file is reported when it is loaded, not skipped
    return "robot" in data or "extends" in data


def check_problem(problem: Problem) -> list[Outcome]:
    """Every expectation of the problem; one whose solve is refused (e.g. infeasible) fails,
    with the reason."""
    cache: dict = {}
    return [_evaluate(problem, e, cache) for e in problem.expectations]


def check_problems(problems: list[Problem], processes: int = 1) -> list[Outcome]:
    """Every expectation of every problem, in the problems' order, as `check_problem` gives
    them one by one; with `processes` > 1 (on Linux), the problems that have expectations
    are checked in that many forked processes at once, the dearest first (a certified
    expectation: a search of the joint box). A worker inherits the built problems and the
    libraries imported before the fork (nothing is pickled but the outcomes), runs on one
    thread (`parallel.one_thread`, one BLAS thread), ignores Ctrl-C (the parent stops the
    workers and exits 130), and hands back the warnings it caught; they are issued here,
    each problem's in turn, so that notes show in the order and number a serial run shows.

    Fork only from a process that has solved nothing yet (the command line's, as
    `toldesign check` does): a child inherits no threads, and a native pool that an earlier
    solve started (HiGHS's, for a catalogue's integer program) would keep it waiting for
    ever; a test runner or a service that has solved before checks with `processes` = 1."""
    todo = [i for i, p in enumerate(problems) if p.expectations]
    processes = min(processes, len(todo))
    if processes <= 1 or not sys.platform.startswith("linux"):
        return [o for problem in problems for o in check_problem(problem)]
    _import_shared([problems[i] for i in todo])
    dearest_first = sorted(todo, key=lambda i: not any(
        isinstance(e, CertifiedWithin) for e in problems[i].expectations))
    global _FORKED
    _FORKED = problems
    sys.stdout.flush()  # a forked worker flushes what it inherits when it exits
    sys.stderr.flush()
    pool = ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("fork"),
                               initializer=signal.signal,
                               initargs=(signal.SIGINT, signal.SIG_IGN))
    try:
        futures = {i: pool.submit(_check_forked, i) for i in dearest_first}
        checked = {i: futures[i].result() for i in todo}
    except BaseException:  # interrupted (or a worker lost): no worker outlives the command
        workers = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for worker in workers:
            worker.terminate()
        raise
    finally:
        _FORKED = []
    pool.shutdown()
    outcomes = []
    for i in todo:
        found, caught = checked[i]
        for message, category, filename, lineno in caught:
            warnings.warn_explicit(message, category, filename, lineno)
        outcomes += found
    return outcomes


_FORKED: list[Problem] = []  # the problems that forked workers check, by index


def _import_shared(problems: list[Problem]) -> None:
    """Import, once before forking, the libraries that more than one worker would import
    for itself (close to a second): the cone programs' (cvxpy) for problems with an
    objective other than rays. (scipy's Sobol sequence is not: its draws are cached,
    `kinematics.sobol`, and a warm run does not import it.)"""
    if sum(p.allocation.objective != "ray" for p in problems) > 1:
        from ..synthesis import catalogue, objectives  # noqa: F401


def _check_forked(index: int):
    """In a forked worker: problem `index`'s outcomes and the warnings raised meanwhile."""
    from ..kinematics import parallel

    with warnings.catch_warnings(record=True) as caught, parallel.one_thread(), \
            parallel.one_blas_thread():
        outcomes = check_problem(_FORKED[index])
    return outcomes, [(w.message, w.category, w.filename, w.lineno) for w in caught]


def _evaluate(problem: Problem, expectation: Expectation, cache: dict) -> Outcome:
    start = time.perf_counter()
    try:
        passed, measured, expected = _MEASURE[type(expectation)](problem, expectation, cache)
        error = ""
    except ToldesignError as exc:
        passed, measured, expected, error = False, "", "", str(exc)
    return Outcome(problem.name, expectation.name, passed, measured, expected, expectation.why,
                   time.perf_counter() - start, error)


def _solution(problem: Problem, semantics, cache: dict, certify: bool = False):
    """The problem's solution under `semantics` (certified, with `certify`), solved once per
    problem: where the problem also holds a certified expectation under the same semantics,
    the sampled solution is the one certification starts from (the same solve)."""
    key = (semantics, certify)
    if key not in cache:
        if not certify and any(isinstance(e, CertifiedWithin) and e.semantics == semantics
                               for e in problem.expectations):
            runs = _solution(problem, semantics, cache, certify=True).certified
            cache[key] = replace(cache[semantics, True], results=[r.sampled for r in runs],
                                 certified=None)
        else:
            cache[key] = problem.solve(semantics, certify=certify)
    return cache[key]


def _tolerates(problem: Problem, e: Tolerates, cache: dict):
    analysis = problem.analyze(e.tolerances, e.semantics)
    worst = max(analysis.envelopes, key=lambda r: r.utilisation)
    measured = f"utilisation {worst.utilisation:.6g} (envelope {worst.index})"
    if e.passes:
        return analysis.passed, measured, "every envelope <= 1"
    return not analysis.passed, measured, "some envelope > 1"


def _group_tolerance(problem: Problem, e: GroupTolerance, cache: dict):
    solution = _solution(problem, e.semantics, cache)
    results = solution.results
    if e.ratio is not None:
        results = [r for r in results if getattr(r, "ratio", None) == e.ratio]
    value = float(results[0].group_tolerances[e.group])
    unit = problem.robot.joints[problem.allocation.groups.members[e.group][0]].unit
    shown = report.quantity
    if e.at_least:
        return value >= e.value, shown(value, unit), f">= {shown(e.value, unit)}"
    allowed = e.atol + e.rtol * abs(e.value)
    return (abs(value - e.value) <= allowed, shown(value, unit),
            f"{shown(e.value, unit)} +- {shown(allowed, unit)}")


def _budget(problem: Problem, e: Budget, cache: dict):
    total = _solution(problem, e.semantics, cache).results[0].total_cost
    return total <= e.max_cost, f"total cost {total:.6g}", f"<= {e.max_cost:.6g}"


def _certified(problem: Problem, e: CertifiedWithin, cache: dict):
    runs = _solution(problem, e.semantics, cache, certify=True).certified
    worst = 1.0
    costs = getattr(runs[0].sampled, "total_cost", None) is not None  # a ray has none
    for run in runs:
        if costs:
            worst = max(worst, run.certified.total_cost / run.sampled.total_cost)
        else:
            ratios = run.sampled.group_tolerances / run.certified.group_tolerances
            worst = max(worst, float(ratios.max()))
    what = "cost" if costs else "tolerance"
    return (worst <= e.factor, f"certified {what} within x{worst:.6g} of sampled",
            f"within x{e.factor:g}")


def _proved(problem: Problem, e: Proved, cache: dict):
    """Proved when every envelope is; else the first disproved envelope (its lower bound,
    reached at a configuration and joint error, is over 1), or the first left open (the
    budget ended with 1 between its bounds)."""
    proof = problem.prove(e.tolerances, e.budget, e.gap)
    expected = "proved <= 1 over the whole joint and error boxes"
    if proof.passed:
        worst = max(proof.envelopes, key=lambda r: r.upper)
        return True, f"proved <= {worst.upper:.6g} (envelope {worst.index})", expected
    failed = [r for r in proof.envelopes if r.status == "disproved"] or [
        r for r in proof.envelopes if r.status == "open"]
    r = failed[0]
    if r.status == "disproved":
        return False, f"disproved: envelope {r.index} ({r.envelope.label}) reaches " \
                      f"{r.lower:.6g} (and is at most {r.upper:.6g})", expected
    return False, f"open after {e.budget:g} s: envelope {r.index} ({r.envelope.label}), " \
                  f"{r.lower:.6g} <= utilisation <= {r.upper:.6g}", expected


_MEASURE = {Tolerates: _tolerates, GroupTolerance: _group_tolerance, Budget: _budget,
            CertifiedWithin: _certified, Proved: _proved}


def summary(outcomes: list[Outcome], files: int, skipped: int = 0) -> str:
    """One line per expectation: pass/FAIL, file, name, measured against expected; then the
    count (the CI-style closing line), of `files` problem files (and `skipped` others)."""
    rows = [("pass" if o.passed else "FAIL", o.problem, o.name,
             o.measured or o.error, o.expected) for o in outcomes]
    failed = sum(not o.passed for o in outcomes)
    silent = files - len({o.problem for o in outcomes})
    note = f", {silent} of them with no expectations" if silent else ""
    note += f"; {skipped} other TOML files skipped" if skipped else ""
    table = report.table(("", "problem", "expectation", "measured", "expected"), rows)
    return (table + "\n" if rows else "") + (
        f"{len(outcomes) - failed} passed, {failed} failed ({files} problem files{note})")


def ensure_writable(path: Path) -> None:
    """Refuse, before anything runs, a JUnit path that cannot be written."""
    try:
        with open(path, "a"):
            pass
    except OSError as exc:
        raise InputError("junit", f"cannot write {str(path)!r} ({exc.strerror})") from None


def write_junit(outcomes: list[Outcome], path: Path) -> None:
    """JUnit XML: one testsuite per problem file, one testcase per expectation; the file's
    text with its control characters escaped (XML 1.0 admits none but tab and line breaks)."""
    suites = ET.Element("testsuites", name="toldesign check", tests=str(len(outcomes)),
                        failures=str(sum(not o.passed for o in outcomes)))
    for problem in dict.fromkeys(o.problem for o in outcomes):
        mine = [o for o in outcomes if o.problem == problem]
        suite = ET.SubElement(suites, "testsuite", name=_xml(problem), tests=str(len(mine)),
                              failures=str(sum(not o.passed for o in mine)),
                              time=f"{sum(o.seconds for o in mine):.3f}")
        for o in mine:
            case = ET.SubElement(suite, "testcase", classname=_xml(problem), name=_xml(o.name),
                                 time=f"{o.seconds:.3f}")
            detail = _xml(f"measured {o.measured}, expected {o.expected}" + (
                f"; why: {o.why}" if o.why else ""))
            if o.error:
                ET.SubElement(case, "error", message=_xml(o.error)).text = _xml(o.error)
            elif not o.passed:
                ET.SubElement(case, "failure", message=detail).text = detail
            else:
                ET.SubElement(case, "system-out").text = detail
    tree = ET.ElementTree(suites)
    ET.indent(tree)
    try:
        tree.write(path, encoding="utf-8", xml_declaration=True)
    except OSError as exc:
        raise InputError("junit", f"cannot write {str(path)!r} ({exc.strerror})") from None


def _xml(text: str) -> str:
    return printable(text, keep="\t\n")
