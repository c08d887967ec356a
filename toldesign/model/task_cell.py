"""A cell in the task space: a region of tool positions times a set of tool orientations.

Both are parameterised by a point u of the unit cube, one coordinate per degree of freedom
(the cell's *task coordinates*), so that sampling (random, Sobol, grid: `kinematics.workspace`)
and the continuous search of `--certify` work on [0, 1]^d alike. Positions, in the cell's
frame (a pose given relative to the base), centred on its origin:

- box of edges (a, b, c) along the frame's x, y, z: p = ((u1 - 1/2) a, (u2 - 1/2) b,
  (u3 - 1/2) c); coordinates x, y, z;
- cylinder of radius R and height h about the frame's z axis: r = R sqrt(u1), azimuth
  2 pi u2, z = (u3 - 1/2) h (uniform in volume); coordinates r, azimuth, z;
- sphere of radius R: r = R u1^(1/3), polar angle arccos(1 - 2 u2), azimuth 2 pi u3;
  coordinates r, polar, azimuth.

Orientations of the tool frame, in the cell's frame:

- fixed: R = Rz(yaw) Ry(pitch) Rx(roll) of given angles; no coordinate;
- axis: the tool's z axis along a given unit vector a, the roll about it free:
  R = A Rz(roll), A the rotation taking z to a along the shortest arc (about x by pi for
  a = -z); coordinate roll, over a range (default the full circle);
- cone: the tool's z axis within an angle alpha of a: R = A Rz(phi) Ry(tilt) Rz(-phi)
  Rz(roll), tilt = arccos(1 - u (1 - cos alpha)) (uniform on the spherical cap), phi =
  2 pi u'; coordinates tilt, tilt_azimuth, roll;
- rpy: R = Rz(yaw) Ry(pitch) Rx(roll), each over a range; coordinates roll, pitch, yaw.

A coordinate of zero extent (an edge of length 0, a range [v, v]) is held: it draws nothing
(`kinematics.workspace`: limits [v, v]). Full-circle coordinates are periodic: a grid leaves
out their last point, the first again.
"""

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from ..errors import InputError
from ..kinematics import poses
from ..units import to_si

__all__ = ["Cell", "Orientation", "frame_pose"]

Shape = Literal["box", "cylinder", "sphere"]
Kind = Literal["fixed", "axis", "cone", "rpy"]
TURN = 2 * math.pi


def frame_pose(frame, field_name: str = "frame") -> np.ndarray:
    """A 4 x 4 pose from (xyz, rpy), lengths and angles SI or with units; None: identity."""
    if frame is None:
        return np.eye(4)
    try:
        xyz, rpy = frame
        p = [to_si(v, "length") for v in xyz]
        a = [to_si(v, "angle") for v in rpy]
        if len(p) != 3 or len(a) != 3:
            raise TypeError
    except InputError as exc:
        raise InputError(field_name, exc.message) from None
    except (TypeError, ValueError):
        raise InputError(field_name, "give (xyz, rpy): three lengths and three angles") from None
    return poses.homogeneous(poses.rpy_matrix(a), p)


def _range(value, default: tuple[float, float], where: str) -> tuple[float, float]:
    """(lower, upper) angles in SI, lower <= upper, at most a full turn apart."""
    if value is None:
        return default
    try:
        lower, upper = (to_si(v, "angle") for v in value)
    except InputError as exc:
        raise InputError(where, exc.message) from None
    except (TypeError, ValueError):
        raise InputError(where, "give (lower, upper) angles") from None
    if not lower <= upper or upper - lower > TURN + 1e-12:
        raise InputError(where, f"[{lower:g}, {upper:g}] rad: lower must not be above upper, "
                                "and they at most a turn (360 deg) apart")
    return lower, upper


def _unit_vector(value, where: str) -> np.ndarray:
    try:
        a = np.array([float(v) for v in value])
    except (TypeError, ValueError):
        raise InputError(where, "give three numbers (a direction)") from None
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-12:
        raise InputError(where, "give three finite numbers, not all zero (a direction)")
    return a / np.linalg.norm(a)


@dataclass(frozen=True)
class Orientation:
    """The tool orientations of a cell (see the module's docstring for each kind's formula).

    Build one with `fixed`, `axis`, `cone` or `rpy`; angles SI or with units."""

    kind: Kind
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))  # fixed R, or A
    angle: float = 0.0  # cone: alpha
    ranges: tuple = ()  # (lower, upper) per coordinate: roll; or roll, pitch, yaw

    @classmethod
    def fixed(cls, rpy=(0.0, 0.0, 0.0)) -> "Orientation":
        """R = Rz(yaw) Ry(pitch) Rx(roll), held."""
        try:
            angles = [to_si(v, "angle") for v in rpy]
        except InputError as exc:
            raise InputError("orientation.rpy", exc.message) from None
        if len(angles) != 3:
            raise InputError("orientation.rpy", "give three angles (roll, pitch, yaw)")
        return cls("fixed", poses.rpy_matrix(angles))

    @classmethod
    def axis(cls, axis, roll=None) -> "Orientation":
        """The tool's z along `axis`, its roll about it over `roll` (default a full turn)."""
        a = _unit_vector(axis, "orientation.axis")
        return cls("axis", poses.align_z(a), 0.0,
                   (_range(roll, (-math.pi, math.pi), "orientation.roll"),))

    @classmethod
    def cone(cls, axis, angle, roll=None) -> "Orientation":
        """The tool's z within `angle` of `axis` (0 < angle <= 180 deg), roll as for `axis`."""
        a = _unit_vector(axis, "orientation.axis")
        try:
            alpha = to_si(angle, "angle")
        except InputError as exc:
            raise InputError("orientation.angle", exc.message) from None
        if not 0 < alpha <= math.pi:
            raise InputError("orientation.angle", f"must be above 0 and at most 180 deg, "
                                                  f"got {alpha:g} rad")
        return cls("cone", poses.align_z(a), alpha,
                   (_range(roll, (-math.pi, math.pi), "orientation.roll"),))

    @classmethod
    def rpy(cls, roll=None, pitch=None, yaw=None) -> "Orientation":
        """R = Rz(yaw) Ry(pitch) Rx(roll), each over its range (default [0, 0])."""
        return cls("rpy", np.eye(3), 0.0,
                   tuple(_range(v, (0.0, 0.0), f"orientation.{n}")
                         for n, v in (("roll", roll), ("pitch", pitch), ("yaw", yaw))))

    @property
    def names(self) -> tuple[str, ...]:
        return {"fixed": (), "axis": ("roll",), "cone": ("tilt", "tilt_azimuth", "roll"),
                "rpy": ("roll", "pitch", "yaw")}[self.kind]

    def unit_limits(self) -> list[tuple[float, float]]:
        spans = [b - a for a, b in self.ranges]
        if self.kind == "cone":
            return [(0.0, 1.0), (0.0, 1.0), _held_or_free(spans[0])]
        return [_held_or_free(s) for s in spans]

    def periodic(self) -> list[bool]:
        full = [b - a >= TURN - 1e-12 for a, b in self.ranges]
        return [False, True, full[0]] if self.kind == "cone" else full

    def values(self, u: np.ndarray) -> np.ndarray:
        """The coordinates (K, d) in SI of unit points u (K, d)."""
        if self.kind == "cone":
            tilt = np.arccos(1 - u[:, 0] * (1 - math.cos(self.angle)))
            (lo, hi), = self.ranges
            return np.stack([tilt, TURN * u[:, 1], lo + (hi - lo) * u[:, 2]], axis=1)
        return np.stack([lo + (hi - lo) * u[:, k] for k, (lo, hi) in enumerate(self.ranges)],
                        axis=1) if self.ranges else np.zeros((len(u), 0))

    def unit_of(self, k: int, values: np.ndarray) -> np.ndarray:
        """The unit coordinate k of values of task coordinate k (`values`' inverse)."""
        v = np.asarray(values, dtype=float)
        if self.kind == "cone" and k < 2:
            return ((1 - np.cos(v)) / (1 - math.cos(self.angle)) if k == 0 else v / TURN)
        lo, hi = self.ranges[k - 2 if self.kind == "cone" else k]
        return (v - lo) / (hi - lo) if hi > lo else np.zeros_like(v)

    def contains(self, R: np.ndarray, tolerance: float) -> np.ndarray:
        """Whether each orientation (M, 3, 3), in the cell's frame, is one of the set."""
        if self.kind == "fixed":
            return np.linalg.norm(poses.rotation_log(np.swapaxes(R, 1, 2) @ self.rotation),
                                  axis=1) <= tolerance
        if self.kind == "rpy":
            rpy = poses.matrix_rpy(R)
            return np.all([(_turned(rpy[:, k], lo) <= hi - lo + tolerance)
                           for k, (lo, hi) in enumerate(self.ranges)], axis=0)
        local = np.swapaxes(self.rotation, 0, 1) @ R  # A^T R: z along the axis when R's is
        tilt = np.arccos(np.clip(local[:, 2, 2], -1, 1))
        in_cone = tilt <= self.angle + tolerance
        # the roll: the twist of A^T R after its swing is undone, Rz(roll) = swing^T A^T R
        (lo, hi), = self.ranges
        if hi - lo >= TURN - 1e-12:
            return in_cone
        z = local[:, :, 2]
        axis = np.cross(np.array([0.0, 0.0, 1.0]), z)
        size = np.linalg.norm(axis, axis=1, keepdims=True)
        axis = np.where(size > 1e-15, axis / np.where(size > 0, size, 1), [1.0, 0.0, 0.0])
        twist = np.swapaxes(poses.axis_angle(axis, tilt), 1, 2) @ local
        roll = np.arctan2(twist[:, 1, 0], twist[:, 0, 0])
        return in_cone & (_turned(roll, lo) <= hi - lo + tolerance)

    def rotations(self, u: np.ndarray) -> np.ndarray:
        """(K, 3, 3) tool orientations in the cell's frame at unit points u (K, d)."""
        v = self.values(u)
        K = len(u)
        if self.kind == "fixed":
            return np.broadcast_to(self.rotation, (K, 3, 3)).copy()
        if self.kind == "rpy":
            return poses.rpy_matrix(v)
        z = np.array([0.0, 0.0, 1.0])
        roll = poses.axis_angle(np.broadcast_to(z, (K, 3)), v[:, -1])
        if self.kind == "axis":
            return self.rotation @ roll
        tilt, phi = v[:, 0], v[:, 1]
        # Rz(phi) Ry(tilt) Rz(-phi): the z axis tilted towards azimuth phi, no twist
        direction = np.stack([-np.sin(phi), np.cos(phi), np.zeros(K)], axis=1)
        return self.rotation @ poses.axis_angle(direction, tilt) @ roll


def _turned(angle: np.ndarray, lower: float) -> np.ndarray:
    """How far `angle` lies past `lower`, modulo a turn, in [0, 2 pi)."""
    return np.remainder(angle - lower, TURN)


def _held_or_free(span: float) -> tuple[float, float]:
    return (0.0, 0.0) if span <= 0 else (0.0, 1.0)


@dataclass(frozen=True)
class Cell:
    """Tool poses in a region of positions times a set of orientations, in the cell's
    `frame` (a pose relative to the robot's base): see the module's docstring.

    Build one with `box`, `cylinder` or `sphere`; lengths SI or with units."""

    shape: Shape
    dimensions: tuple[float, ...]  # box (a, b, c); cylinder (R, h); sphere (R,)
    orientation: Orientation = field(default_factory=Orientation.fixed)
    frame: np.ndarray = field(default_factory=lambda: np.eye(4))

    @classmethod
    def box(cls, size, orientation: Orientation | None = None, frame=None) -> "Cell":
        """A box of edges `size` (a, b, c) >= 0 along the frame's axes, centred on it."""
        return cls("box", _lengths(size, 3, "cell.size"), orientation or Orientation.fixed(),
                   frame_pose(frame, "cell.frame"))

    @classmethod
    def cylinder(cls, radius, height, orientation: Orientation | None = None,
                 frame=None) -> "Cell":
        """A cylinder of `radius` > 0 and `height` >= 0 about the frame's z, centred on it."""
        r, h = _lengths([radius, height], 2, "cell.radius, cell.height")
        if r <= 0:
            raise InputError("cell.radius", "must be above 0")
        return cls("cylinder", (r, h), orientation or Orientation.fixed(),
                   frame_pose(frame, "cell.frame"))

    @classmethod
    def sphere(cls, radius, orientation: Orientation | None = None, frame=None) -> "Cell":
        """A ball of `radius` > 0 about the frame's origin."""
        (r,) = _lengths([radius], 1, "cell.radius")
        if r <= 0:
            raise InputError("cell.radius", "must be above 0")
        return cls("sphere", (r,), orientation or Orientation.fixed(),
                   frame_pose(frame, "cell.frame"))

    @property
    def names(self) -> tuple[str, ...]:
        """The task coordinates, position's then orientation's."""
        position = {"box": ("x", "y", "z"), "cylinder": ("r", "azimuth", "z"),
                    "sphere": ("r", "polar", "azimuth")}[self.shape]
        return position + self.orientation.names

    @property
    def units(self) -> tuple[str, ...]:
        position = {"box": ("m", "m", "m"), "cylinder": ("m", "rad", "m"),
                    "sphere": ("m", "rad", "rad")}[self.shape]
        return position + ("rad",) * len(self.orientation.names)

    def unit_limits(self) -> np.ndarray:
        """(d, 2): [0, 1] per coordinate that moves, [c, c] per held one."""
        if self.shape == "box":
            position = [(0.0, 1.0) if s > 0 else (0.5, 0.5) for s in self.dimensions]
        elif self.shape == "cylinder":
            position = [(0.0, 1.0), (0.0, 1.0),
                        (0.0, 1.0) if self.dimensions[1] > 0 else (0.5, 0.5)]
        else:
            position = [(0.0, 1.0)] * 3
        return np.array(position + self.orientation.unit_limits(), dtype=float)

    def periodic(self) -> list[bool]:
        position = {"box": [False] * 3, "cylinder": [False, True, False],
                    "sphere": [False, False, True]}[self.shape]
        return position + self.orientation.periodic()

    def values(self, u: np.ndarray) -> np.ndarray:
        """The task coordinates (K, d) in SI of unit points u (K, d)."""
        u = np.atleast_2d(np.asarray(u, dtype=float))
        a = u[:, :3]
        if self.shape == "box":
            position = (a - 0.5) * np.array(self.dimensions)
        elif self.shape == "cylinder":
            R, h = self.dimensions
            position = np.stack([R * np.sqrt(a[:, 0]), TURN * a[:, 1], (a[:, 2] - 0.5) * h],
                                axis=1)
        else:
            (R,) = self.dimensions
            position = np.stack([R * np.cbrt(a[:, 0]), np.arccos(1 - 2 * a[:, 1]),
                                 TURN * a[:, 2]], axis=1)
        return np.concatenate([position, self.orientation.values(u[:, 3:])], axis=1)

    def unit_of(self, k: int, values: np.ndarray) -> np.ndarray:
        """The unit coordinate k of values of task coordinate k (`values`' inverse: each
        coordinate depends on its own unit coordinate alone)."""
        v = np.asarray(values, dtype=float)
        if k >= 3:
            return self.orientation.unit_of(k - 3, v)
        if self.shape == "box":
            size = self.dimensions[k]
            return v / size + 0.5 if size > 0 else np.full_like(v, 0.5)
        R = self.dimensions[0]
        if k == 0:  # r = R u^(1/2) in a cylinder, R u^(1/3) in a sphere
            return (v / R) ** (2 if self.shape == "cylinder" else 3)
        if self.shape == "cylinder" and k == 2:
            h = self.dimensions[1]
            return v / h + 0.5 if h > 0 else np.full_like(v, 0.5)
        if self.shape == "sphere" and k == 1:  # the polar angle
            return (1 - np.cos(v)) / 2
        return v / TURN  # an azimuth

    def positions(self, u: np.ndarray) -> np.ndarray:
        """(K, 3) tool positions in the cell's frame at unit points u."""
        v = self.values(u)[:, :3]
        if self.shape == "box":
            return v
        if self.shape == "cylinder":
            return np.stack([v[:, 0] * np.cos(v[:, 1]), v[:, 0] * np.sin(v[:, 1]), v[:, 2]],
                            axis=1)
        r, polar, azimuth = v.T
        return np.stack([r * np.sin(polar) * np.cos(azimuth),
                         r * np.sin(polar) * np.sin(azimuth), r * np.cos(polar)], axis=1)

    def poses(self, u: np.ndarray) -> np.ndarray:
        """(K, 4, 4) tool poses in the robot's base frame at unit points u (K, d)."""
        u = np.atleast_2d(np.asarray(u, dtype=float))
        local = poses.homogeneous(self.orientation.rotations(u[:, 3:]), self.positions(u))
        return self.frame @ local

    def contains(self, T: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
        """Whether each pose (M, 4, 4), in the base frame, is one of the cell's: its
        position in the region and its orientation in the set (to `tolerance`, m and rad)."""
        T = np.linalg.inv(self.frame) @ np.asarray(T, dtype=float).reshape(-1, 4, 4)
        p, R = T[:, :3, 3], T[:, :3, :3]
        if self.shape == "box":
            inside = np.all(np.abs(p) <= np.array(self.dimensions) / 2 + tolerance, axis=1)
        elif self.shape == "cylinder":
            R_, h = self.dimensions
            inside = (np.hypot(p[:, 0], p[:, 1]) <= R_ + tolerance) & (
                np.abs(p[:, 2]) <= h / 2 + tolerance)
        else:
            inside = np.linalg.norm(p, axis=1) <= self.dimensions[0] + tolerance
        return inside & self.orientation.contains(R, tolerance)

    def to_dict(self) -> dict:
        return {"kind": "cell", "shape": self.shape, "dimensions": list(self.dimensions),
                "orientation": self.orientation.kind,
                "cone_angle": self.orientation.angle if self.orientation.kind == "cone"
                else None,
                "frame": self.frame.tolist(), "coordinates": list(self.names)}


def _lengths(values, count: int, where: str) -> tuple[float, ...]:
    try:
        out = tuple(to_si(v, "length") for v in values)
    except InputError as exc:
        raise InputError(where, exc.message) from None
    except TypeError:
        raise InputError(where, f"give {count} lengths") from None
    if len(out) != count or any(not math.isfinite(v) or v < 0 for v in out):
        raise InputError(where, f"give {count} finite lengths >= 0")
    return out
