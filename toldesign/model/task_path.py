"""A path in the task space: waypoints joined by straight lines and circular arcs.

Each waypoint is a tool pose (a position, and an orientation R = Rz(yaw) Ry(pitch) Rx(roll))
in the path's frame (a pose relative to the base). The segment into a waypoint is a straight
line, or, where the waypoint names a `via` point, the circular arc from the previous waypoint
through `via` to it. Along a segment the orientation turns at a constant rate from one
waypoint's to the next's (spherical linear interpolation, by the fraction of the segment's
length). Poses are placed at equal steps along each segment, as many as the larger of
length / `step` and turn / `angle_step` asks (at least one), so that no step is longer than
`step` nor turns the tool by more than `angle_step`.

The path's task coordinate is s, the length along it from the first waypoint (m); `pose_at`
gives the pose at any s, which `--certify` searches between the steps.
"""

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import InputError
from ..kinematics import poses
from ..units import to_si
from .task_cell import frame_pose

__all__ = ["MAX_PATH_POSES", "Path", "Waypoint"]

MAX_PATH_POSES = 1_000_000


@dataclass(frozen=True)
class Waypoint:
    """A tool pose of a path, and the `via` point of the arc into it (None: a line)."""

    position: np.ndarray  # (3,) m
    rotation: np.ndarray  # (3, 3)
    via: np.ndarray | None = None

    @classmethod
    def of(cls, xyz, rpy=(0.0, 0.0, 0.0), via=None, where: str = "waypoint") -> "Waypoint":
        """From lengths and angles, SI or with units."""
        try:
            p = np.array([to_si(v, "length") for v in xyz])
            a = [to_si(v, "angle") for v in rpy]
            v = None if via is None else np.array([to_si(x, "length") for x in via])
        except InputError as exc:
            raise InputError(where, exc.message) from None
        except TypeError:
            raise InputError(where, "give xyz (three lengths), rpy (three angles)") from None
        if p.shape != (3,) or len(a) != 3 or (v is not None and v.shape != (3,)):
            raise InputError(where, "xyz and via are three lengths, rpy three angles")
        return cls(p, poses.rpy_matrix(a), v)


@dataclass(frozen=True)
class _Segment:
    start: np.ndarray
    end: np.ndarray
    Ra: np.ndarray
    Rb: np.ndarray
    length: float
    turn: float  # the orientation's change, rad
    centre: np.ndarray | None = None  # an arc's
    u: np.ndarray | None = None  # the arc's in-plane basis from the centre: start - centre
    v: np.ndarray | None = None  # ... and n x u
    sweep: float = 0.0  # the arc's angle, rad

    def at(self, f: np.ndarray):
        """Positions (K, 3) and rotations (K, 3, 3) at fractions f (K,) of the segment."""
        if self.centre is None:
            p = self.start + f[:, None] * (self.end - self.start)
        else:
            a = f * self.sweep
            p = self.centre + np.cos(a)[:, None] * self.u + np.sin(a)[:, None] * self.v
        return p, poses.slerp(self.Ra, self.Rb, f)


@dataclass(frozen=True)
class Path:
    """Tool poses along waypoints joined by lines and arcs, every `step` (m) and
    `angle_step` (rad) at most; see the module's docstring."""

    waypoints: tuple[Waypoint, ...]
    step: float
    angle_step: float = math.radians(2.0)
    frame: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self):
        if len(self.waypoints) < 2:
            raise InputError("path.waypoints", "give at least two waypoints")
        for name, value in (("path.step", self.step), ("path.angle_step", self.angle_step)):
            if not (math.isfinite(value) and value > 0):
                raise InputError(name, f"must be above 0, got {value!r}")
        if self.count > MAX_PATH_POSES:
            raise InputError("path.step", f"makes {self.count:,} poses; at most "
                                          f"{MAX_PATH_POSES:,}: take a longer step")

    @classmethod
    def of(cls, waypoints, step, angle_step="2 deg", frame=None) -> "Path":
        """From `Waypoint`s and steps SI or with units; `frame` (xyz, rpy) as for cells."""
        try:
            length = to_si(step, "length")
        except InputError as exc:
            raise InputError("path.step", exc.message) from None
        try:
            angle = to_si(angle_step, "angle")
        except InputError as exc:
            raise InputError("path.angle_step", exc.message) from None
        return cls(tuple(waypoints), length, angle, frame_pose(frame, "path.frame"))

    @cached_property
    def _segments(self) -> list[_Segment]:
        out = []
        for k, (a, b) in enumerate(zip(self.waypoints[:-1], self.waypoints[1:], strict=True)):
            turn = float(np.linalg.norm(poses.rotation_log(a.rotation.T @ b.rotation)))
            if b.via is None:
                length = float(np.linalg.norm(b.position - a.position))
                if length == 0 and turn == 0:
                    raise InputError(f"path.waypoints[{k + 1}]", "is the previous waypoint "
                                                                 "again: nothing between them")
                out.append(_Segment(a.position, b.position, a.rotation, b.rotation, length,
                                    turn))
            else:
                out.append(_arc(a, b, turn, f"path.waypoints[{k + 1}].via"))
        return out

    @property
    def count(self) -> int:
        """How many poses `sampled` gives: the steps of every segment, and the first pose."""
        return 1 + sum(_count(s, self.step, self.angle_step) for s in self._segments)

    @property
    def length(self) -> float:
        return sum(s.length for s in self._segments)

    def sampled(self) -> tuple[np.ndarray, np.ndarray]:
        """(poses (K, 4, 4) in the base frame, s (K,)): the steps, both ends included."""
        T, s, travelled = [], [], 0.0
        segments = self._segments
        for k, segment in enumerate(segments):
            n = _count(segment, self.step, self.angle_step)
            f = np.arange(0 if k == 0 else 1, n + 1) / n
            p, R = segment.at(f)
            T.append(poses.homogeneous(R, p))
            s.append(travelled + f * segment.length)
            travelled += segment.length
        return self.frame @ np.concatenate(T), np.concatenate(s)

    def pose_at(self, s: np.ndarray) -> np.ndarray:
        """(K, 4, 4) poses in the base frame at lengths s (K,) along the path, clipped to
        [0, length]."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        segments = self._segments
        ends = np.cumsum([g.length for g in segments])
        index = np.minimum(np.searchsorted(ends, s, side="left"), len(segments) - 1)
        out = np.empty((len(s), 4, 4))
        for k in np.unique(index):
            rows = index == k
            g = segments[k]
            begin = ends[k] - g.length
            f = np.clip((s[rows] - begin) / g.length, 0, 1) if g.length else np.zeros(
                rows.sum())
            p, R = g.at(f)
            out[rows] = poses.homogeneous(R, p)
        return self.frame @ out

    def to_dict(self) -> dict:
        return {"kind": "path", "waypoints": len(self.waypoints), "length": self.length,
                "step": self.step, "angle_step": self.angle_step,
                "arcs": sum(w.via is not None for w in self.waypoints[1:]),
                "frame": self.frame.tolist(), "coordinates": ["s"]}


def _count(segment: _Segment, step: float, angle_step: float) -> int:
    return max(1, math.ceil(segment.length / step - 1e-9),
               math.ceil(segment.turn / angle_step - 1e-9))


def _arc(a: Waypoint, b: Waypoint, turn: float, where: str) -> _Segment:
    """The circular arc from a's position through b.via to b's."""
    p0, p1, p2 = a.position, b.via, b.position
    n = np.cross(p1 - p0, p2 - p1)
    size = max(np.linalg.norm(p1 - p0), np.linalg.norm(p2 - p1), 1e-300)
    if np.linalg.norm(n) <= 1e-9 * size ** 2:
        raise InputError(where, "lies on the line through the waypoints (or on one of "
                                "them): no circle passes through the three points")
    n /= np.linalg.norm(n)
    # the centre: equidistant from p0, p1, p2, in their plane
    A = np.array([p1 - p0, p2 - p0, n])
    rhs = np.array([(p1 @ p1 - p0 @ p0) / 2, (p2 @ p2 - p0 @ p0) / 2, n @ p0])
    centre = np.linalg.solve(A, rhs)
    u = p0 - centre
    v = np.cross(n, u)
    sweep = math.atan2(float((p2 - centre) @ v), float((p2 - centre) @ u)) % (2 * math.pi)
    radius = float(np.linalg.norm(u))
    return _Segment(p0, p2, a.rotation, b.rotation, radius * sweep, turn, centre, u, v,
                    sweep)
