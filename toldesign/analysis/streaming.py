"""Workspaces too large to hold: every configuration checked, chunk by chunk, in bounded memory.

`verify` evaluates given tolerances at every configuration of a sampler, keeping per
envelope the worst configuration and the violated ones; `direct_streaming` is the direct
analysis built on it, and the synthesis layer's screening and verification passes use it
too. Chunks run on WORKERS threads (numpy releases the GIL); at most WORKERS + 1 are held.
"""

from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..kinematics.robot import Robot
from ..kinematics.workspace import Sampler
from ..model.envelopes import Envelope
from ..model.semantics import Semantics
from .direct import EnvelopeResult, jacobians, peak

__all__ = ["ADD", "VIOLATION", "WORKERS", "Envelopewise", "Progress", "direct_streaming",
           "each_chunk", "verify"]

ADD = 64  # violated configurations added per chunk and envelope in a verification pass
VIOLATION = 1e-9  # relative: a configuration over 1 + this is violated
WORKERS = 2
Progress = Callable[[str, int, int], None]  # (stage, configurations done, of how many)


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
    for worst, Q, index in each_chunk(sampler, check, progress, "verifying"):
        best = [w if w.utilisation > b.utilisation else b for w, b in zip(worst, best,
                                                                          strict=True)]
        added_Q.append(Q)
        added_index.append(index)
    return best, np.vstack(added_Q), np.concatenate(added_index)


def each_chunk(sampler: Sampler, work, progress: Progress | None = None, stage: str = ""):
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


def direct_streaming(robot: Robot, sampler: Sampler, envelopes: list[Envelope], t: np.ndarray,
                     semantics: Semantics | str = "worst-case",
                     progress: Progress | None = None) -> list[EnvelopeResult]:
    """The direct analysis over a streamed workspace: one pass, bounded memory."""
    worst, _, _ = verify(robot, sampler, envelopes, t, semantics, exclude=None,
                         progress=progress)
    return [peak(i, envelope, w.utilisation, w.row, w.configuration, w.q)
            for i, (envelope, w) in enumerate(zip(envelopes, worst, strict=True))]
