"""A serial robot: its elementary transform chain compiled once to CasADi functions.

`fk` and the geometric Jacobian at the tool point are built symbolically, compiled to C on
first use (`compiled`: cached on disk), and evaluated over batches of configurations straight
from the caller's array into the result's memory, the batch split over the cores
(`parallel`). Where no C compiler is found the CasADi VM serves, with `Function.map` chunk by
chunk through `Function.buffer`, one thread at a time. Jacobian rows are
[dx, dy, dz, rx, ry, rz]: the tool point's translation and the tool's small rotation, in base
or tool coordinates.
"""

import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import casadi as ca
import numpy as np

from ..errors import InputError
from ..units import Written, read, to_si
from . import compiled, ets, parallel, urdf
from .ets import Elementary, in_scale

__all__ = ["MAX_CHAIN", "MAX_JOINTS", "Frame", "Geometric", "Joint", "Robot", "chain_pose",
           "prismatic", "revolute"]

Frame = Literal["base", "tool"]
MAX_JOINTS = 64  # joints of one robot
MAX_CHAIN = 1024  # elementary transforms of one robot
CHUNK = 10_000  # VM: configurations per mapped call, bounds the size of each mapped function
BUFFERS = 16  # VM: mapped functions (one per distinct call size) kept with their buffers


@dataclass(frozen=True)
class Geometric:
    """A geometric tolerance contributor: a constant of the robot's chain whose deviation
    has a tolerance, like a joint's.

    - DH robots: `parameter` a, alpha, d or theta of the link of joint `joint`;
    - URDF robots: `parameter` x, y, z, roll, pitch or yaw of joint `joint`'s origin (any
      joint of the chain, fixed ones too), or tilt1, tilt2 of its axis (`kinematics.urdf`);
    - ETS robots: the constant of the transform at 1-based `position` in the string.

    Named `name`, by default ``joint.parameter`` (``q2.a``) or ``etsN`` (``ets3``)."""

    joint: str | None = None
    parameter: str | None = None
    name: str | None = None
    position: int | None = None

    @property
    def label(self) -> str:
        if self.name:
            return self.name
        return f"ets{self.position}" if self.position is not None else (
            f"{self.joint}.{self.parameter}")


@dataclass(frozen=True)
class Joint:
    """A joint variable: its name, type and limits [lower, upper] (SI: m or rad).

    A `geometric` one is a geometric parameter's deviation as a tolerance contributor (a
    link length, a twist): a variable of the chain like a joint's, held at 0 (limits
    [0, 0]), with a tolerance like a joint's; "prismatic" for a length, "revolute" for an
    angle.

    `written` keeps the limits as the input wrote them (`units.Written`: SI value and unit;
    a URDF's are bare numbers, SI), None for a contributor's or a Joint made directly:
    messages echo the limits in that unit, and a figure may show the joint's coordinate in
    it. It takes no part in comparisons."""

    name: str
    type: Literal["revolute", "prismatic"]
    lower: float
    upper: float
    geometric: bool = False
    written: tuple[Written, Written] | None = field(default=None, compare=False, repr=False)

    @property
    def prismatic(self) -> bool:
        return self.type == "prismatic"

    @property
    def unit(self) -> str:
        """The SI unit of this joint's variable and tolerance."""
        return "m" if self.prismatic else "rad"

    @property
    def quantity(self) -> Literal["length", "angle"]:
        """What this joint's values are, for `units.to_si`."""
        return "length" if self.prismatic else "angle"

    @property
    def limits_shown(self) -> str:
        """The limits in the unit they were written in (SI where no one wrote them), for
        messages: "[-150 deg, 150 deg]"."""
        low, high = self.written or (Written(self.lower, self.quantity),
                                     Written(self.upper, self.quantity))
        return f"[{low.show()}, {high.show()}]"


def revolute(name: str, lower, upper) -> Joint:
    """A revolute joint `name` with limits [lower, upper], in rad or with units (``"-160 deg"``).

    Raises `InputError` for an unknown unit or lower >= upper.

    >>> round(revolute("q1", "-160 deg", "160 deg").upper, 6)  # 160 pi / 180
    2.792527
    """
    return _joint(name, "revolute", lower, upper)


def prismatic(name: str, lower, upper) -> Joint:
    """A prismatic joint `name` with limits [lower, upper], in m or with units (``"300 mm"``).

    Raises `InputError` for an unknown unit or lower >= upper.

    >>> prismatic("d3", "0 mm", "300 mm").upper
    0.3
    """
    return _joint(name, "prismatic", lower, upper)


def _joint(name: str, kind: str, lower, upper) -> Joint:
    quantity = "length" if kind == "prismatic" else "angle"
    values = []
    for which, value in (("lower", lower), ("upper", upper)):
        try:
            values.append(read(value, quantity))
        except InputError as exc:
            raise InputError(f"joint {name} {which} limit", exc.message) from None
    low, high = values
    if kind == "prismatic":
        for which, written in (("lower", low), ("upper", high)):
            try:
                in_scale(written.si)
            except InputError as exc:
                raise InputError(f"joint {name} {which} limit", exc.message) from None
    if not low.si < high.si:
        raise InputError(f"joint {name} limits", f"lower limit {low.show()} must be below "
                                                 f"upper limit {high.show()}")
    return Joint(name, kind, low.si, high.si, written=(low, high))


class Robot:
    """Forward kinematics and Jacobians of an elementary transform chain.

    Build one from an ETS string (`Robot.from_ets`), a DH table (`Robot.from_dh`), a URDF
    (`Robot.from_urdf`), or directly from a list of `ets.Elementary` transforms.
    """

    def __init__(self, name: str, joints: list[Joint], chain: list[Elementary],
                 source: str = ""):
        if len(joints) > MAX_JOINTS or len(chain) > MAX_CHAIN:
            raise InputError("joints" if len(joints) > MAX_JOINTS else "chain",
                             f"{len(joints)} joints and {len(chain)} elementary transforms: at "
                             f"most {MAX_JOINTS} and {MAX_CHAIN}")
        self.name = name
        self.source = source  # where the kinematics come from
        self.joints = list(joints)
        self.chain = list(chain)
        self._functions = _compile(self.chain, len(self.joints))
        self._buffers: dict[tuple[str, int], tuple] = {}  # VM, least recently used first
        self._lock = threading.Lock()  # the VM's buffers are shared state

    @classmethod
    def from_ets(cls, text: str, joints: Sequence[Joint], *, base=None, tool=None,
                 name: str = "robot", source: str = "",
                 geometric: Sequence[Geometric] = ()) -> "Robot":
        """A robot from an elementary transform string, e.g. ``"tx(q1) rz(q2 + 90 deg)"``.

        The tool pose is the product of the transforms left to right: tx/ty/tz translate,
        rx/ry/rz rotate about the current axes. Each joint of `joints` appears once, in
        order: a prismatic joint in a translation, a revolute one in a rotation, optionally
        plus an offset. Constants are SI (m, rad) or carry units (``tz(100 mm)``).

        Parameters
        ----------
        text : str
            The chain, e.g. ``"rz(q1) tx(0.4) rz(q2) tx(0.3)"``.
        joints : sequence of Joint
            From `revolute` and `prismatic`, in chain order.
        base, tool : optional
            Fixed poses before and after the chain: ``xyz`` or ``(xyz, rpy)``, lengths and
            angles SI or with units, R = Rz(yaw) Ry(pitch) Rx(roll).
        name, source : str, optional
            The robot's name and where its kinematics come from.
        geometric : sequence of Geometric, optional
            Constants of the string whose deviations are tolerance contributors, by their
            1-based `position` among its transforms: each adds a variable after the joints
            (a `Joint` with ``geometric=True``, limits [0, 0]) to its transform's constant.

        Raises
        ------
        InputError
            A syntax error, an unknown or repeated joint, a joint in the wrong kind of
            transform, an unknown unit; a contributor without a position in the string, or
            given twice.

        Examples
        --------
        >>> robot = Robot.from_ets("rz(q1) tx(0.4) rz(q2) tx(0.3)",
        ...                        [revolute("q1", -3, 3), revolute("q2", -3, 3)])
        >>> robot.fk([0.0, 0.0])[:3, 3].round(6).tolist()  # stretched out: x = 0.4 + 0.3
        [0.7, 0.0, 0.0]
        """
        joints = list(joints)
        chain = ets.parse_ets(text, [j.name for j in joints], [j.prismatic for j in joints],
                              field="ets")
        positions = _positions(chain, joints, geometric)
        extra = _contributor_joints(geometric, [chain[p - 1].kind == "t" for p in positions])
        chain = ets.vary(chain, positions)
        return cls(name, joints + extra, _pose(base, "base") + chain + _pose(tool, "tool"),
                   source)

    @classmethod
    def from_dh(cls, joints: Sequence[Joint], parameters: Sequence, *,
                convention: Literal["standard", "modified"] = "standard", base=None,
                tool=None, name: str = "robot", source: str = "",
                geometric: Sequence[Geometric] = ()) -> "Robot":
        """A robot from a DH table: one row (a, alpha, d, theta) per joint, SI or with units.

        Standard DH links are rz(theta) tz(d) tx(a) rx(alpha), modified (Craig) ones
        tx(a) rx(alpha) rz(theta) tz(d); the joint variable adds to theta (revolute) or d
        (prismatic).

        Parameters
        ----------
        joints : sequence of Joint
            One per link, in chain order.
        parameters : sequence
            Rows (a, alpha, d, theta): a, d in m, alpha, theta in rad, or strings with units;
            a row may also be a mapping with keys a, alpha, d, theta (missing: 0).
        convention : {"standard", "modified"}, default "standard"
        base, tool, name, source : optional
            As for `from_ets`.
        geometric : sequence of Geometric, optional
            DH parameters whose deviations are tolerance contributors: each adds a variable
            after the joints (a `Joint` with ``geometric=True``, limits [0, 0]), which adds
            to its parameter, so its Jacobian column is the tool's sensitivity to it.

        Raises
        ------
        InputError
            Not one row per joint, a row of other than 4 values, an unknown convention or unit;
            a contributor of no joint or parameter, or one given twice.

        Examples
        --------
        Standard DH with a = l_i and the rest 0 is the planar 2R chain:

        >>> robot = Robot.from_dh([revolute("q1", -3, 3), revolute("q2", -3, 3)],
        ...                       [(0.4, 0, 0, 0), (0.3, 0, 0, 0)])
        >>> robot.ets
        'rz(q1) tx(0.4) rz(q2) tx(0.3)'
        """
        joints = list(joints)
        if len(parameters) != len(joints):
            raise InputError("parameters", f"{len(parameters)} DH rows for {len(joints)} joints")
        if convention not in ("standard", "modified"):
            raise InputError("convention", f"use 'standard' or 'modified', not {convention!r}")
        link = ets.standard_dh if convention == "standard" else ets.modified_dh
        varied = _contributors(joints, geometric)
        chain = []
        for i, (joint, row) in enumerate(zip(joints, parameters, strict=True)):
            a, alpha, d, theta = _dh_row(row, f"parameters[{i}]")
            chain += link(a, alpha, d, theta, i, joint.prismatic, varied.get(joint.name))
        extra = _contributor_joints(geometric, [g.parameter in ("a", "d") for g in geometric])
        return cls(name, joints + extra, _pose(base, "base") + chain + _pose(tool, "tool"),
                   source)

    @classmethod
    def from_urdf(cls, text: str | bytes, base_link: str, tip_link: str, *,
                  limits: Mapping[str, Sequence] | None = None, base=None, tool=None,
                  name: str | None = None, source: str = "",
                  geometric: Sequence[Geometric] = ()) -> "Robot":
        """A robot from the serial chain of a URDF document between two links.

        Each joint's origin (xyz, rpy) is a fixed transform; revolute and continuous joints
        rotate, prismatic ones translate, about their unit axis; fixed joints only carry
        their origin (see `kinematics.urdf`). Limits come from the URDF (continuous joints:
        [-pi, pi]) unless `limits` gives a joint's (lower, upper), SI or with units.

        Parameters
        ----------
        text : str or bytes
            The URDF's XML (not a path: read the file first).
        base_link, tip_link : str
            The chain runs from `base_link` down to `tip_link`.
        limits : mapping, optional
            Joint name -> (lower, upper), replacing the file's.
        base, tool, name, source : optional
            As for `from_ets`; `name` defaults to the URDF's robot name.
        geometric : sequence of Geometric, optional
            Joint origin components (x, y, z, roll, pitch, yaw) and axis tilts (tilt1,
            tilt2) of joints of the chain whose deviations are tolerance contributors (see
            `kinematics.urdf`); each adds a variable after the joints, as for `from_dh`.

        Raises
        ------
        InputError
            XML that is no URDF, joints that make no tree (a link with two parents, a loop,
            two roots, an undeclared link: anywhere in the file), two joints or two links of
            one name, a missing link, a tip not below the base, a mimic, floating or planar
            joint, an axis that is no direction, an origin beyond 1e6 m, missing or reversed
            limits, a `limits` entry for no joint of the chain.

        Examples
        --------
        A planar 2R arm, links 0.4 m and 0.3 m along x, axes along z:

        >>> text = '''<robot name="arm"><link name="base"/><link name="l1"/><link name="tip"/>
        ...   <joint name="q1" type="revolute"><parent link="base"/><child link="l1"/>
        ...     <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/>
        ...   </joint>
        ...   <joint name="q2" type="continuous"><parent link="l1"/><child link="tip"/>
        ...     <origin xyz="0.4 0 0"/><axis xyz="0 0 1"/></joint></robot>'''
        >>> arm = Robot.from_urdf(text, "base", "tip", tool=["0.3 m", 0, 0])
        >>> arm.ets
        'rz(q1) tx(0.4) rz(q2) tx(0.3)'
        >>> [round(float(v), 6) for v in arm.limits[1]]  # continuous: -pi .. pi
        [-3.141593, 3.141593]
        """
        for k, g in enumerate(geometric):
            _no_position(g, f"geometric[{k}]")
        read = urdf.read_urdf(text, base_link, tip_link,
                              geometric=tuple((g.joint, g.parameter) for g in geometric))
        overrides = dict(limits or {})
        joints = []
        for joint_name, kind, given in read.joints:
            given = overrides.pop(joint_name, given)
            if given is None:
                raise InputError(f"urdf: joint {joint_name}",
                                 "has no <limit lower upper>: give them in the file, or in "
                                 "[[robot.joints]] (`limits`)")
            joints.append(_joint(joint_name, kind, *given))
        if overrides:
            raise InputError("joints", f"no joint {', '.join(map(repr, overrides))} between "
                                       f"{base_link!r} and {tip_link!r}; the chain's joints "
                                       f"are {', '.join(read.path)}")
        _unique(geometric, [j.name for j in joints])
        extra = _contributor_joints(geometric, [g.parameter in ("x", "y", "z")
                                                for g in geometric])
        chain = _pose(base, "base") + read.chain + _pose(tool, "tool")
        return cls(name or read.name, joints + extra, chain, source)

    @property
    def moving(self) -> list[Joint]:
        """The joints that move (not the geometric contributors, held at 0)."""
        return [j for j in self.joints if not j.geometric]

    @property
    def dof(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @cached_property
    def limits(self) -> np.ndarray:
        """(N, 2) array of [lower, upper] joint limits, SI."""
        return np.array([[j.lower, j.upper] for j in self.joints], dtype=float)

    @property
    def ets(self) -> str:
        """The chain as an ETS string, joints by name, constants in SI."""
        return " ".join(e.describe(self.joint_names) for e in self.chain)

    def fk(self, Q) -> np.ndarray:
        """Tool pose T = [[R, p], [0, 1]] in the base frame: Q (N,) -> (4, 4); (M, N) -> (M, 4, 4).

        Q in SI (m for prismatic joints, rad for revolute ones); p in m. Raises `InputError`
        when Q does not have N columns.

        >>> import math
        >>> arm = Robot.from_ets("rz(q1) tx(0.4) rz(q2) tx(0.3)",
        ...                      [revolute("q1", -3, 3), revolute("q2", -3, 3)])
        >>> q = [math.pi / 2, -math.pi / 2]  # p = (l1 c1 + l2 c12, l1 s1 + l2 s12) = (0.3, 0.4)
        >>> arm.fk(q)[:3, 3].round(6).tolist()
        [0.3, 0.4, 0.0]
        >>> arm.fk([[0.0, 0.0]] * 5).shape
        (5, 4, 4)
        """
        return self._evaluate("fk", Q, (4, 4))

    def jacobian(self, Q, frame: Frame = "base") -> np.ndarray:
        """Geometric Jacobian at the tool point: Q (N,) -> (6, N); Q (M, N) -> (M, 6, N).

        Rows [dx, dy, dz, rx, ry, rz]: e = J dq is the tool point's displacement (m) and the
        tool's small rotation (rad) for joint errors dq; in `frame` "base", or "tool"
        (J_tool = diag(R^T, R^T) J_base, R the tool orientation). Raises `InputError` for
        another frame or Q without N columns.

        The planar 2R arm, l1 = 0.4 m, l2 = 0.3 m, at q = (0, pi/2): in the base frame
        dx = -l1 s1 - l2 s12, dy = l1 c1 + l2 c12 (columns: -l2 s12, l2 c12), rz = 1, 1:

        >>> import math
        >>> arm = Robot.from_ets("rz(q1) tx(0.4) rz(q2) tx(0.3)",
        ...                      [revolute("q1", -3, 3), revolute("q2", -3, 3)])
        >>> J = arm.jacobian([0.0, math.pi / 2])
        >>> (J.round(6) + 0.0).tolist()  # + 0.0: no -0.0
        [[-0.3, -0.3], [0.4, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [1.0, 1.0]]

        In the tool frame, dx = (l1 s2, 0) and dy = (l1 c2 + l2, l2), whatever q1:

        >>> (arm.jacobian([0.0, math.pi / 2], "tool")[:2].round(6) + 0.0).tolist()
        [[0.4, 0.0], [0.3, 0.3]]
        >>> arm.jacobian([[0.0, 0.0]] * 5, frame="tool").shape
        (5, 6, 2)
        """
        _check_frame(frame)
        return self._evaluate(f"jacobian_{frame}", Q, (6, self.dof))

    def casadi_fk(self) -> ca.Function:
        """q -> T(q) (4 x 4) as a CasADi function, for symbolic use (e.g. inverse kinematics)."""
        return self._functions["fk"]

    def casadi_jacobian(self, frame: Frame = "base") -> ca.Function:
        """q -> J(q) (6 x N) as a CasADi function, for symbolic use (e.g. exact gradients)."""
        _check_frame(frame)
        return self._functions[f"jacobian_{frame}"]

    @property
    def backend(self) -> Literal["compiled", "vm"]:
        """How fk and Jacobians are evaluated: C from the system compiler, or the CasADi VM."""
        return self._kernels[1]

    def _evaluate(self, name: str, Q, shape: tuple[int, int]) -> np.ndarray:
        Q = np.asarray(Q, dtype=float)
        single = Q.ndim == 1
        Q = np.ascontiguousarray(np.atleast_2d(Q))
        if Q.ndim != 2 or Q.shape[1] != self.dof:
            raise InputError("configurations", f"must have shape (M, {self.dof}), got {Q.shape}")
        out = np.empty((Q.shape[0], *shape))
        kernels, backend = self._kernels
        if backend == "compiled":
            batch = kernels[name]
            parallel.split(len(Q), lambda a, b: batch(Q[a:b], out[a:b]))
            return out[0] if single else out
        with self._lock:
            for start in range(0, Q.shape[0], CHUNK):
                stop = min(start + CHUNK, Q.shape[0])
                buffer, trigger = self._buffer(name, stop - start)
                buffer.set_arg(0, memoryview(Q[start:stop]))  # column-major (N, count)
                buffer.set_res(0, memoryview(out[start:stop]))
                trigger()
        return out[0] if single else out

    def _buffer(self, name: str, count: int):
        """The buffer and trigger of `name` mapped over `count` configurations, kept (with the
        mapped function they evaluate) for the BUFFERS most recent (name, count)."""
        key = (name, count)
        entry = self._buffers.pop(key, None)
        if entry is None:
            mapped = self._kernels[0][name].map(count)
            entry = (mapped, *mapped.buffer())
        self._buffers[key] = entry
        while len(self._buffers) > BUFFERS:
            del self._buffers[next(iter(self._buffers))]
        return entry[1], entry[2]

    @cached_property
    def _kernels(self) -> tuple[dict, str]:
        """The functions with their outputs transposed: compiled batches if a C compiler is
        found, else the VM's functions.

        Each configuration's output nonzeros are written column-major (dense: fk's rotation
        has structural zeros); for the transpose these are the row-major entries, so the
        (count, rows, cols) numpy block receives them as they are.
        """
        q = ca.SX.sym("q", self.dof)
        vm = {name: ca.Function(name, [q], [ca.densify(f(q).T)])
              for name, f in self._functions.items()}
        loaded = compiled.load(list(vm.values()))
        if loaded is None:
            return vm, "vm"
        return loaded.batches, "compiled"


def _contributors(joints: list[Joint], geometric: Sequence[Geometric]) -> dict:
    """joint name -> {DH parameter: index of its contributor's variable}."""
    names = [j.name for j in joints]
    _unique(geometric, names)
    varied: dict[str, dict[str, int]] = {}
    for k, g in enumerate(geometric):
        where = f"geometric[{k}]"
        _no_position(g, where)
        if g.joint not in names:
            raise InputError(f"{where}.joint", f"no joint {g.joint!r}; the joints are "
                                               f"{', '.join(names)}")
        if g.parameter not in ets.DH_PARAMETERS:
            raise InputError(f"{where}.parameter", f"a DH parameter is one of "
                                                   f"{', '.join(ets.DH_PARAMETERS)}, not "
                                                   f"{g.parameter!r}")
        if g.parameter in varied.get(g.joint, {}):
            raise InputError(where, f"{g.joint}.{g.parameter} is given twice")
        varied.setdefault(g.joint, {})[g.parameter] = len(joints) + k
    return varied


def _positions(chain: list[Elementary], joints: list[Joint],
               geometric: Sequence[Geometric]) -> dict[int, int]:
    """1-based position in an ETS chain -> index of its contributor's variable."""
    _unique(geometric, [j.name for j in joints])
    positions: dict[int, int] = {}
    for k, g in enumerate(geometric):
        where = f"geometric[{k}]"
        if g.position is None or g.joint is not None or g.parameter is not None:
            raise InputError(where, "an ETS robot's contributor is a transform of its string "
                                    f"by position (1 to {len(chain)}), without joint or "
                                    "parameter")
        if isinstance(g.position, bool) or not isinstance(g.position, int):
            raise InputError(f"{where}.position", f"must be a whole number, got "
                                                  f"{g.position!r}")
        if not 1 <= g.position <= len(chain):
            raise InputError(f"{where}.position", f"{g.position} is not a position of the "
                                                  f"string's {len(chain)} transforms")
        if g.position in positions:
            raise InputError(where, f"position {g.position} is given twice")
        positions[g.position] = len(joints) + k
    return positions


def _no_position(g: Geometric, where: str) -> None:
    """A DH or URDF contributor is a joint's parameter: a `position` is the ETS robots'."""
    if g.position is not None:
        raise InputError(f"{where}.position", "a position in the chain is for ETS robots; "
                                              "give this one's joint and parameter")


def _unique(geometric: Sequence[Geometric], joint_names: list[str]) -> None:
    """Refuse a contributor name given twice or naming a joint."""
    labels = set(joint_names)
    for k, g in enumerate(geometric):
        if g.label in labels:
            raise InputError(f"geometric[{k}]", f"{g.label!r} is given twice or names a joint")
        labels.add(g.label)


def _contributor_joints(geometric: Sequence[Geometric], lengths: list[bool]) -> list[Joint]:
    """Each contributor's variable as a `Joint` held at 0: "prismatic" for a length."""
    return [Joint(g.label, "prismatic" if length else "revolute", 0.0, 0.0, geometric=True)
            for g, length in zip(geometric, lengths, strict=True)]


def _check_frame(frame: str) -> None:
    if frame not in ("base", "tool"):
        raise InputError("frame", f"must be 'base' or 'tool', got {frame!r}")


def _pose(pose, field: str) -> list[Elementary]:
    """The transforms of a fixed pose given as xyz, or (xyz, rpy), or None."""
    if pose is None:
        return []
    pose = list(pose)
    xyz, rpy = (pose, (0, 0, 0)) if len(pose) == 3 else (pose + [None])[:2]
    try:
        xyz = [in_scale(to_si(v, "length"), "xyz") for v in xyz]
        rpy = [to_si(v, "angle") for v in rpy]
        if len(xyz) != 3 or len(rpy) != 3:
            raise InputError("", "give xyz (three lengths) or (xyz, rpy)")
    except (InputError, TypeError) as exc:
        raise InputError(field, getattr(exc, "message", "give xyz (three lengths) or "
                                                        "(xyz, rpy)")) from None
    return ets.pose(tuple(xyz), tuple(rpy))


def _dh_row(row, field: str) -> tuple[float, float, float, float]:
    names = ("a", "alpha", "d", "theta")
    values = ({k: row.get(k, 0.0) for k in names} if hasattr(row, "get")
              else dict(zip(names, row, strict=False)))
    if not hasattr(row, "get") and len(row) != 4:
        raise InputError(field, f"a DH row is (a, alpha, d, theta), got {len(row)} values")
    out = []
    for key in names:
        try:
            length = key in ("a", "d")
            value = to_si(values[key], "length" if length else "angle")
            out.append(in_scale(value) if length else value)
        except InputError as exc:
            raise InputError(f"{field}.{key}", exc.message) from None
    return tuple(out)


def chain_pose(chain: list[Elementary], q) -> tuple:
    """The tool's rotation R (3 x 3) and position p (3) for symbolic joint values q (CasADi
    SX, one entry per variable), and each variable's rotation axis in the base frame (zero
    for a prismatic one): the chain's transforms multiplied left to right."""
    R = ca.SX.eye(3)
    p = ca.SX.zeros(3)
    omega = [ca.SX.zeros(3) for _ in range(q.shape[0])]
    for e in chain:
        axis = ca.DM(e.axis)
        value = e.offset + (q[e.joint] if e.joint is not None else 0)
        if e.kind == "t":
            p = p + ca.mtimes(R, axis) * value
        else:
            if e.joint is not None:
                omega[e.joint] = omega[e.joint] + ca.mtimes(R, axis)
            R = ca.mtimes(R, rotation(e.axis, value))
    return R, p, omega


def _compile(chain: list[Elementary], dof: int) -> dict[str, ca.Function]:
    """Build fk and the base- and tool-frame Jacobians symbolically, once."""
    q = ca.SX.sym("q", dof)
    R, p, omega = chain_pose(chain, q)
    T = ca.vertcat(ca.horzcat(R, p), ca.DM([[0, 0, 0, 1]]))
    J_base = ca.vertcat(ca.jacobian(p, q), ca.horzcat(*omega))
    Rt = R.T
    J_tool = ca.vertcat(ca.mtimes(Rt, J_base[:3, :]), ca.mtimes(Rt, J_base[3:, :]))
    return {
        "fk": ca.Function("fk", [q], [T]),
        "jacobian_base": ca.Function("jacobian_base", [q], [ca.densify(J_base)]),
        "jacobian_tool": ca.Function("jacobian_tool", [q], [ca.densify(J_tool)]),
    }


def rotation(axis: tuple[float, float, float], angle) -> ca.SX:
    """Rodrigues' rotation about a unit axis; exact zeros stay structural for x, y, z."""
    c, s = ca.cos(angle), ca.sin(angle)
    x, y, z = axis
    K = ca.SX(np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]], dtype=float))
    a = ca.SX(np.outer(axis, axis))
    return c * ca.SX.eye(3) + s * K + (1 - c) * a
