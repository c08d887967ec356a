"""Elementary transform sequences (ETS): the one robot representation.

A robot is a chain of elementary transforms, each a translation along or a rotation about a
unit axis of the current frame, by a constant plus, optionally, one joint variable. Standard
DH, modified DH and ETS strings all compile to this; an arbitrary unit axis (URDF joints)
needs no other change.
"""

import re
from dataclasses import dataclass, replace
from typing import Literal

from ..errors import InputError
from ..units import Written, article, read, to_si

__all__ = ["AXES", "DH_PARAMETERS", "MAX_LENGTH", "POSE_PARAMETERS", "Elementary", "ets_joints",
           "in_scale", "modified_dh", "parse_ets", "pose", "standard_dh", "vary",
           "written_constants"]

AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
# the largest length a robot's chain may have (m): "moves no envelope" is judged against the
# largest Jacobian entry (1e-12 of it is round-off), so beside 1000 km a lever of 1 um is
# still resolved, and no robot is larger
MAX_LENGTH = 1e6


def in_scale(value: float, label: str = "") -> float:
    """`value` (m), or beyond MAX_LENGTH an `InputError` led by `label` (no field: the
    caller names it)."""
    if abs(value) > MAX_LENGTH:
        raise InputError("", f"{label + ': ' if label else ''}{value:g} m is no robot's "
                             f"dimension: at most {MAX_LENGTH:g} m (1000 km), beyond which a "
                             "micrometre's lever is lost in round-off beside it")
    return value


@dataclass(frozen=True)
class Elementary:
    """`t` (translate) or `r` (rotate) along/about `axis` by `offset + q[joint]`."""

    kind: Literal["t", "r"]
    axis: tuple[float, float, float]
    offset: float = 0.0
    joint: int | None = None

    def describe(self, joint_names: list[str]) -> str:
        """E.g. "rz(q4+1.5708)": the joint by name, constants in SI."""
        name = {v: k for k, v in AXES.items()}.get(
            self.axis, "[" + ", ".join(f"{c + 0.0:.6g}" for c in self.axis) + "]")
        value = joint_names[self.joint] if self.joint is not None else ""
        if self.offset or self.joint is None:
            value += f"{self.offset:+.6g}" if value else f"{self.offset:.6g}"
        return f"{self.kind}{name}({value})"


DH_PARAMETERS = ("a", "alpha", "d", "theta")


def standard_dh(a: float, alpha: float, d: float, theta: float, joint: int,
                prismatic: bool, varied: dict[str, int] | None = None) -> list[Elementary]:
    """One standard DH link: rz(theta) tz(d) tx(a) rx(alpha); the joint adds to theta or d.

    `varied` maps DH parameters to variables that add to them (geometric tolerance
    contributors): each becomes a transform of the same kind and axis right after the
    parameter's own, kept even where the nominal value is 0 (tz(d) tz(p) = tz(d + p))."""
    return _link([("theta", Elementary("r", AXES["z"], theta, None if prismatic else joint)),
                  ("d", Elementary("t", AXES["z"], d, joint if prismatic else None)),
                  ("a", Elementary("t", AXES["x"], a)),
                  ("alpha", Elementary("r", AXES["x"], alpha))], varied)


def modified_dh(a: float, alpha: float, d: float, theta: float, joint: int,
                prismatic: bool, varied: dict[str, int] | None = None) -> list[Elementary]:
    """One modified (Craig) DH link: tx(a) rx(alpha) rz(theta) tz(d); `varied` as for
    `standard_dh`."""
    return _link([("a", Elementary("t", AXES["x"], a)),
                  ("alpha", Elementary("r", AXES["x"], alpha)),
                  ("theta", Elementary("r", AXES["z"], theta, None if prismatic else joint)),
                  ("d", Elementary("t", AXES["z"], d, joint if prismatic else None))], varied)


def _link(parts: list[tuple[str, Elementary]], varied: dict[str, int] | None) -> list[Elementary]:
    chain = []
    for parameter, element in parts:
        chain.append(element)
        if varied and parameter in varied:
            chain.append(Elementary(element.kind, element.axis, 0.0, varied[parameter]))
    return _drop_zeros(chain)


POSE_PARAMETERS = ("x", "y", "z", "roll", "pitch", "yaw")


def pose(xyz: tuple[float, float, float], rpy: tuple[float, float, float],
         varied: dict[str, int] | None = None) -> list[Elementary]:
    """A fixed transform Trans(xyz) Rz(yaw) Ry(pitch) Rx(roll), as elementary transforms;
    `varied` maps its components (x, y, z, roll, pitch, yaw) to variables that add to them,
    as for `standard_dh`."""
    roll, pitch, yaw = rpy
    return _link([("x", Elementary("t", AXES["x"], xyz[0])),
                  ("y", Elementary("t", AXES["y"], xyz[1])),
                  ("z", Elementary("t", AXES["z"], xyz[2])),
                  ("yaw", Elementary("r", AXES["z"], yaw)),
                  ("pitch", Elementary("r", AXES["y"], pitch)),
                  ("roll", Elementary("r", AXES["x"], roll))], varied)


def vary(chain: list[Elementary], positions: dict[int, int]) -> list[Elementary]:
    """`chain` with a variable added to the constant of each transform at a 1-based
    position (position -> variable index): a transform of the same kind and axis right
    after it, so that tx(c) tx(p) = tx(c + p)."""
    out = []
    for position, element in enumerate(chain, start=1):
        out.append(element)
        if position in positions:
            out.append(Elementary(element.kind, element.axis, 0.0, positions[position]))
    return out


def _drop_zeros(chain: list[Elementary]) -> list[Elementary]:
    return [e for e in chain if e.joint is not None or e.offset != 0.0]


_TOKEN = re.compile(r"\s*([tr])([xyz])\s*\(([^()]*)\)\s*")
_VALUE = re.compile(r"^\s*([A-Za-z_]\w*)\s*(?:([+-])\s*(.+?))?\s*$")


def parse_ets(text: str, joint_names: list[str], prismatic: list[bool],
              field: str = "robot.ets") -> list[Elementary]:
    """Parse e.g. "tx(q1) rz(q4 + 90 deg) tz(100 mm)"; every joint appears once, in order."""
    chain = [_element(kind, axis, argument, joint_names, prismatic, field)
             for kind, axis, argument in _transforms(text, field)]
    used = [e.joint for e in chain if e.joint is not None]
    for index, name in enumerate(joint_names):
        if used.count(index) != 1:
            raise InputError(field, f"joint {name!r} must appear exactly once, "
                                    f"appears {used.count(index)} times")
    if used != sorted(used):
        raise InputError(field, "joint variables must appear in the order of [[robot.joints]]")
    return chain


def _transforms(text: str, field: str):
    """Each transform of an ETS string: (kind "t" or "r", axis "x", "y" or "z", argument)."""
    position = 0
    while position < len(text):
        match = _TOKEN.match(text, position)
        if not match:
            raise InputError(field, f"cannot read {text[position:].strip()[:30]!r}; expected "
                                    "transforms like tx(q1), rz(0.5 deg), tz(0.1)")
        yield match.groups()
        position = match.end()


def ets_joints(text: str, field: str = "robot.ets") -> list[tuple[str, str]]:
    """The joint variables of an ETS string in order, each (name, "prismatic" for a
    translation's, "revolute" for a rotation's): what `parse_ets` needs told, read off the
    string (a name in a transform's argument, alone or with an offset, is a joint's).

    >>> ets_joints("tz(d1) rz(q2 - 90 deg) tx(0.3 m)")
    [('d1', 'prismatic'), ('q2', 'revolute')]
    """
    joints = [(value.group(1), "prismatic" if kind == "t" else "revolute")
              for kind, _, argument in _transforms(text, field)
              if (value := _VALUE.match(argument))]
    if not joints:
        raise InputError(field, "names no joint: write each joint's variable in its "
                                "transform, e.g. rz(q1)")
    return joints


def written_constants(text: str) -> list[tuple[str, Written]]:
    """Each constant of a string `parse_ets` reads (a transform's, or a joint's offset), as
    written, with its transform: "rz(q1 - 90) tx(0.4 m)" -> [("rz(q1 - 90)", -90 bare),
    ("tx(0.4 m)", 0.4 m)]."""
    out = []
    for match in _TOKEN.finditer(text):
        kind, _, argument = match.groups()
        value = _VALUE.match(argument)
        if value and value.group(2) is None:  # a joint alone
            continue
        written = read((value.group(3) if value else argument).strip(),
                       "length" if kind == "t" else "angle")
        if value and value.group(2) == "-":
            written = replace(written, si=-written.si)
        out.append((match.group(0).strip(), written))
    return out


def _element(kind: str, axis: str, argument: str, joint_names: list[str],
             prismatic: list[bool], field: str) -> Elementary:
    quantity_kind = "length" if kind == "t" else "angle"
    value = _VALUE.match(argument)
    if value and value.group(1) in joint_names:
        name, sign, rest = value.groups()
        joint = joint_names.index(name)
        if prismatic[joint] != (kind == "t"):
            kind_name, expected = (("prismatic", "a translation") if prismatic[joint]
                                   else ("revolute", "a rotation"))
            raise InputError(field, f"joint {name!r} is {kind_name} and must be {expected}, "
                                    f"not {kind}{axis}({argument})")
        offset = 0.0
        if rest is not None:
            offset = _quantity(rest, quantity_kind, field) * (-1.0 if sign == "-" else 1.0)
        return Elementary(kind, AXES[axis], offset, joint)
    if value and value.group(2) is None and not _looks_numeric(argument):
        raise InputError(field, f"{argument.strip()!r} in {kind}{axis}(...) is neither a joint "
                                f"({', '.join(joint_names)}) nor {article(quantity_kind)}")
    return Elementary(kind, AXES[axis], _quantity(argument, quantity_kind, field))


def _looks_numeric(text: str) -> bool:
    return bool(re.match(r"^\s*[-+]?(\d|\.\d)", text))


def _quantity(text: str, kind, field: str) -> float:
    try:
        value = to_si(text.strip(), kind)
        return in_scale(value, text.strip()) if kind == "length" else value
    except ValueError as exc:
        raise InputError(field, str(exc)) from None
