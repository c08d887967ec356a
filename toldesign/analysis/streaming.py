"""Workspaces too large to hold: every configuration checked, chunk by chunk, in bounded memory.

`verify` evaluates given tolerances at every configuration of a sampler, keeping per
envelope the worst configuration and the violated ones; `direct_streaming` is the direct
analysis built on it, and the synthesis layer's screening and verification passes use it
too. Utilisations come from the problem's fused kernel (`fused`). Chunks run on
`parallel.workers()` threads (the kernels and numpy release the GIL), each chunk on one of
them, drawn there when the workspace is counter-based (`Sampler.counter_based`); at most
one more chunk than there are workers is held.
"""

from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..kinematics import parallel
from ..kinematics.robot import Robot
from ..kinematics.workspace import Sampler
from ..model.envelopes import Envelope
from ..model.semantics import Semantics
from .direct import EnvelopeResult, peak
from .fused import utilisations

__all__ = ["ADD", "VIOLATION", "Envelopewise", "Progress", "direct_streaming",
           "each_chunk", "verify", "verify_all"]

ADD = 64  # violated configurations added per chunk and envelope in a verification pass
VIOLATION = 1e-9  # relative: a configuration over 1 + this is violated
Progress = Callable[[str, int, int], None]  # (stage, done, of how many: `Sampler.unit`)


@dataclass(frozen=True)
class Envelopewise:
    """One envelope's largest utilisation over all configurations, and where."""

    utilisation: float
    row: int
    configuration: int
    q: np.ndarray | None = None


def verify(robot: Robot, sampler: Sampler, envelopes: list[Envelope], t: np.ndarray,
           semantics: Semantics, exclude: np.ndarray | None = None,
           progress: Progress | None = None):
    """Every configuration checked at t: per envelope its worst, and the violated
    configurations (worst first, at most ADD per chunk and envelope) not in `exclude`."""
    return verify_all(robot, sampler, envelopes, np.asarray(t, dtype=float)[None], semantics,
                      [exclude], progress)[0]


def verify_all(robot: Robot, sampler: Sampler, envelopes: list[Envelope], T: np.ndarray,
               semantics: Semantics, excludes: list[np.ndarray | None],
               progress: Progress | None = None):
    """`verify` of every tolerance vector T[d] (D, N) in one pass: one Jacobian evaluation
    per configuration, D utilisations. Per d: (worst per envelope, violated configurations
    not in excludes[d], their indices)."""
    D = len(T)
    known = [set() if e is None else set(np.asarray(e).tolist()) for e in excludes]

    def check(start, Q):
        U, L = utilisations(robot, Q, envelopes, T, semantics, scratch=True)  # (E, D, M)
        worst = [[] for _ in range(D)]
        violated = [set() for _ in range(D)]
        for values, rows in zip(U, L, strict=True):  # one envelope's (D, M)
            for d in range(D):
                v = values[d]
                m = int(np.argmax(v))
                worst[d].append(Envelopewise(float(v[m]), int(rows[d, m]), start + m,
                                             Q[m].copy()))
                over = np.flatnonzero(v > 1 + VIOLATION)
                violated[d].update(over[np.argsort(v[over])[::-1][:ADD]].tolist())
        fresh = [[m for m in sorted(violated[d]) if start + m not in known[d]]
                 for d in range(D)]
        return worst, [(Q[f], start + np.array(f, dtype=int)) for f in fresh]

    best = [[Envelopewise(-1.0, -1, -1) for _ in envelopes] for _ in range(D)]
    added = [([np.empty((0, robot.dof))], [np.empty(0, dtype=int)]) for _ in range(D)]
    for worst, fresh in each_chunk(sampler, check, progress, "verifying"):
        for d in range(D):
            best[d] = [w if w.utilisation > b.utilisation else b
                       for w, b in zip(worst[d], best[d], strict=True)]
            added[d][0].append(fresh[d][0])
            added[d][1].append(fresh[d][1])
    return [(best[d], np.vstack(added[d][0]), np.concatenate(added[d][1])) for d in range(D)]


def each_chunk(sampler: Sampler, work, progress: Progress | None = None, stage: str = ""):
    """work(start, Q) for every chunk, in order, one per worker thread at a time: the kernels
    and numpy release the GIL, so the cores share the work; a counter-based chunk is drawn
    by the thread that works on it, and each chunk's batches stay on its thread. At most one
    chunk more than there are workers is held."""
    done = 0

    def finished(future):
        nonlocal done
        result, size = future.result()
        done += size
        if progress is not None:
            progress(stage, done, sampler.size)
        return result

    def run(start, Q=None):
        with parallel.one_thread():
            Q = sampler.chunk_at(start) if Q is None else Q
            return work(start, Q), sampler.weight(start)

    workers = parallel.workers()
    with ThreadPoolExecutor(workers) as pool:
        pending = deque()
        submitted = ((pool.submit(run, start) for start in sampler.starts())
                     if sampler.counter_based else
                     (pool.submit(run, start, Q) for start, Q in sampler.chunks()))
        for future in submitted:
            pending.append(future)
            if len(pending) > workers:
                yield finished(pending.popleft())
        while pending:
            yield finished(pending.popleft())


def direct_streaming(robot: Robot, sampler: Sampler, envelopes: list[Envelope], t: np.ndarray,
                     semantics: Semantics | str = "worst-case",
                     progress: Progress | None = None) -> list[EnvelopeResult]:
    """The direct analysis over a streamed workspace: one pass, bounded memory."""
    worst, _, _ = verify(robot, sampler, envelopes, t, semantics, exclude=None,
                         progress=progress)
    return [peak(i, envelope, w.utilisation, w.row, w.configuration, w.q)
            for i, (envelope, w) in enumerate(zip(envelopes, worst, strict=True))]
