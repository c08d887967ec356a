"""Millions of configurations in bounded memory: screen, solve on candidates, verify, repeat.

Most sampled rows are redundant. One streaming pass keeps, chunk by chunk, the configurations
that are worst for a handful of probe tolerance vectors; the program is solved on those
candidates only (itself with a working set); a second streaming pass checks every
configuration at the solution and adds the violated ones, until none is. The optimum is then
the all-configurations optimum: the candidates' program is a relaxation whose solution
satisfies every row. Memory is O(chunk + candidates) at any M.
"""

from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from .allocation import VIOLATION, Active, Allocator, Groups, RayResult
from .direct import EnvelopeResult, jacobians, peak
from .envelopes import Envelope, Semantics
from .errors import SolverError
from .objectives import OptimalResult
from .robot import Robot
from .workspace import Sampler

PROBES = 6  # probe tolerance vectors for screening
KEEP = 8  # configurations kept per chunk, envelope and probe
ADD = 64  # violated configurations added per chunk and envelope in a verification pass
MAX_ROUNDS = 20
Progress = Callable[[str, int, int], None]  # (stage, configurations done, of how many)
PROBE_SAMPLE = 2000  # configurations of the first chunk that set the probes' scale
WORKERS = 2


@dataclass(frozen=True)
class Envelopewise:
    """One envelope's largest utilisation over all configurations, and where."""

    utilisation: float
    row: int
    configuration: int
    q: np.ndarray | None = None


@dataclass(frozen=True)
class ScaleReport:
    configurations: int
    candidates: int
    rounds: int


def solve_streaming(robot: Robot, sampler: Sampler, envelopes: list[Envelope], groups: Groups,
                    semantics: Semantics, fixed: np.ndarray,
                    solves: list[Callable[[Allocator], RayResult | OptimalResult]],
                    progress: Progress | None = None):
    """Each of `solves` (e.g. `lambda a: a.ray(k)`) over every configuration of `sampler`,
    from one shared screening pass: a list of (result, ScaleReport). `progress(stage, done,
    total)` is called after every chunk."""
    screened = _screen(robot, sampler, envelopes, groups, semantics, fixed, progress)
    out = []
    for solve in solves:
        Q, index = screened
        for round_ in range(1, MAX_ROUNDS + 1):
            allocator = Allocator(robot, Q, envelopes, groups, semantics, fixed)
            result = solve(allocator)
            worst, extra_Q, extra_index = verify(robot, sampler, envelopes, result.tolerances,
                                                 semantics, exclude=index, progress=progress)
            if not len(extra_index):
                out.append((_relabel(result, worst, allocator),
                            ScaleReport(sampler.size, len(index), round_)))
                break
            Q, index = np.vstack([Q, extra_Q]), np.concatenate([index, extra_index])
        else:
            raise SolverError(f"verification did not settle in {MAX_ROUNDS} rounds")
    return out


def verify(robot: Robot, sampler: Sampler, envelopes: list[Envelope], t: np.ndarray,
           semantics: Semantics, exclude: np.ndarray | None = None,
           progress: Progress | None = None):
    """Every configuration checked at t: per envelope its worst, and the violated
    configurations (worst first, at most ADD per chunk and envelope) not in `exclude`."""
    def check(start, Q):
        J = jacobians(robot, Q, envelopes)
        worst, violated = [], set()
        for envelope in envelopes:
            values, rows = envelope.utilisation(envelope.scaled_rows(J[envelope.frame]), t,
                                                semantics)
            m = int(np.argmax(values))
            worst.append(Envelopewise(float(values[m]), int(rows[m]), start + m, Q[m].copy()))
            over = np.flatnonzero(values > 1 + VIOLATION)
            violated.update(over[np.argsort(values[over])[::-1][:ADD]].tolist())
        fresh = [m for m in sorted(violated) if start + m not in known]
        return worst, Q[fresh], start + np.array(fresh, dtype=int)

    known = set() if exclude is None else set(exclude.tolist())
    best = [Envelopewise(-1.0, -1, -1) for _ in envelopes]
    added_Q, added_index = [np.empty((0, robot.dof))], [np.empty(0, dtype=int)]
    for worst, Q, index in _each_chunk(sampler, check, progress, "verifying"):
        best = [w if w.utilisation > b.utilisation else b for w, b in zip(worst, best,
                                                                          strict=True)]
        added_Q.append(Q)
        added_index.append(index)
    return best, np.vstack(added_Q), np.concatenate(added_index)


def _screen(robot, sampler, envelopes, groups, semantics, fixed, progress=None):
    """Candidates: per chunk, the configurations worst for each probe tolerance vector."""
    first = next(iter(sampler.chunks()))[1][:PROBE_SAMPLE]
    probes = _probes(Allocator(robot, first, envelopes, groups, semantics, fixed))

    def keep(start, Q):
        J = jacobians(robot, Q, envelopes)
        chosen = set()
        for envelope in envelopes:
            values = envelope.utilisations(envelope.scaled_rows(J[envelope.frame]), probes,
                                           semantics, rows=False)[0]  # (M, probes)
            top = np.argpartition(-values, min(KEEP, len(values) - 1), axis=0)[:KEEP]
            chosen.update(top.ravel().tolist())
        chosen = sorted(chosen)
        return Q[chosen], start + np.array(chosen, dtype=int)

    kept = list(_each_chunk(sampler, keep, progress, "screening"))
    return np.vstack([Q for Q, _ in kept]), np.concatenate([i for _, i in kept])


def _each_chunk(sampler: Sampler, work, progress: Progress | None = None, stage: str = ""):
    """work(start, Q) for every chunk, in order, WORKERS at a time: numpy releases the GIL,
    so the two cores share the rows and norms; at most WORKERS + 1 chunks are held."""
    done = 0

    def finished(future):
        nonlocal done
        result, size = future.result()
        done += size
        if progress is not None:
            progress(stage, done, sampler.size)
        return result

    with ThreadPoolExecutor(WORKERS) as pool:
        pending = deque()
        for start, Q in sampler.chunks():
            pending.append(pool.submit(lambda s, q: (work(s, q), len(q)), start, Q))
            if len(pending) > WORKERS:
                yield finished(pending.popleft())
        while pending:
            yield finished(pending.popleft())


def _probes(first: Allocator) -> np.ndarray:
    """Tolerance vectors spread over the groups, each group at the scale it could take
    alone on the first chunk (an unconstrained group is left at zero)."""
    G = len(first.groups.names)
    free = set(first.unconstrained_groups())
    scale = np.array([0.0 if g in free else first.closed_form_ray(np.eye(G)[g])[0]
                      for g in range(G)])
    weights = [np.eye(G)[g] for g in range(G)] + [np.full(G, 1.0 / G)]
    rng = np.random.default_rng(0)
    weights += list(rng.dirichlet(np.ones(G), size=max(PROBES - len(weights), 0)))
    return np.array([first.t0 + first.P @ (scale * w) for w in weights])


def _relabel(result, worst: list[Envelopewise], allocator: Allocator):
    """The result with its utilisation and tight configurations over all configurations."""
    top = int(np.argmax([w.utilisation for w in worst]))
    if isinstance(result, RayResult):
        return replace(result, utilisation=worst[top].utilisation, active=_at(allocator, top,
                                                                              worst[top]))
    shadows = [replace(s, utilisation=worst[i].utilisation, where=_at(allocator, i, worst[i]))
               for i, s in enumerate(result.envelopes)]
    return replace(result, utilisation=worst[top].utilisation, envelopes=shadows)


def _at(allocator: Allocator, envelope: int, worst: Envelopewise) -> Active:
    named = allocator.active(envelope, worst.row, 0)
    return replace(named, configuration=worst.configuration)


def direct_streaming(robot: Robot, sampler: Sampler, envelopes: list[Envelope], t: np.ndarray,
                     semantics: Semantics = "worst-case",
                     progress: Progress | None = None) -> list[EnvelopeResult]:
    """The direct analysis over a streamed workspace: one pass, bounded memory."""
    worst, _, _ = verify(robot, sampler, envelopes, t, semantics, exclude=None,
                         progress=progress)
    return [peak(i, envelope, w.utilisation, w.row, w.configuration, w.q)
            for i, (envelope, w) in enumerate(zip(envelopes, worst, strict=True))]
