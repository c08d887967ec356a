"""Millions of configurations in bounded memory: rays in one pass; optima screened, solved
on candidates, verified.

Rays (`Ray`): along t = t0 + P k s the feasible scales form an interval [0, s*] (each
envelope's utilisation is convex in s, and holds at s = 0: the fixed tolerances t0 are
checked alone at every configuration, and refused where they overrun), so one streaming pass
finds s* for all of a problem's rays at once: each chunk is checked at the current scales,
and where a configuration overruns one, the exact root of its constraint
(`Allocator.closed_form_ray` on the overrunning configurations) lowers it. A configuration
that holds at some scale holds at every smaller one, so at the end s* is the smallest root
over all configurations: exact. The ray's program is then solved on the configurations that
set the scales.

Optima (min-cost, max-volume): most sampled rows are redundant. One streaming pass keeps,
chunk by chunk, the configurations that are worst for a probe tolerance vector (every group
at a share of what it could take alone);
the program is solved on those candidates only (itself with a working set); a second
streaming pass checks every configuration at all unverified solutions at once and adds the
violated ones, until none is. The optimum is then the all-configurations optimum: the
candidates' program is a relaxation whose solution satisfies every row. Memory is
O(chunk + candidates) at any M.
"""

import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Literal

import numpy as np

from ..analysis.fused import utilisations
from ..analysis.streaming import Envelopewise, Progress, each_chunk, verify_all
from ..errors import SolverError
from ..kinematics.robot import Robot
from ..kinematics.workspace import Sampler
from ..model.envelopes import Envelope
from ..model.groups import Groups
from ..model.semantics import Semantics
from .allocator import Active, Allocator, Ray, RayResult, fixed_overrun

if TYPE_CHECKING:
    from .objectives import OptimalResult

__all__ = ["ScaleReport", "Spread", "ray_pass", "run_part", "screen_pass", "solve_streaming"]

KEEP = 8  # configurations kept per chunk, envelope and probe
MAX_ROUNDS = 20
PROBE_SAMPLE = 2000  # configurations of the first chunk that set the probes' scale


@dataclass(frozen=True)
class ScaleReport:
    """How a streamed workspace was solved: its size, the configurations the program held
    at the end, its verification passes (0 for one pass), and how: "one-pass" (rays) or
    "screened" (a screening pass, then verification passes)."""

    configurations: int
    candidates: int
    rounds: int
    method: Literal["one-pass", "screened"] = "screened"
    unit: str = "configurations"  # what `configurations` counts: a task workspace's poses

    def to_dict(self) -> dict:
        return {self.unit: self.configurations, "candidates": self.candidates,
                "rounds": self.rounds, "method": self.method}


Spread = Callable[[str, tuple], list]


def solve_streaming(robot: Robot, sampler: Sampler, envelopes: list[Envelope], groups: Groups,
                    semantics: Semantics, fixed: np.ndarray,
                    solves: list[Callable[[Allocator], "RayResult | OptimalResult"]],
                    progress: Progress | None = None, one_pass: bool = True,
                    spread: Spread | None = None):
    """Each of `solves` (a `Ray`, or e.g. `lambda a: min_cost(a, ...)`) over every
    configuration of `sampler`: a list of (result, ScaleReport). The rays share one pass
    (unless `one_pass` is off: then they are screened and verified like the optima); the
    other solves share one screening pass, and every solve still unverified is verified in
    the same pass (one kernel evaluation per configuration for all of them). `progress(
    stage, done, total)` is called after every chunk.

    `spread(name, arguments)`, if given, runs each pass elsewhere (e.g. on a cluster's
    workers) on the parts of the workspace (`Sampler.parts`), one result per part:
    `run_part(name, ..., semantics, arguments[1:])` on each (arguments[0] is the
    semantics), which this merges as one pass over all would give it."""
    rays = [i for i, f in enumerate(solves) if one_pass and isinstance(f, Ray)]
    others = [i for i in range(len(solves)) if i not in rays]
    out: list = [None] * len(solves)
    passes = _Passes(robot, sampler, envelopes, groups, semantics, fixed, progress, spread)
    if rays:
        found = _rays(robot, sampler, envelopes, groups, semantics, fixed,
                      [solves[i] for i in rays], passes)
        for i, result in zip(rays, found, strict=True):
            out[i] = result
    if others:
        found = _verified(robot, sampler, envelopes, groups, semantics, fixed,
                          [solves[i] for i in others], passes)
        for i, result in zip(others, found, strict=True):
            out[i] = result
    return out


class _Passes:
    """The streamed passes over a workspace, here (threads) or spread over its parts."""

    def __init__(self, robot, sampler, envelopes, groups, semantics, fixed, progress, spread):
        self.args = (robot, sampler, envelopes, groups, semantics, fixed)
        self.progress, self.spread = progress, spread

    def rays(self, rays: list[Ray]):
        """(scales, setting): each ray's exact scale and the configurations that set it."""
        if self.spread is None:
            return ray_pass(*self.args, rays, self.progress)
        found = self.spread("rays", (self.args[4], rays))
        scales = np.min([f[0] for f in found], axis=0).tolist()
        return scales, {i: q for _, setting in found for i, q in setting.items()}

    def screen(self):
        """Candidates (Q, their indices), in the order of the configurations."""
        if self.spread is None:
            return screen_pass(*self.args, self.progress)
        return _in_order(self.spread("screen", (self.args[4],)))

    def verify(self, T: np.ndarray, excludes: list):
        """`verify_all` of T over every configuration: per tolerance vector, the worst per
        envelope and the violated configurations in order."""
        robot, sampler, envelopes, _, semantics, _ = self.args
        if self.spread is None:
            return verify_all(robot, sampler, envelopes, T, semantics, excludes, self.progress)
        found = self.spread("verify", (semantics, T, excludes))
        out = []
        for d in range(len(T)):
            worst = [max((f[d][0][e] for f in found),  # a tie: the first configuration
                         key=lambda w: (w.utilisation, -w.configuration))
                     for e in range(len(envelopes))]
            Q, index = _in_order([(f[d][1], f[d][2]) for f in found])
            out.append((worst, Q, index))
        return out


def run_part(name: str, robot, sampler, envelopes, groups, semantics, fixed, arguments,
             progress: Progress | None = None):
    """Pass `name` ("rays", "screen", "verify") over one part of a workspace (a `Sampler`
    of `Sampler.parts`): what a worker runs for a `spread`. `progress(stage, done, total)`
    after every chunk (an exception it raises stops the pass there: a cancel)."""
    if name == "rays":
        (rays,) = arguments
        return ray_pass(robot, sampler, envelopes, groups, semantics, fixed, rays, progress)
    if name == "screen":
        return screen_pass(robot, sampler, envelopes, groups, semantics, fixed, progress)
    if name == "verify":
        T, excludes = arguments
        return verify_all(robot, sampler, envelopes, T, semantics, excludes, progress)
    raise ValueError(f"unknown pass {name!r}")


def _in_order(parts) -> tuple[np.ndarray, np.ndarray]:
    """Parts' (Q, indices) as one, sorted by index: what one pass in order gives."""
    Q = np.vstack([q for q, _ in parts])
    index = np.concatenate([i for _, i in parts])
    order = np.argsort(index, kind="stable")
    return Q[order], index[order]


def ray_pass(robot, sampler, envelopes, groups, semantics, fixed, rays: list[Ray],
             progress=None):
    """Every ray's exact scale over the configurations of `sampler` in one pass, and the
    configurations that lowered a scale (index -> configuration): a configuration that
    overruns a ray at its current scale lowers it to its exact root."""
    first = _first(sampler)
    start_from = Allocator(robot, first, envelopes, groups, semantics, fixed)
    t0 = start_from.t0
    directions = np.array([start_from.P @ np.asarray(r.k, dtype=float) for r in rays])
    # unbounded on the first configurations: refused there, as the screened pipeline does
    scales = [start_from.closed_form_ray(r.k)[0] for r in rays]
    setting: dict[int, np.ndarray] = {}  # configurations that lowered a scale, by index
    lock = threading.Lock()

    def lower(start, Q):
        with lock:
            now = np.array(scales)
        T = t0 + now[:, None] * directions
        alone = bool(np.any(t0))
        U, _ = utilisations(robot, Q, envelopes, np.vstack([T, t0]) if alone else T,
                            semantics, rows=False, scratch=True)  # (E, D (+1), M)
        worst = np.maximum.reduce(U) if len(U) else np.zeros(U.shape[1:])
        if alone and not np.all(worst[-1] <= 1):
            m = int(np.argmax(~(worst[-1] <= 1)))
            e = int(np.nanargmax(U[:, -1, m])) if not np.isnan(worst[-1, m]) else 0
            raise fixed_overrun(robot, envelopes, t0, e, float(worst[-1, m]), start + m)
        found = {}
        for d in range(len(rays)):
            rows = np.flatnonzero(~(worst[d] <= 1))  # NaN too: the allocator refuses it
            if rows.size:
                root, active = Allocator(robot, Q[rows], envelopes, groups, semantics,
                                         fixed).closed_form_ray(rays[d].k)
                m = int(rows[active.configuration])
                found[d] = (root, start + m, Q[m].copy())  # a copy: not a view of the chunk
        with lock:
            for d, (root, index, q) in found.items():
                scales[d] = min(scales[d], root)
                setting[index] = q
        return len(Q)

    for _ in each_chunk(sampler, lower, progress, "solving rays"):
        pass
    return scales, setting


def _rays(robot, sampler, envelopes, groups, semantics, fixed, rays: list[Ray], passes):
    """Every ray's exact scale in one pass over the configurations, each ray's program then
    solved on the configurations that set its scale and the first PROBE_SAMPLE (exact: the
    scale is the smallest root over every configuration, and the configuration that gives
    it is among those)."""
    first = _first(sampler)
    _, setting = passes.rays(rays)
    indices = [i for i in sorted(setting) if i >= len(first)]  # the first are there already
    Q = np.vstack([first, *[setting[i][None] for i in indices]])
    index = np.concatenate([np.arange(len(first)), np.array(indices, dtype=int)])
    allocator = Allocator(robot, Q, envelopes, groups, semantics, fixed)
    out = []
    for ray in rays:
        result = ray(allocator)
        active = replace(result.active, configuration=int(index[result.active.configuration]))
        out.append((replace(result, active=active),
                    ScaleReport(sampler.size, len(Q), 0, "one-pass", sampler.unit)))
    return out


def _first(sampler: Sampler) -> np.ndarray:
    """The first PROBE_SAMPLE configurations."""
    Q = sampler.chunk_at(0) if sampler.counter_based else next(iter(sampler.chunks()))[1]
    return Q[:PROBE_SAMPLE]


def _verified(robot, sampler, envelopes, groups, semantics, fixed, solves, passes):
    """Each solve on screened candidates, verified over every configuration, repeated."""
    screened = passes.screen()
    states = [screened for _ in solves]  # each solve's candidates (Q, their indices)
    out: list = [None] * len(solves)
    pending = list(range(len(solves)))
    for round_ in range(1, MAX_ROUNDS + 1):
        solved = {}
        for i in pending:
            allocator = Allocator(robot, states[i][0], envelopes, groups, semantics, fixed)
            solved[i] = (allocator, solves[i](allocator))
        checks = passes.verify(np.array([solved[i][1].tolerances for i in pending]),
                               [states[i][1] for i in pending])
        still = []
        for i, (worst, extra_Q, extra_index) in zip(pending, checks, strict=True):
            allocator, result = solved[i]
            if not len(extra_index):
                out[i] = (_relabel(result, worst, allocator),
                          ScaleReport(sampler.size, len(states[i][1]), round_,
                                      unit=sampler.unit))
                continue
            Q, index = states[i]
            states[i] = (np.vstack([Q, extra_Q]), np.concatenate([index, extra_index]))
            still.append(i)
        pending = still
        if not pending:
            return out
    raise SolverError(f"verification did not settle in {MAX_ROUNDS} rounds")


def screen_pass(robot, sampler, envelopes, groups, semantics, fixed, progress=None):
    """Candidates: per chunk, the configurations worst for the probe tolerance vector."""
    probes = _probes(Allocator(robot, _first(sampler), envelopes, groups, semantics, fixed))

    def keep(start, Q):
        U, _ = utilisations(robot, Q, envelopes, probes, semantics, rows=False,
                            scratch=True)  # (E, P, M)
        chosen = set()
        for values in U:  # one envelope's (probes, M)
            top = np.argpartition(-values, min(KEEP, len(Q) - 1), axis=1)[:, :KEEP]
            chosen.update(top.ravel().tolist())
        chosen = sorted(chosen)
        return Q[chosen], start + np.array(chosen, dtype=int)

    kept = list(each_chunk(sampler, keep, progress, "screening"))  # none: a part with no chunk
    return (np.vstack([np.empty((0, robot.dof)), *[Q for Q, _ in kept]]),
            np.concatenate([np.empty(0, dtype=int), *[i for _, i in kept]]))


def _probes(first: Allocator) -> np.ndarray:
    """The probe tolerance vector (1, N): every group at 1/G of the scale it could take
    alone on the first configurations (an unconstrained group at zero).

    One probe, not one per group as well: on the bundled min-cost and max-volume problems
    at 1e6 configurations the extra G + 1 probes found no configuration that spared a
    verification pass, and cost half the solve time (puma560-cost: 1.21 s against 0.65 s,
    both one verification pass; stanford max-volume: 1.24 s against 0.66 s, both two)."""
    G = len(first.groups.names)
    free = set(first.unconstrained_groups())
    scale = np.array([0.0 if g in free else first.closed_form_ray(np.eye(G)[g])[0]
                      for g in range(G)])
    return (first.t0 + first.P @ (scale / G))[None]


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


