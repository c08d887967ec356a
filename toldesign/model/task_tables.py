"""Tables of poses and of joint values: CSV text, or columns and rows given inline.

A table's first line names its columns, each with its unit in brackets or parentheses
(`x [mm]`, `roll (deg)`; a column without one is SI, m or rad); every other line is one row
of numbers. Lines that are empty or start with `#` are skipped. The same table may be given
inline in a problem file (or an HTTP body) as `columns = [...]` and `rows = [[...], ...]`.

- Poses (`PoseList`): columns x, y, z (lengths) and either a unit quaternion qw, qx, qy,
  qz (no unit; normalised) or roll, pitch, yaw (angles, R = Rz(yaw) Ry(pitch) Rx(roll)).
- A joint trajectory (`Trajectory`): one column per joint, named as the robot's joints
  (each once, in any order), optionally a `time` column (ignored but for being a number).
"""

import csv
import io
import math
import re
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..kinematics import poses
from ..units import to_si

__all__ = ["MAX_ROWS", "PoseList", "Table", "Trajectory", "read_table"]

MAX_ROWS = 1_000_000  # a trajectory's rows are held at once (pose lists stream)
_HEADER = re.compile(r"^\s*([A-Za-z_]\w*)\s*(?:[\[(]\s*([^\])]*?)\s*[\])])?\s*$")


@dataclass(frozen=True)
class Table:
    """Columns by name, each with its unit ('' for SI) and its values as given."""

    names: tuple[str, ...]
    units: tuple[str, ...]
    values: np.ndarray  # (rows, columns)
    where: str

    def column(self, name: str, kind: str | None) -> np.ndarray:
        """A column in SI (kind "length" or "angle"), or as given (kind None: no unit)."""
        k = self.names.index(name)
        unit = self.units[k]
        if kind is None:
            if unit:
                raise InputError(f"{self.where}: column {name}", f"takes no unit, got {unit!r}")
            return self.values[:, k]
        try:
            factor = to_si(f"1 {unit}", kind) if unit else 1.0
        except InputError as exc:
            raise InputError(f"{self.where}: column {name}", exc.message) from None
        return self.values[:, k] * factor


def read_table(text: str | None = None, columns=None, rows=None,
               where: str = "table") -> Table:
    """The table of CSV `text`, or of `columns` (names with units) and `rows` (numbers)."""
    if (text is None) == (columns is None):
        raise InputError(where, "give the table as CSV text, or as columns and rows")
    if text is not None:
        lines = [line for line in io.StringIO(text)
                 if line.strip() and not line.lstrip().startswith("#")]
        parsed = list(csv.reader(lines, skipinitialspace=True))
        if not parsed:
            raise InputError(where, "the table is empty: give a header line and rows")
        columns, rows = parsed[0], parsed[1:]
    if not isinstance(columns, list | tuple) or not columns:
        raise InputError(f"{where}.columns", "name the columns")
    names, units = [], []
    for k, header in enumerate(columns):
        match = _HEADER.match(str(header))
        if not match:
            raise InputError(f"{where}: column {k + 1}", f"{header!r} is not a name with an "
                                                         "optional unit, like 'x [mm]'")
        name, unit = match.group(1), match.group(2) or ""
        if name in names:
            raise InputError(f"{where}: column {name}", "is named twice")
        names.append(name)
        units.append(unit)
    if not isinstance(rows, list | tuple) or not rows:
        raise InputError(f"{where}.rows", "the table has no rows")
    if len(rows) > MAX_ROWS:
        raise InputError(f"{where}.rows", f"{len(rows):,} rows; at most {MAX_ROWS:,}")
    values = np.empty((len(rows), len(names)))
    for m, row in enumerate(rows):
        if not isinstance(row, list | tuple) or len(row) != len(names):
            given = len(row) if isinstance(row, list | tuple) else "no"
            raise InputError(f"{where}: row {m + 1}", f"has {given} values for {len(names)} "
                                                      "columns")
        for k, value in enumerate(row):
            try:
                number = float(value) if not isinstance(value, bool) else math.nan
            except (TypeError, ValueError):
                number = math.nan
            if not math.isfinite(number):
                raise InputError(f"{where}: row {m + 1}, column {names[k]}",
                                 f"{value!r} is not a finite number")
            values[m, k] = number
    return Table(tuple(names), tuple(units), values, where)


@dataclass(frozen=True)
class PoseList:
    """Listed tool poses (M, 4, 4) in the base frame (a table's, moved by its `frame`)."""

    poses: np.ndarray

    @classmethod
    def from_table(cls, table: Table, frame: np.ndarray | None = None) -> "PoseList":
        names = set(table.names)
        for name in ("x", "y", "z"):
            if name not in names:
                raise InputError(table.where, f"has no column {name!r}: the columns are x, y, "
                                              "z and qw, qx, qy, qz or roll, pitch, yaw")
        quaternion, rpy = {"qw", "qx", "qy", "qz"}, {"roll", "pitch", "yaw"}
        extra = names - {"x", "y", "z"} - quaternion - rpy
        if extra:
            raise InputError(table.where, f"unknown column {sorted(extra)[0]!r}: the columns "
                                          "are x, y, z and qw, qx, qy, qz or roll, pitch, yaw")
        given = names & (quaternion | rpy)
        if given == quaternion:
            q = np.stack([table.column(n, None) for n in ("qw", "qx", "qy", "qz")], axis=1)
            norm = np.linalg.norm(q, axis=1)
            if np.any(norm < 1e-9):
                m = int(np.argmax(norm < 1e-9))
                raise InputError(f"{table.where}: row {m + 1}", "the quaternion is zero")
            R = poses.quaternion_matrix(q)
        elif given == rpy:
            R = poses.rpy_matrix(np.stack([table.column(n, "angle")
                                           for n in ("roll", "pitch", "yaw")], axis=1))
        else:
            raise InputError(table.where, "give the orientation as all of qw, qx, qy, qz or "
                                          "all of roll, pitch, yaw, not "
                                          + (", ".join(sorted(given)) or "neither"))
        p = np.stack([table.column(n, "length") for n in ("x", "y", "z")], axis=1)
        T = poses.homogeneous(R, p)
        return cls(T if frame is None else frame @ T)

    def to_dict(self) -> dict:
        return {"kind": "poses", "poses": len(self.poses), "coordinates": ["pose"]}


@dataclass(frozen=True)
class Trajectory:
    """Recorded joint values: a table whose columns name the robot's joints."""

    table: Table

    def configurations(self, robot) -> np.ndarray:
        """(M, N) in SI, the robot's joint order, geometric contributors at 0; each joint
        named once and every value within its limits."""
        t = self.table
        moving = robot.moving
        known = {j.name for j in moving}
        for name in t.names:
            if name not in known and name != "time":
                raise InputError(t.where, f"column {name!r} names no joint of the robot; its "
                                          f"joints are {', '.join(sorted(known))} (and a "
                                          "`time` column is allowed)")
        missing = [j.name for j in moving if j.name not in t.names]
        if missing:
            raise InputError(t.where, f"has no column for joint {', '.join(missing)}")
        Q = np.zeros((len(t.values), robot.dof))
        for k, joint in enumerate(robot.joints):
            if joint.geometric:
                continue
            values = t.column(joint.name, joint.quantity)
            outside = (values < joint.lower) | (values > joint.upper)
            if outside.any():
                m = int(np.argmax(outside))
                raise InputError(f"{t.where}: row {m + 1}, column {joint.name}",
                                 f"{values[m]:g} {joint.unit} is outside the joint limits "
                                 f"[{joint.lower:g}, {joint.upper:g}]")
            Q[:, k] = values
        return Q

    def to_dict(self) -> dict:
        return {"kind": "trajectory", "rows": len(self.table.values),
                "coordinates": ["sample"]}
