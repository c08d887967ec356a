"""Task-space workspaces: cells, paths and listed poses, resolved to configurations by IK.

A `TaskWorkspace` is stated as the designer states it: tool poses (`task_cell.Cell`,
`task_path.Path`, `task_tables.PoseList`) or recorded joint values (`task_tables.Trajectory`).
Before any analysis sees it, it resolves (`Bound.resolved`) to configurations, each with the
pose it reaches, its branch there and the pose's task coordinates: everything downstream keeps
taking configurations; only `--certify` searches the task coordinates themselves
(`Bound.continuous`).

- Branches: "all" (every branch within the joint limits, `kinematics.ik.Solver.solve_all`)
  or "nearest": per pose the branch nearest `near` (Euclidean, revolute joints modulo
  2 pi); along a path, the first pose's nearest `near`, then each pose's the continuation of
  the one before (LM from it), else its branch nearest the one before.
- A redundant arm's self-motion is a task coordinate: `SelfMotion(joint, range)` holds one
  joint at values over its range (a cell samples it like its other coordinates; a path or a
  pose list takes `count` evenly spaced values per pose) and the other joints solve.
- A pose no start reaches (`kinematics.ik.TOLERANCE`, within the joint limits) is
  unreachable: the workspace is refused, naming the first ten, unless `unreachable =
  "skip"` leaves them out (said in a `Note`). A configuration whose manipulability
  sqrt(det(J J^T)) is below `SINGULAR` of the arm's largest (`largest_manipulability`) is
  flagged near a singularity, also in a `Note`.
"""

import math
import warnings
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Literal

import numpy as np

from ..errors import InputError, Note
from ..kinematics import ik, workspace
from ..kinematics.robot import Robot
from ..units import to_si
from .task_cell import Cell
from .task_continuous import Continuous
from .task_path import Path
from .task_sampler import TaskSampler
from .task_tables import PoseList, Trajectory

__all__ = ["SINGULAR", "Bound", "Resolved", "SelfMotion", "TaskWorkspace",
           "largest_manipulability", "nearest"]

SINGULAR = 1e-3  # flagged below this fraction of the arm's largest manipulability
SHOWN = 10  # unreachable or singular poses listed


@dataclass(frozen=True)
class SelfMotion:
    """A redundant arm's self-motion as a task coordinate: `joint` held at values over
    `range` (lower, upper; SI or with units; default its limits), `count` of them per pose
    of a path or pose list."""

    joint: str
    range: tuple | None = None
    count: int = 9


@dataclass(frozen=True)
class TaskWorkspace:
    """Where the envelopes must hold, stated in the task space (see the module docstring).

    Parameters
    ----------
    source : Cell, Path, PoseList or Trajectory
    samples, method, seed
        A cell's poses: how many, drawn by "random", "sobol" or "grid" (as joint boxes are).
    branches : {"all", "nearest"}, default "all"
    near : sequence, optional
        The configuration "nearest" is nearest to (moving joints, SI or with units).
    unreachable : {"refuse", "skip"}, default "refuse"
    self_motion : SelfMotion, optional
        Required for a 7-joint arm (and refused for fewer than 7).

    Examples
    --------
    >>> from toldesign import load_problem
    >>> from toldesign.model.task_cell import Cell, Orientation
    >>> cell = Cell.box(["100 mm", "100 mm", 0], Orientation.axis([0, 0, -1]),
    ...                 frame=(["400 mm", "100 mm", "200 mm"], [0, 0, 0]))
    >>> problem = load_problem("ur5e").with_workspace(TaskWorkspace(cell, samples=20))
    >>> problem.task.resolved.to_dict()["branches"]  # 8 branches at each of the 20 poses
    {'8': 20}
    """

    source: Cell | Path | PoseList | Trajectory
    samples: int = 500
    method: workspace.Method = "random"
    seed: int = 0
    branches: Literal["all", "nearest"] = "all"
    near: tuple | None = None
    unreachable: Literal["refuse", "skip"] = "refuse"
    self_motion: SelfMotion | None = None
    configurations = None  # not a listed joint workspace

    def __post_init__(self):
        if not isinstance(self.samples, int) or not 1 <= self.samples <= workspace.MAX_SAMPLES:
            raise InputError("samples", f"must be between 1 and {workspace.MAX_SAMPLES:,}, "
                                        f"got {self.samples!r}")
        if self.method not in ("random", "sobol", "grid"):
            raise InputError("method", f"unknown method {self.method!r}; use random, sobol "
                                       "or grid")
        for name, value, allowed in (("branches", self.branches, ("all", "nearest")),
                                     ("unreachable", self.unreachable, ("refuse", "skip"))):
            if value not in allowed:
                raise InputError(name, f"use {' or '.join(map(repr, allowed))}, not {value!r}")
        if self.branches == "nearest" and self.near is None:
            raise InputError("near", 'branches = "nearest" needs `near`, the configuration '
                                     "the branch is nearest to")
        if isinstance(self.source, Trajectory) and (
                self.self_motion is not None or self.near is not None):
            raise InputError("trajectory", "lists configurations: no inverse kinematics, "
                                           "so no self_motion or near")

    @property
    def kind(self) -> str:
        return {Cell: "cell", Path: "path", PoseList: "poses",
                Trajectory: "trajectory"}[type(self.source)]

    def with_samples(self, count: int) -> "TaskWorkspace":
        if self.kind != "cell":
            raise InputError("samples", f"a {self.kind}'s poses are its own: only a cell's "
                                        "number of samples can change")
        return replace(self, samples=count)

    def bind(self, robot: Robot) -> "Bound":
        """This workspace on `robot`, its options checked against the robot's joints."""
        return Bound(self, robot)


def largest_manipulability(robot: Robot, count: int = 4096) -> float:
    """The largest manipulability over `count` scrambled Sobol configurations of the joint
    box: the reference of the singularity flag (a sampled maximum: a lower bound of the
    true one, so the flag is, if anything, raised a little late)."""
    return float(ik.manipulability(robot.jacobian(ik.start_set(robot, count, seed=1))).max())


@dataclass(frozen=True)
class Resolved:
    """A task workspace's configurations (K, N), each with its pose (K,) (an index into the
    poses), its branch (K,), its task coordinates (K, d) named `names`, and (for the
    continuous search) its unit point (K, d'); with the poses left out and the singular ones."""

    configurations: np.ndarray
    pose: np.ndarray
    branch: np.ndarray
    coordinates: np.ndarray
    names: tuple[str, ...]
    unit: np.ndarray | None
    poses: int
    unreachable: np.ndarray  # pose indices
    unreachable_coordinates: np.ndarray  # (U, d)
    manipulability: np.ndarray  # (K,)
    largest: float

    @property
    def singular(self) -> np.ndarray:
        """Indices of the configurations below SINGULAR of the largest manipulability."""
        return np.flatnonzero(self.manipulability < SINGULAR * self.largest)

    def describe(self, k: int) -> dict:
        """Configuration k's pose, branch and task coordinates."""
        return {"pose": int(self.pose[k]), "branch": int(self.branch[k]),
                **{n: float(v) for n, v in zip(self.names, self.coordinates[k], strict=True)}}

    def to_dict(self) -> dict:
        counts = np.bincount(self.pose, minlength=self.poses)
        histogram = np.bincount(counts)
        singular = self.singular
        return {"poses": self.poses, "configurations": len(self.configurations),
                "branches": {str(b): int(n) for b, n in enumerate(histogram) if n and b},
                "unreachable": {"count": len(self.unreachable),
                                "first": [{"pose": int(p), **_named(self.names, c)}
                                          for p, c in zip(self.unreachable[:SHOWN],
                                                          self.unreachable_coordinates[:SHOWN],
                                                          strict=True)]},
                "near_singular": {"count": len(singular), "threshold": SINGULAR,
                                  "largest_manipulability": self.largest,
                                  "first": [{**self.describe(int(k)), "manipulability":
                                             float(self.manipulability[k])}
                                            for k in singular[:SHOWN]]}}


def _named(names, values) -> dict:
    return {n: float(v) for n, v in zip(names, values, strict=True)}


class Bound:
    """A task workspace on a robot: its poses, their IK, and the continuous search space."""

    def __init__(self, spec: TaskWorkspace, robot: Robot):
        self.spec, self.robot = spec, robot
        moving = robot.moving
        names = [j.name for j in robot.joints]
        self.held = None
        if spec.kind == "trajectory":  # checked now: its joints named, within their limits
            self._recorded = spec.source.configurations(robot)
            return
        if len(moving) > 7:
            raise InputError("workspace", f"a pose fixes 6 coordinates: a robot of "
                                          f"{len(moving)} joints leaves more than one free")
        if spec.self_motion is None and len(moving) == 7:
            raise InputError("workspace.self_motion", "a 7-joint arm reaches a pose in a "
                                                      "continuum of ways: name the joint "
                                                      "that states its self-motion")
        if spec.self_motion is not None:
            sm = spec.self_motion
            if len(moving) != 7:
                raise InputError("workspace.self_motion", f"is for 7-joint arms; this one has "
                                                          f"{len(moving)} joints")
            if sm.joint not in names or robot.joints[names.index(sm.joint)].geometric:
                raise InputError("workspace.self_motion.joint",
                                 f"no joint {sm.joint!r}; the joints are "
                                 f"{', '.join(j.name for j in moving)}")
            self.held = names.index(sm.joint)
            joint = robot.joints[self.held]
            try:
                lo, hi = ((joint.lower, joint.upper) if sm.range is None else
                          (to_si(v, joint.quantity) for v in sm.range))
            except (InputError, TypeError, ValueError) as exc:
                raise InputError("workspace.self_motion.range",
                                 getattr(exc, "message", "give (lower, upper)")) from None
            if not joint.lower <= lo <= hi <= joint.upper:
                raise InputError("workspace.self_motion.range",
                                 f"[{lo:g}, {hi:g}] must be inside joint {sm.joint}'s limits "
                                 f"[{joint.lower:g}, {joint.upper:g}]")
            if not isinstance(sm.count, int) or not 1 <= sm.count <= 1000:
                raise InputError("workspace.self_motion.count", "must be 1 to 1000")
            self.held_range = (lo, hi)
        self.near = None if spec.near is None else _near(spec.near, robot)
        if spec.kind == "path" and self.poses * self.slots > workspace.IN_MEMORY:
            raise InputError("workspace.path.step", f"{self.poses:,} poses x up to "
                             f"{self.slots} branches each: a path is held at once, at most "
                             f"{workspace.IN_MEMORY:,} configurations; take a longer step "
                             '(or branches = "nearest")')

    # the poses ------------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        """The task coordinates: the source's, then the self-motion joint's."""
        return tuple(name for name, _ in self._coordinates)

    @property
    def units(self) -> tuple[str, ...]:
        """Each task coordinate's SI unit ("m", "rad"; "" for an index)."""
        return tuple(unit for _, unit in self._coordinates)

    @property
    def _coordinates(self) -> list[tuple[str, str]]:
        """(name, unit) of each task coordinate."""
        kind = self.spec.kind
        own = (list(zip(self.spec.source.names, self.spec.source.units, strict=True))
               if kind == "cell" else [{"path": ("s", "m"), "poses": ("pose", ""),
                                        "trajectory": ("sample", "")}[kind]])
        if self.held is not None:
            joint = self.robot.joints[self.held]
            own.append((joint.name, joint.unit))
        return own

    @property
    def poses(self) -> int:
        """How many poses (a self-motion's values each counted) the workspace has."""
        kind = self.spec.kind
        if kind == "cell":
            return _unit_sampler(self).size
        if kind == "trajectory":
            return len(self.spec.source.table.values)
        base = len(self._listed[0])
        return base * (self.spec.self_motion.count if self.held is not None else 1)

    @property
    def slots(self) -> int:
        """The configurations a pose may resolve to: 1 for the nearest, else MAX_BRANCHES."""
        return 1 if self.spec.branches == "nearest" or self.spec.kind == "trajectory" else (
            ik.MAX_BRANCHES)

    @property
    def streamed(self) -> bool:
        """Too many configurations to hold: poses x the branches a pose may have."""
        return (self.spec.kind in ("cell", "poses")
                and self.poses * self.slots > workspace.IN_MEMORY)

    @cached_property
    def unit_limits(self) -> np.ndarray:
        cell = self.spec.source
        limits = cell.unit_limits()
        if self.held is not None:
            lo, hi = self.held_range
            limits = np.vstack([limits, [(0.0, 1.0) if hi > lo else (0.0, 0.0)]])
        return limits

    @cached_property
    def _listed(self):
        """A path's or pose list's poses and task coordinates (before the self-motion)."""
        if self.spec.kind == "path":
            T, s = self.spec.source.sampled()
            return T, s[:, None]
        T = self.spec.source.poses
        return T, np.arange(len(T), dtype=float)[:, None]

    def poses_at(self, start: int, count: int):
        """A path's or pose list's poses [start, start + count): (T (K, 4, 4), held values
        (K,) or None, task coordinates (K, d), unit points: None)."""
        T, c = self._listed
        if self.held is None:
            stop = min(start + count, len(T))
            return T[start:stop], None, c[start:stop], None
        per_pose = self.spec.self_motion.count
        lo, hi = self.held_range
        values = np.linspace(lo, hi, per_pose) if per_pose > 1 else np.array([lo])
        index = np.arange(start, min(start + count, len(T) * per_pose))
        pose, which = index // per_pose, index % per_pose
        return T[pose], values[which], np.column_stack([c[pose], values[which]]), None

    def cell_units(self, start: int, count: int) -> np.ndarray:
        """A cell's unit points [start, start + count), counter-based (`chunk_at`)."""
        first = start // workspace.CHUNK * workspace.CHUNK
        u = np.vstack([workspace.chunk_at(self.unit_limits, self.spec.samples,
                                          self.spec.method, self.spec.seed, s, workspace.CHUNK)
                       for s in range(first, start + count, workspace.CHUNK)])
        return periodic_grid(self, u[start - first:start - first + count])

    def of_unit(self, u: np.ndarray):
        cell, d = self.spec.source, len(self.spec.source.names)
        T = cell.poses(u[:, :d])
        coordinates = cell.values(u[:, :d])
        held = None
        if self.held is not None:
            lo, hi = self.held_range
            held = lo + (hi - lo) * u[:, d]
            coordinates = np.column_stack([coordinates, held])
        return T, held, coordinates, u

    # inverse kinematics --------------------------------------------------------------
    def solve(self, T, held, coordinates, unit, first_pose: int = 0) -> Resolved:
        """The configurations of poses T (M, 4, 4): every branch, or the nearest; the
        unreachable left out or refused; singular ones flagged."""
        solver = ik.solver(self.robot)
        M = len(T)
        if self.spec.branches == "nearest" and self.spec.kind == "path":
            Q, reached = self._along(solver, T, held)
            pose = np.flatnonzero(reached)
            branch = np.zeros(len(pose), dtype=int)
        else:
            found = solver.solve_all(T, held=self.held, held_values=held)
            Q, pose, branch = found.configurations, found.pose, found.branch
            if self.spec.branches == "nearest":
                Q, pose = nearest(Q, pose, self.near, self.robot)
                branch = np.zeros(len(pose), dtype=int)
            reached = np.zeros(M, dtype=bool)
            reached[pose] = True
        unreachable = np.flatnonzero(~reached)
        if len(unreachable):
            self._unreachable(unreachable, coordinates, M, first_pose)
        J = self.robot.jacobian(Q, "base") if len(Q) else np.zeros((0, 6, self.robot.dof))
        w = ik.manipulability(J[:, :, [not j.geometric for j in self.robot.joints]])
        return Resolved(Q, pose + first_pose, branch, coordinates[pose], self.names,
                        None if unit is None else unit[pose], M, unreachable + first_pose,
                        coordinates[unreachable], w, self._largest)

    @cached_property
    def _largest(self) -> float:
        return largest_manipulability(self.robot)

    def _unreachable(self, rows, coordinates, M: int, first: int) -> None:
        where = [f" ({_text(self.names, coordinates[p], self.units)})"
                 if self.spec.kind != "poses" else "" for p in rows[:SHOWN]]
        listed = ", ".join(f"{first + int(p)}{w}" for p, w in zip(rows, where, strict=False))
        what = (f"{len(rows):,} of {M:,} poses are unreachable within the joint limits (no "
                f"start reaches them to {ik.TOLERANCE:g} m and rad): "
                f"{'pose' if len(rows) == 1 else 'poses'} {listed}"
                + (", ..." if len(rows) > SHOWN else ""))
        if self.spec.unreachable == "refuse":
            raise InputError("workspace", what + '; set unreachable = "skip" to leave them out')
        warnings.warn(Note(what + "; left out (unreachable = \"skip\")"), stacklevel=3)

    def _along(self, solver, T, held):
        """A path's nearest branch: the first pose's nearest `near`, then continuation."""
        M, N = len(T), self.robot.dof
        Q = np.zeros((M, N))
        reached = np.zeros(M, dtype=bool)
        tracks = [np.arange(M)] if held is None else [
            np.flatnonzero(np.isclose(held, v)) for v in np.unique(held)]
        for rows in tracks:
            previous = self.near
            for k in rows:
                seed = previous.copy()
                if self.held is not None:
                    seed[self.held] = held[k]
                q, ok, _ = solver.solve_one(T[k:k + 1], seed[None], held=self.held)
                if not ok[0] or _distance(q, previous[None], self.robot)[0] > 0.5:
                    found = solver.solve_all(T[k:k + 1], held=self.held,
                                             held_values=None if held is None else held[k:k + 1])
                    if not len(found.configurations):
                        continue
                    (q,), _ = nearest(found.configurations, found.pose, previous, self.robot)
                    q = q[None]
                Q[k], reached[k], previous = q[0], True, q[0]
        return Q[reached], reached

    @cached_property
    def resolved(self) -> Resolved:
        """Every configuration, held at once (a workspace that is not `streamed`)."""
        if self.spec.kind == "trajectory":
            return self._trajectory()
        parts = (self.of_unit(self.cell_units(0, self.poses)) if self.spec.kind == "cell"
                 else self.poses_at(0, self.poses))
        resolved = self.solve(*parts)
        singular = resolved.singular
        if len(singular):
            k = int(singular[0])
            warnings.warn(Note(
                f"{len(singular):,} of {len(resolved.configurations):,} configurations are "
                f"near a singularity (manipulability below {SINGULAR:g} of the arm's "
                f"largest, {resolved.largest:.4g}): the first at pose {resolved.pose[k]} "
                f"({_text(resolved.names, resolved.coordinates[k], self.units)}), manipulability "
                f"{resolved.manipulability[k]:.3g}"), stacklevel=2)
        return resolved

    def _trajectory(self) -> Resolved:
        Q = self._recorded
        M = len(Q)
        J = self.robot.jacobian(Q, "base")
        w = ik.manipulability(J[:, :, [not j.geometric for j in self.robot.joints]])
        index = np.arange(M)
        return Resolved(Q, index, np.zeros(M, dtype=int), index[:, None].astype(float),
                        self.names, (index / max(M - 1, 1))[:, None], M, np.zeros(0, int),
                        np.zeros((0, 1)), w, self._largest)

    def sampler(self) -> TaskSampler:
        """The workspace chunk by chunk, each chunk's poses solved where it is made
        (`task_sampler.TaskSampler`)."""
        return TaskSampler(self)

    @property
    def continuous(self) -> Continuous | None:
        """What `--certify` searches between the samples (`task_continuous.Continuous`;
        None for listed poses: nothing lies between them)."""
        if self.spec.kind == "poses":
            return None
        return Continuous(self)


def periodic_grid(bound: Bound, u: np.ndarray) -> np.ndarray:
    """A grid's full-circle coordinates without their last point (the first again)."""
    if bound.spec.method != "grid":
        return u
    periodic = bound.spec.source.periodic() + ([False] if bound.held is not None else [])
    moving = bound.unit_limits[:, 1] > bound.unit_limits[:, 0]
    n = round(_unit_sampler(bound).size ** (1 / max(int(moving.sum()), 1)))
    u = u.copy()
    for k, p in enumerate(periodic):
        if p and moving[k] and n > 1:
            u[:, k] *= (n - 1) / n
    return u


def _unit_sampler(bound: Bound) -> workspace.Sampler:
    return workspace.Sampler(bound.unit_limits, bound.spec.samples, bound.spec.method,
                             bound.spec.seed)


def _near(values, robot: Robot) -> np.ndarray:
    moving = [j for j in robot.joints if not j.geometric]
    if len(values) != len(moving):
        raise InputError("workspace.near", f"has {len(values)} values, the robot has "
                                           f"{len(moving)} joints")
    q = np.zeros(robot.dof)
    k = 0
    for j, joint in enumerate(robot.joints):
        if joint.geometric:
            continue
        try:
            q[j] = to_si(values[k], joint.quantity)
        except InputError as exc:
            raise InputError(f"workspace.near ({joint.name})", exc.message) from None
        k += 1
    return q


def _distance(Q: np.ndarray, q: np.ndarray, robot: Robot) -> np.ndarray:
    d = Q - q
    revolute = np.array([not j.prismatic for j in robot.joints])
    d[:, revolute] = np.remainder(d[:, revolute] + math.pi, 2 * math.pi) - math.pi
    return np.linalg.norm(d, axis=1)


def nearest(Q, pose, near, robot):
    """Per pose, of its branches the one nearest `near`: (configurations, poses)."""
    distance = _distance(Q, near, robot)
    order = np.lexsort((distance, pose))
    first = np.ones(len(order), dtype=bool)
    first[1:] = pose[order][1:] != pose[order][:-1]
    keep = order[first]
    return Q[keep], pose[keep]


def _text(names, values, units) -> str:
    """Task coordinates in SI with their units, e.g. "x = 0.12 m, roll = 1.5 rad"."""
    return ", ".join(f"{n} = {v:.4g}" + (f" {u}" if u else "")
                     for n, v, u in zip(names, values, units, strict=True))
