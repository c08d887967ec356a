"""Proved bounds: each envelope's largest utilisation over the whole joint box and the whole
joint-error box, through the exact kinematics, by branch and bound.

For each envelope, the joint box (less what `analysis.reductions` shows does not matter) is
split into boxes; `analysis.box_bounds` bounds the utilisation over each box x [-t, t] in
outward-rounded interval arithmetic, and the largest bound over the boxes is a proved upper
bound. The lower bound is the best utilisation found, evaluated in floating point through
fk(q + dq) (`analysis.validate`, as `validate` measures it) at the boxes' centres and their
first-order worst sign vertices, then polished by a local maximisation over q and dq
together (projected gradient ascent, CasADi gradients). Best first: each step splits the
boxes of largest bound (those not already within the gap of the lower bound; up to BATCH,
as many as a step of about STEP seconds takes), each in two along the joint whose part of
the bound is largest (`box_bounds`' sensitivity), until every box's bound is within the gap
(relative) of the lower bound, or the time budget ends. A box's maximum is at most its
parent's, so each box is judged by the least bound along its path from the root.

Status: "proved" when the upper bound is at most 1, "disproved" when the lower bound
exceeds 1 + PASS_SLACK (as `validate` fails it: the configuration and error given are a
counterexample), "open" otherwise (the budget ended between the two).

The boxes form a bisection tree; `Partition` keeps it compactly (each split's joint in
pre-order, each leaf's bound) for a proof file that `analysis.check_proof` re-checks.
"""

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..analysis.box_bounds import Chain, EnvelopeBound, Piece, pieces
from ..analysis.direct import PASS_SLACK
from ..analysis.intervals import nearest, up
from ..analysis.reductions import Reduction, reduce
from ..analysis.validate import first_order_vertices, nonlinear_errors, nonlinear_utilisation
from ..errors import InputError
from ..kinematics.robot import Robot, chain_pose
from ..model.envelopes import Envelope
from ..model.semantics import Semantics, as_semantics

if TYPE_CHECKING:
    from ..model.problem import Problem

__all__ = ["BATCH", "METHODS", "EnvelopeProof", "Partition", "Proof", "prove", "prove_problem"]

BATCH = 1024  # boxes split per step, at most; fewer while a step takes over STEP seconds
STEP = 0.5  # seconds a step aims at (the batch doubles below a quarter of it, halves above)
MAX_BOXES = 4_000_000  # boxes per envelope (memory: ~150 bytes each); the search stops there
POLISH_EVERY = 4  # steps between polishes of an improved lower bound
POLISH_ITERATIONS = 300  # gradient steps of one polish
POLISH_TOP = 3  # leaves of largest bound polished from, besides the witness
STATUSES = ("proved", "disproved", "open")
CHECK_MARGIN = 1e-11  # relative: each leaf's stored bound above the computed one, so that
# an independent interval library, which rounds differently, confirms it

Progress = Callable[[dict], None]


METHODS = ("natural", "vertices")  # how a leaf's bound was had (`box_bounds.bound_piece`)


@dataclass(frozen=True)
class Partition:
    """A bisection tree over root boxes (R, N, 2): `splits` in pre-order, the joint a node
    is split along (its children: lower half first, at the midpoint (lo + hi) / 2 rounded
    to the nearest double), or -1 for a leaf; `bounds` each leaf's bound, in the same
    order, and `methods` how (an index into METHODS): "natural", the linear part from the
    natural interval extension alone, wherever that is within the proof's upper bound
    (cheaper to check), else "vertices", each row the lesser of the two."""

    roots: np.ndarray
    splits: np.ndarray
    bounds: np.ndarray
    methods: np.ndarray

    def leaves(self):
        """(lo, hi, bound, method) of every leaf, in pre-order: the boxes the splits make."""
        position, leaf = 0, 0
        for root in self.roots:
            stack = [(root[:, 0].copy(), root[:, 1].copy())]
            while stack:
                lo, hi = stack.pop()
                if position >= len(self.splits):
                    raise ValueError("the splits end before the tree does")
                dim = int(self.splits[position])
                position += 1
                if dim < 0:
                    if leaf >= len(self.bounds):
                        raise ValueError("more leaves than bounds")
                    yield lo, hi, float(self.bounds[leaf]), METHODS[int(self.methods[leaf])]
                    leaf += 1
                    continue
                middle = 0.5 * (lo[dim] + hi[dim])
                upper_lo, lower_hi = lo.copy(), hi.copy()
                upper_lo[dim], lower_hi[dim] = middle, middle
                stack.append((upper_lo, hi))
                stack.append((lo, lower_hi))
        if position != len(self.splits) or leaf != len(self.bounds):
            raise ValueError("splits or bounds left over after the tree")

    def to_dict(self) -> dict:
        return {"roots": self.roots.tolist(), "splits": self.splits.tolist(),
                "bounds": self.bounds.tolist(),
                "methods": [METHODS[int(m)] for m in self.methods]}

    @classmethod
    def from_dict(cls, data: dict) -> "Partition":
        return cls(np.asarray(data["roots"], dtype=float),
                   np.asarray(data["splits"], dtype=np.int64),
                   np.asarray(data["bounds"], dtype=float),
                   np.array([METHODS.index(m) for m in data["methods"]], dtype=np.int8))


@dataclass(frozen=True)
class EnvelopeProof:
    """One envelope's proved upper bound, the best lower bound with where it is reached
    (configuration, joint error and the error vector there: position error and rotation
    vector in the envelope's frame, SI), and how the search went."""

    index: int
    envelope: Envelope
    upper: float
    lower: float
    configuration: np.ndarray
    dq: np.ndarray
    error: np.ndarray
    boxes: int  # leaves of the partition
    evaluated: int  # boxes bounded
    seconds: float
    reduction: Reduction | None  # None for listed configurations
    partition: Partition = field(repr=False)
    pieces: tuple[Piece, ...] = ()

    @property
    def status(self) -> str:
        if self.upper <= 1.0:
            return "proved"
        if self.lower > 1.0 + PASS_SLACK:
            return "disproved"
        return "open"

    @property
    def gap(self) -> float:
        """(upper - lower) / lower; 0 when both are 0."""
        if self.upper <= self.lower:
            return 0.0
        return (self.upper - self.lower) / self.lower if self.lower > 0 else math.inf

    def to_dict(self, names: list[str]) -> dict:
        return {"index": self.index, "type": self.envelope.kind, "label": self.envelope.label,
                "status": self.status, "upper": self.upper, "lower": self.lower,
                "gap": None if math.isinf(self.gap) else self.gap,
                "worst_configuration": self.configuration.tolist(),
                "worst_dq": self.dq.tolist(), "worst_error": self.error.tolist(),
                "boxes": self.boxes, "evaluated": self.evaluated, "seconds": self.seconds,
                "reduction": None if self.reduction is None else self.reduction.to_dict(names),
                "notes": [] if self.reduction is None else self.reduction.notes(names)}


@dataclass(frozen=True)
class Proof:
    """Every envelope's `EnvelopeProof` for tolerances t, and the search's limits."""

    problem: "Problem"
    tolerances: np.ndarray
    envelopes: list[EnvelopeProof]
    budget: float
    gap: float
    seconds: float
    domain: str = "the whole joint box"  # or the listed configurations

    @property
    def status(self) -> str:
        """disproved if an envelope is, proved if every one is, else open."""
        statuses = {e.status for e in self.envelopes}
        return "disproved" if "disproved" in statuses else (
            "proved" if statuses == {"proved"} else "open")

    @property
    def passed(self) -> bool:
        return self.status == "proved"

    def to_dict(self) -> dict:
        names = self.problem.robot.joint_names
        return {"problem": self.problem.name, "status": self.status,
                "tolerances": dict(zip(names, self.tolerances.tolist(), strict=True)),
                "budget": self.budget, "gap_target": self.gap, "seconds": self.seconds,
                "domain": self.domain, "envelopes": [e.to_dict(names) for e in self.envelopes]}

    def file_dict(self) -> dict:
        """What `--proof FILE` writes: `to_dict()`, the robot's chain and joints exactly, and
        each envelope's pieces and partition (`analysis.check_proof` reads it)."""
        robot = self.problem.robot
        out = self.to_dict()
        out["format"] = FORMAT
        out["robot"] = robot_dict(robot)
        for entry, e in zip(out["envelopes"], self.envelopes, strict=True):
            entry["envelope"] = e.envelope.to_dict()
            entry["pieces"] = [p.to_dict() for p in e.pieces]
            entry["partition"] = e.partition.to_dict()
        return out


FORMAT = "toldesign-proof/1"


def robot_dict(robot: Robot) -> dict:
    """The chain (kind, axis, offset, variable) and the variables (name, type, limits) as
    exact doubles: what a proof was made for."""
    return {"name": robot.name,
            "chain": [[e.kind, list(e.axis), e.offset, e.joint] for e in robot.chain],
            "joints": [{"name": j.name, "type": j.type, "lower": j.lower, "upper": j.upper,
                        "geometric": j.geometric} for j in robot.joints]}


def prove_problem(problem: "Problem", t: np.ndarray, budget: float = 60.0, gap: float = 1e-3,
                  semantics: Semantics | str = "worst-case",
                  progress: Progress | None = None) -> Proof:
    """`prove` over the problem's workspace (what `Problem.prove` runs): its whole joint box
    for a sampled workspace, each configuration for a listed one."""
    semantics = as_semantics(semantics, problem.allocation.statistical)
    if semantics.name != "worst-case":
        why = ("not a worst case: its joint errors are random" if semantics.name ==
               "statistical" else "defined on the linearised errors J dq, not the exact "
                                  "kinematics")
        raise InputError("semantics", f"prove bounds the worst case through fk(q + dq); the "
                                      f"{semantics.name} semantics is {why}")
    if problem.task is not None:
        raise InputError("workspace", "prove bounds a joint box or listed configurations; a "
                                      "task-space workspace (poses solved by IK) is not proved: "
                                      "its joint box would overstate it")
    listed = problem.workspace.configurations
    return prove(problem, problem.robot, problem.envelopes, t, budget, gap, listed, progress)


def prove(problem: "Problem", robot: Robot, envelopes: list[Envelope], t, budget: float = 60.0,
          gap: float = 1e-3, listed: np.ndarray | None = None,
          progress: Progress | None = None) -> Proof:
    """Prove an upper bound on every envelope's utilisation (module docstring).

    Parameters
    ----------
    problem : Problem
        Named in the result.
    robot, envelopes
        The kinematics and the envelopes.
    t : array_like
        (N,) joint tolerances >= 0, SI.
    budget : float, default 60
        Seconds for all the envelopes together (each gets its first bound regardless).
    gap : float, default 1e-3
        Stop an envelope when its upper bound is within this fraction of its lower bound.
    listed : ndarray, optional
        (M, N) configurations to prove at (each over the error box), instead of the joint
        box.
    progress : callable, optional
        ``progress({"envelope", "boxes", "upper", "lower", "seconds"})`` after each step.

    Returns
    -------
    Proof
        ``.status`` and ``.envelopes`` (upper, lower, gap, worst configuration).

    Raises
    ------
    InputError
        Bad tolerances, a budget or gap that is not positive, revolute tolerances that add up
        to pi/2 or more.
    """
    t = np.asarray(t, dtype=float)
    if t.shape != (robot.dof,) or not np.all(np.isfinite(t)) or np.any(t < 0):
        raise InputError("tolerances", f"need {robot.dof} finite tolerances >= 0, got {t}")
    if not (budget > 0 and math.isfinite(budget)):
        raise InputError("budget", f"must be a positive number of seconds, got {budget!r}")
    if not (0 < gap < math.inf):
        raise InputError("gap", f"must be positive, got {gap!r}")
    start = time.perf_counter()
    with nearest():
        chain = Chain(robot)
        searches = [_Search(chain, envelope, i, t, gap, listed)
                    for i, envelope in enumerate(envelopes)]
        while time.perf_counter() - start < budget:
            running = [s for s in searches if not s.finished]
            if not running:
                break
            for search in running:
                search.step()
                if progress is not None:
                    progress(search.progress(time.perf_counter() - start))
                if time.perf_counter() - start >= budget:
                    break
        results = [s.result() for s in searches]
    domain = ("the whole joint box" if listed is None else
              f"each of the {len(listed):,} listed configurations")
    return Proof(problem, t, results, float(budget), float(gap), time.perf_counter() - start,
                 domain)


class _Search:
    """One envelope's branch and bound: the tree's nodes in growing arrays."""

    def __init__(self, chain: Chain, envelope: Envelope, index: int, t: np.ndarray,
                 gap: float, listed: np.ndarray | None):
        robot = chain.robot
        self.robot, self.envelope, self.index, self.t, self.gap = robot, envelope, index, t, gap
        self.started = time.perf_counter()
        self.reduction = None if listed is not None else reduce(robot, envelope, t)
        roots = (np.stack([listed, listed], axis=-1) if listed is not None
                 else self.reduction.box[None])
        self.pivot = None if self.reduction is None else self.reduction.pivot
        self.pieces = tuple(pieces(envelope, None if self.pivot is None else self.pivot[1]))
        self.bounder = EnvelopeBound(chain, list(self.pieces), t)
        hull = np.stack([roots[:, :, 0].min(axis=0), roots[:, :, 1].max(axis=0)], axis=1)
        self.bounder.set_active(hull[:, 0], hull[:, 1])
        N = robot.dof
        self.count, capacity = 0, max(1024, 4 * len(roots))
        self.lo, self.hi = np.empty((capacity, N)), np.empty((capacity, N))
        self.sensitivity = np.empty((capacity, N))
        self.bound = np.empty(capacity)  # each node's own bound
        self.effective = np.empty(capacity)  # and the least along its path from the root
        self.natural = np.empty(capacity)  # the natural interval extension's bound alone
        self.split = np.empty(capacity, dtype=np.int16)
        self.left = np.empty(capacity, dtype=np.int64)  # a split node's children
        self.right = np.empty(capacity, dtype=np.int64)
        self.stuck = np.empty(capacity, dtype=bool)  # a leaf that cannot be split further
        self.roots = len(roots)
        self.lower, self.witness, self.polished_at, self.steps = -math.inf, None, None, 0
        self.batch = 8
        self.polisher = _Polisher(robot, envelope, self.pieces, t)
        self._add(roots[:, :, 0], roots[:, :, 1])
        self.finished = False

    # -- the tree ---------------------------------------------------------------------------
    def _add(self, lo: np.ndarray, hi: np.ndarray, inherited=np.inf) -> np.ndarray:
        """Bound new leaves [lo, hi] (k, N), try their centres for the lower bound; ids.
        `inherited`: their parents' effective bounds (a box's maximum is at most its
        parent's)."""
        k = len(lo)
        if self.count + k > len(self.bound):
            self._grow(max(2 * len(self.bound), self.count + k))
        ids = np.arange(self.count, self.count + k)
        found = self.bounder.bound(lo, hi)
        self.lo[ids], self.hi[ids] = lo, hi
        self.bound[ids], self.sensitivity[ids] = found.bound, found.sensitivity
        self.effective[ids] = np.minimum(found.bound, inherited)
        self.natural[ids] = found.natural
        self.split[ids], self.stuck[ids] = -1, False
        self.count += k
        self._try(0.5 * (lo + hi))
        return ids

    def _grow(self, capacity: int) -> None:
        for name in ("lo", "hi", "sensitivity", "bound", "effective", "natural", "split",
                     "left", "right", "stuck"):
            old = getattr(self, name)
            new = np.empty((capacity, *old.shape[1:]), dtype=old.dtype)
            new[:self.count] = old[:self.count]
            setattr(self, name, new)

    @property
    def upper(self) -> float:
        leaves = self.split[:self.count] < 0
        return float(self.effective[:self.count][leaves].max())

    def step(self) -> None:
        """Split the BATCH leaves of largest bound that are above the gap's reach."""
        n = self.count
        target = self.lower * (1 + self.gap) if self.lower > 0 else 0.0
        open_ = (self.split[:n] < 0) & ~self.stuck[:n] & (self.effective[:n] > target)
        candidates = np.flatnonzero(open_)
        if len(candidates) == 0 or n >= MAX_BOXES:
            self.finished = True
            return
        started = time.perf_counter()
        if len(candidates) > self.batch:
            top = np.argpartition(self.effective[candidates], -self.batch)[-self.batch:]
            candidates = candidates[top]
        lo, hi = self.lo[candidates], self.hi[candidates]
        middle = 0.5 * (lo + hi)
        splittable = (middle > lo) & (middle < hi)
        score = np.where(splittable, self.sensitivity[candidates] * (hi - lo) + 1e-300 * (
            hi - lo), -1.0)
        dim = np.argmax(score, axis=1)
        can = splittable[np.arange(len(dim)), dim]
        self.stuck[candidates[~can]] = True
        parents, dim = candidates[can], dim[can]
        if len(parents) == 0:
            return
        rows = np.arange(len(parents))
        lo, hi, middle = lo[can], hi[can], middle[can]
        left_hi, right_lo = hi.copy(), lo.copy()
        left_hi[rows, dim] = middle[rows, dim]
        right_lo[rows, dim] = middle[rows, dim]
        inherited = np.tile(self.effective[parents], 2)
        ids = self._add(np.concatenate([lo, right_lo]), np.concatenate([left_hi, hi]), inherited)
        self.split[parents] = dim
        self.left[parents], self.right[parents] = ids[:len(parents)], ids[len(parents):]
        self.steps += 1
        took = time.perf_counter() - started
        if took < STEP / 4:
            self.batch = min(2 * self.batch, BATCH)
        elif took > STEP:
            self.batch = max(self.batch // 2, 1)
        if self.polished_at is None or self.steps - self.polished_at >= POLISH_EVERY:
            self._polish()

    # -- the lower bound --------------------------------------------------------------------
    def _try(self, Q: np.ndarray) -> None:
        """The utilisation at the first-order worst vertices of configurations Q."""
        envelope = self.envelope
        J = self.robot.jacobian(Q, envelope.frame)
        shapes = [envelope] if self.pivot is None else [envelope, self._across]
        dQ = first_order_vertices(shapes, [e.scaled_rows(J) for e in shapes], self.t)
        values = self._values(Q, dQ)
        m, k = np.unravel_index(int(np.argmax(values)), values.shape)
        if values[m, k] > self.lower:
            self._offer(Q[m].copy(), dQ[m, k].copy())

    @cached_property
    def _across(self) -> Envelope:
        """A pivoted prism's two rows across its axis, as one Euclidean envelope (for the
        first-order worst vertices of their norm)."""
        rows = self.pieces[0].rows
        return Envelope("sphere", "base", rows, (self.pieces[0].limits[0],), True)

    def _values(self, Q: np.ndarray, dQ: np.ndarray) -> np.ndarray:
        """The utilisation (M, K) at Q (M, N) and dQ (M, K, N); a pivoted prism's as its
        pieces measure it (with the pivot joint where it puts the error on an axis)."""
        if self.pivot is None:
            return nonlinear_utilisation(self.robot, Q, dQ, [self.envelope])[0]
        errors = nonlinear_errors(self.robot, Q, dQ, "base")
        across, along = self.pieces
        return np.maximum(np.linalg.norm(errors[..., list(across.rows)], axis=-1)
                          / across.limits[0], np.abs(errors[..., along.rows[0]])
                          / along.limits[0])

    def _offer(self, q: np.ndarray, dq: np.ndarray) -> None:
        """A candidate for the lower bound: its utilisation as `validate` measures it (a
        pivoted prism's with the pivot joint turned to where the error is worst)."""
        if self.pivot is not None:
            q = self._aligned(q, dq)
        value = float(nonlinear_utilisation(self.robot, q[None], dq[None, None],
                                            [self.envelope])[0][0, 0])
        if value > self.lower:
            self.lower, self.witness = value, (q, dq)

    def _aligned(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """q with the pivot joint turned so that the error across the axis lies on one of
        the two base axes there (the worst of the turns inside the joint's range)."""
        joint, axis = self.pivot
        a, b = self.pieces[0].rows
        e = nonlinear_errors(self.robot, q[None], dq[None, None], "base")[0, 0]
        phi = math.atan2(e[b], e[a])
        lower, upper = self.robot.limits[joint]
        turns = np.array([k * math.pi / 2 - phi for k in range(-8, 9)])
        candidates = np.concatenate([q[joint] + turns, q[joint] - turns])
        candidates = candidates[(candidates >= lower) & (candidates <= upper)]
        Q = np.repeat(q[None], len(candidates), axis=0)
        Q[:, joint] = candidates
        values = nonlinear_utilisation(self.robot, Q, np.broadcast_to(dq, (len(Q), 1, len(q))),
                                       [self.envelope])[0][:, 0]
        return Q[int(np.argmax(values))]

    def _polish(self) -> None:
        """Polish from the witness and from the centres of the POLISH_TOP leaves of
        largest bound (where the maximum may be that no centre has come near yet), each at
        its worst first-order vertex."""
        starts = [self.witness]
        leaves = np.flatnonzero(self.split[:self.count] < 0)
        top = leaves[np.argsort(self.effective[leaves])[-POLISH_TOP:]]
        if len(top):
            Q = 0.5 * (self.lo[top] + self.hi[top])
            J = self.robot.jacobian(Q, self.envelope.frame)
            shapes = [self.envelope] if self.pivot is None else [self.envelope, self._across]
            dQ = first_order_vertices(shapes, [e.scaled_rows(J) for e in shapes], self.t)
            best = np.argmax(self._values(Q, dQ), axis=1)
            starts += [(Q[k], dQ[k, best[k]]) for k in range(len(top))]
        box = self.reduction.box if self.reduction is not None else None
        for q, dq in starts:
            q = q.copy()
            if self.pivot is not None:  # back at the held value, where the polish runs
                q[self.pivot[0]] = self.reduction.box[self.pivot[0], 0]
            self._offer(*self.polisher.polish(q, dq, box if box is not None
                                              else np.stack([q, q], axis=1)))
        self.polished_at = self.steps

    # -- results ----------------------------------------------------------------------------
    def progress(self, seconds: float) -> dict:
        return {"envelope": self.index, "boxes": self.leaves, "upper": self.upper,
                "lower": self.lower, "seconds": seconds}

    @property
    def leaves(self) -> int:
        return int(np.count_nonzero(self.split[:self.count] < 0))

    def result(self) -> EnvelopeProof:
        self._polish()
        q, dq = self.witness
        error = nonlinear_errors(self.robot, q[None], dq[None, None], self.envelope.frame)[0, 0]
        partition = self._partition()
        return EnvelopeProof(self.index, self.envelope, float(partition.bounds.max()),
                             self.lower, q, dq, error, len(partition.bounds), self.count,
                             time.perf_counter() - self.started, self.reduction, partition,
                             self.pieces)

    def _partition(self) -> Partition:
        """The tree as proved: a node whose own bound is at most what its subtree proves
        becomes a leaf (its subtree dropped), so each leaf's bound is its own box's and the
        largest is the search's upper bound (the least along each path)."""
        n = self.count
        value = self.bound[:n].copy()  # min(own bound, the larger of the children's values)
        for node in range(n - 1, -1, -1):  # children come after their parents
            if self.split[node] >= 0:
                below = max(value[self.left[node]], value[self.right[node]])
                value[node] = min(value[node], below)
        claim = float(max(value[:self.roots]))
        splits, bounds, methods = [], [], []
        for root in range(self.roots):
            stack = [root]
            while stack:
                node = stack.pop()
                dim = int(self.split[node])
                if dim < 0 or self.bound[node] <= value[node]:
                    cheap = self.natural[node] <= claim
                    splits.append(-1)
                    bounds.append(self.natural[node] if cheap else self.bound[node])
                    methods.append(0 if cheap else 1)
                else:
                    splits.append(dim)
                    stack.append(int(self.right[node]))
                    stack.append(int(self.left[node]))
        roots = np.stack([self.lo[:self.roots], self.hi[:self.roots]], axis=-1)
        stored = up(np.array(bounds) * (1 + CHECK_MARGIN))  # room for another library's
        return Partition(roots, np.array(splits, dtype=np.int64), stored,  # rounding
                         np.array(methods, dtype=np.int8))


class _Polisher:
    """Local maximisation of an envelope's error over q and dq together (projected gradient
    ascent, CasADi gradients), on the smooth piece (a row, or a Euclidean piece's norm)
    worst at the start."""

    def __init__(self, robot: Robot, envelope: Envelope, envelope_pieces, t: np.ndarray):
        self.t, self.pieces = t, envelope_pieces
        N = robot.dof
        z = ca.SX.sym("z", 2 * N)
        q, q2 = z[:N], z[:N] + z[N:]
        R, p, _ = chain_pose(robot.chain, q)
        R2, p2, _ = chain_pose(robot.chain, q2)
        dR = ca.mtimes(R.T, R2)
        vectors = []
        for piece in envelope_pieces:
            if piece.quantity == "position":
                v = p2 - p if piece.frame == "base" else ca.mtimes(R.T, p2 - p)
            elif piece.quantity == "rotation":
                v = 0.5 * ca.vertcat(dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0],
                                     dR[1, 0] - dR[0, 1])
            else:
                a = piece.axis
                v = ca.vertcat(-dR[(a + 2) % 3, a], dR[(a + 1) % 3, a])
            vectors.append(v[list(piece.rows)])
        v = ca.vertcat(*vectors)
        self.function = ca.Function("error", [z], [v, ca.jacobian(v, z)])
        self.sizes = [len(p.rows) for p in envelope_pieces]

    def _weights(self, v: np.ndarray) -> np.ndarray:
        """The smooth piece worst at v: weights w with sum_i w_i v_i^2 its squared
        utilisation."""
        best, weights, start = -1.0, None, 0
        for piece, size in zip(self.pieces, self.sizes, strict=True):
            part = v[start:start + size]
            limits = np.asarray(piece.limits)
            if piece.euclidean:
                value, w = float(np.linalg.norm(part)) / limits[0], np.full(size, limits[0])
                mask = np.ones(size)
            else:
                ratios = np.abs(part) / limits
                i = int(np.argmax(ratios))
                value, w, mask = float(ratios[i]), limits, np.eye(size)[i]
            if value > best:
                best = value
                weights = np.zeros(len(v))
                weights[start:start + size] = mask / w**2
            start += size
        return weights

    def polish(self, q: np.ndarray, dq: np.ndarray, box: np.ndarray):
        """Projected gradient ascent from (q, dq) inside the box x [-t, t], each step
        scaled by the coordinates' widths, grown after a success and shrunk after a
        failure (deterministic, and free of BLAS threads that spin on a loaded machine)."""
        z = np.concatenate([q, dq])
        lower = np.concatenate([box[:, 0], -self.t])
        upper = np.concatenate([box[:, 1], self.t])
        width = upper - lower
        weights = self._weights(np.asarray(self.function(z)[0]).ravel())

        def objective(z):
            value, jacobian = self.function(z)
            value, jacobian = np.asarray(value).ravel(), np.asarray(jacobian)
            return float(np.sum(weights * value**2)), 2.0 * (weights * value) @ jacobian

        value, gradient = objective(z)
        step = 0.1
        for _ in range(POLISH_ITERATIONS):
            direction = width * gradient
            largest = float(np.max(np.abs(direction)))
            if not largest > 0 or step < 1e-12:
                break
            trial = np.clip(z + step * width * direction / largest, lower, upper)
            trial_value, trial_gradient = objective(trial)
            if trial_value > value:
                z, value, gradient, step = trial, trial_value, trial_gradient, step * 2
            else:
                step /= 4
        N = len(q)
        return z[:N], z[N:]
