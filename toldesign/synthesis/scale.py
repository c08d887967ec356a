"""Millions of configurations in bounded memory: screen, solve on candidates, verify, repeat.

Most sampled rows are redundant. One streaming pass keeps, chunk by chunk, the configurations
that are worst for a handful of probe tolerance vectors; the program is solved on those
candidates only (itself with a working set); a second streaming pass checks every
configuration at the solution and adds the violated ones, until none is. The optimum is then
the all-configurations optimum: the candidates' program is a relaxation whose solution
satisfies every row. Memory is O(chunk + candidates) at any M.
"""

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..analysis.direct import jacobians
from ..analysis.streaming import Envelopewise, Progress, each_chunk, verify_all
from ..errors import SolverError
from ..kinematics.robot import Robot
from ..kinematics.workspace import Sampler
from ..model.envelopes import Envelope
from ..model.groups import Groups
from ..model.semantics import Semantics
from .allocator import Active, Allocator, RayResult
from .objectives import OptimalResult

__all__ = ["ScaleReport", "solve_streaming"]

PROBES = 6  # probe tolerance vectors for screening
KEEP = 8  # configurations kept per chunk, envelope and probe
MAX_ROUNDS = 20
PROBE_SAMPLE = 2000  # configurations of the first chunk that set the probes' scale


@dataclass(frozen=True)
class ScaleReport:
    """How a streamed workspace was solved: its size, the candidates screened, the passes."""

    configurations: int
    candidates: int
    rounds: int

    def to_dict(self) -> dict:
        return {"configurations": self.configurations, "candidates": self.candidates,
                "rounds": self.rounds}


def solve_streaming(robot: Robot, sampler: Sampler, envelopes: list[Envelope], groups: Groups,
                    semantics: Semantics, fixed: np.ndarray,
                    solves: list[Callable[[Allocator], RayResult | OptimalResult]],
                    progress: Progress | None = None):
    """Each of `solves` (e.g. `lambda a: a.ray(k)`) over every configuration of `sampler`,
    from one shared screening pass: a list of (result, ScaleReport). Every solve still
    unverified is verified in the same pass (one Jacobian evaluation per configuration for
    all of them): a problem's six ratios cost one verification pass, not six. `progress(
    stage, done, total)` is called after every chunk."""
    screened = _screen(robot, sampler, envelopes, groups, semantics, fixed, progress)
    states = [screened for _ in solves]  # each solve's candidates (Q, their indices)
    out: list = [None] * len(solves)
    pending = list(range(len(solves)))
    for round_ in range(1, MAX_ROUNDS + 1):
        solved = {}
        for i in pending:
            allocator = Allocator(robot, states[i][0], envelopes, groups, semantics, fixed)
            solved[i] = (allocator, solves[i](allocator))
        checks = verify_all(robot, sampler, envelopes,
                            np.array([solved[i][1].tolerances for i in pending]), semantics,
                            [states[i][1] for i in pending], progress)
        still = []
        for i, (worst, extra_Q, extra_index) in zip(pending, checks, strict=True):
            allocator, result = solved[i]
            if not len(extra_index):
                out[i] = (_relabel(result, worst, allocator),
                          ScaleReport(sampler.size, len(states[i][1]), round_))
                continue
            Q, index = states[i]
            states[i] = (np.vstack([Q, extra_Q]), np.concatenate([index, extra_index]))
            still.append(i)
        pending = still
        if not pending:
            return out
    raise SolverError(f"verification did not settle in {MAX_ROUNDS} rounds")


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

    kept = list(each_chunk(sampler, keep, progress, "screening"))
    return np.vstack([Q for Q, _ in kept]), np.concatenate([i for _, i in kept])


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


