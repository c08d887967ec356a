"""Task-space tolerance envelopes (paper section II) as limits on linearised tool errors.

Every envelope takes some rows of the 6 x N Jacobian, in its frame, divided by its allowed
values, so that the requirement reads `g(A, t) <= 1` with `A` those scaled rows and `t` the
joint tolerances (|dq_j| <= t_j). `g` is the envelope's *utilisation*; how it is computed is
the semantics (`model.semantics`).

The constructors take SI values or strings with units: ``prism("1 mm")`` is a 1 mm
pseudocube, ``cone("z", "0.5 deg")`` a pseudocone about the tool's z axis.
"""

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from ..errors import InputError
from ..units import Written, read
from .semantics import Semantics, as_semantics

__all__ = ["AXIS_INDEX", "PERPENDICULAR", "ROW_NAMES", "Envelope", "cone", "ordinary_scale",
           "prism", "pyramid", "sphere", "triangle"]

ROW_NAMES = ("dx", "dy", "dz", "rx", "ry", "rz")
PERPENDICULAR = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}  # tool axes spanning the tilt of an axis
AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class Envelope:
    """Rows `rows` of the Jacobian in `frame`, each limited by `limits` (SI: m or rad).

    `euclidean`: the rows form one vector whose norm is limited by `limits[0]`; otherwise
    each row's absolute value is limited by its own entry of `limits`. `written` keeps the
    values the envelope was made from as they were written (`units.Written`: SI value and
    unit; a prism's three half-widths, a sphere's radius, ...), None for one made directly:
    notes echo them, and a figure may show the envelope's size in their unit. It takes no
    part in comparisons.
    """

    kind: str
    frame: Literal["base", "tool"]
    rows: tuple[int, ...]
    limits: tuple[float, ...]
    euclidean: bool
    label: str = ""
    written: tuple[Written, ...] | None = field(default=None, compare=False, repr=False)

    def scaled_rows(self, J: np.ndarray) -> np.ndarray:
        """(M, r, N) rows of the Jacobians J (M, 6, N) divided by their allowed values."""
        first, last = self.rows[0], self.rows[-1]
        contiguous = list(self.rows) == list(range(first, last + 1))
        A = J[:, first:last + 1, :] if contiguous else J[:, list(self.rows), :]
        return A / np.asarray(self.limits)[None, :, None]

    @property
    def row_names(self) -> list[str]:
        return [ROW_NAMES[r] for r in self.rows]

    def utilisation(self, A: np.ndarray, t: np.ndarray, semantics: Semantics | str = "worst-case"):
        """Per configuration: utilisation (M,) and the index of the limiting row (M,).

        For a Euclidean envelope the limiting row is -1: the whole vector is limited.
        """
        values, rows = self.utilisations(A, np.asarray(t, dtype=float)[None], semantics)
        return values[:, 0], rows[:, 0]

    def utilisations(self, A: np.ndarray, T: np.ndarray, semantics: Semantics | str = "worst-case",
                     rows: bool = True):
        """Utilisation of each tolerance vector T[d] (D, N) at each configuration: (M, D),
        and (unless `rows` is False) the limiting row (M, D), -1 for a Euclidean envelope."""
        # utilisation is homogeneous of degree 1 in A and in T: rows or tolerances far from 1
        # (a 1e-200 m sphere, a 1e9 m one) are scaled to 1 first, each on its own (rows of
        # 1e206 beside zero tolerances too: their square would be inf, times 0 nan), so that
        # no square overflows or underflows, and the scales multiplied back
        a = float(max(A.max(), -A.min())) if A.size else 0.0  # no |A| temporary
        t = float(max(T.max(), -T.min())) if T.size else 0.0
        a, t = _scale(a), _scale(t)
        if a == t == 1.0:
            return as_semantics(semantics).utilisations(self, A, T, rows)
        values, limiting = as_semantics(semantics).utilisations(self, A / a, T / t, rows)
        with np.errstate(over="ignore", under="ignore"):  # beyond 1e308: inf, a FAIL
            return values * a * t, limiting

    def pieces(self, A: np.ndarray, semantics: Semantics | str) -> np.ndarray:
        """The envelope as maps whose |.| or ||.|| must stay <= 1: (M, P, r', N)."""
        return as_semantics(semantics).pieces(self, A)

    def to_dict(self) -> dict:
        """The envelope in SI: its type, frame, rows limited and their limits, and label."""
        return {"type": self.kind, "frame": self.frame, "rows": self.row_names,
                "limits": list(self.limits), "euclidean": self.euclidean, "label": self.label}

    def named(self, name: str) -> "Envelope":
        """The same envelope, its label led by `name`."""
        return replace(self, label=f"{name}: {self.label}") if name else self


def _scale(value: float) -> float:
    """What to divide by a factor of largest magnitude `value` so that its squares neither
    overflow nor underflow: itself beyond 1e-100 .. 1e100, else 1 (0 and non-finite too)."""
    return value if np.isfinite(value) and value > 0 and not 1e-100 < value < 1e100 else 1.0


def ordinary_scale(a: float, t: float) -> bool:
    """Whether rows of largest magnitude `a` and tolerances of largest `t` can be squared as
    they are: both within 1e-100 .. 1e100 (or either zero, when every product is zero)."""
    return (1e-100 < a < 1e100 and 1e-100 < t < 1e100) or a == 0 or t == 0


def prism(half_widths, frame: str = "tool") -> Envelope:
    """Pseudoprism / pseudocube (eqs. 4-5): |e_x| <= c_x, |e_y| <= c_y, |e_z| <= c_z.

    Limits rows dx, dy, dz of the Jacobian, each by its own half-width (worst case:
    ``sum_j |J_ij| t_j <= c_i``).

    Parameters
    ----------
    half_widths : float, str or sequence of 3
        In m or with units (``"1 mm"``); one value for a cube.
    frame : {"tool", "base"}, default "tool"
        The axes x, y, z are the tool's or the base's.

    Raises
    ------
    InputError
        Not 1 or 3 values, a value <= 0, an unknown unit or frame.

    Examples
    --------
    >>> prism("1 mm").limits
    (0.001, 0.001, 0.001)
    >>> prism(["1 mm", "2 mm", "0.5 mm"], frame="base").row_names
    ['dx', 'dy', 'dz']
    """
    written = _positive(half_widths, "length", "half_widths", count=3)
    widths = _si(written)
    return Envelope("prism", _frame(frame), (0, 1, 2), widths, False,
                    f"prism {_lengths(widths)} half-widths ({frame} frame)", written)


def sphere(radius, frame: str = "tool") -> Envelope:
    """Pseudosphere (eq. 3): ||e|| <= R, e = (e_x, e_y, e_z) the tool point's error.

    `radius` in m or with units; `frame` "tool" or "base" (the norm is the same in both).
    Worst case: ``max_s ||J_p diag(s) t|| <= R`` over sign vectors s (J_p: rows dx, dy, dz).
    Raises `InputError` for a radius <= 0 or an unknown unit or frame.

    >>> e = sphere("1 mm")
    >>> e.limits, e.euclidean
    ((0.001,), True)
    """
    written = _positive(radius, "length", "radius", count=1)
    (radius,) = _si(written)
    return Envelope("sphere", _frame(frame), (0, 1, 2), (radius,), True,
                    f"sphere R = {_lengths([radius])}", written)


def cone(axis: str, angle) -> Envelope:
    """Pseudocone about a tool axis (eq. 10): the tilt of that axis, ||(r_a, r_b)|| <= angle.

    (r_a, r_b) are the small rotations about the two tool axes perpendicular to `axis`
    ("x", "y" or "z"; for z: rx, ry); `angle` alpha_e in rad or with units. Raises
    `InputError` for an angle <= 0, an unknown unit or axis.

    Table II's case: on a Z-X-Z wrist at q5 = 90 deg the tilt of z_t is t sqrt(1 + sin^2 q5)
    = t sqrt 2 for equal tolerances t, so t = alpha_e / sqrt 2 is on the boundary:

    >>> import math
    >>> from toldesign import Robot, revolute
    >>> wrist = Robot.from_ets("rz(q4) rx(q5) rz(q6)",
    ...                        [revolute(f"q{i}", -3, 3) for i in (4, 5, 6)])
    >>> e = cone("z", "1.745 mrad")
    >>> e.row_names
    ['rx', 'ry']
    >>> A = e.scaled_rows(wrist.jacobian([[0.0, math.pi / 2, 0.0]], "tool"))
    >>> round(float(e.utilisation(A, [1.745e-3 / math.sqrt(2)] * 3)[0][0]), 9)
    1.0
    """
    written = _positive(angle, "angle", "angle", count=1)
    (angle,) = _si(written)
    rows = tuple(3 + i for i in PERPENDICULAR[_axis(axis)])
    return Envelope("cone", "tool", rows, (angle,), True,
                    f"cone about {axis}_t, alpha = {_angles([angle])}", written)


def pyramid(axis: str, angles) -> Envelope:
    """Pseudopyramid about a tool axis (eq. 15): |r_a| <= a1, |r_b| <= a2.

    (r_a, r_b) as for `cone` (for axis "z": rx, ry); `angles` [a1, a2] in rad or with units,
    one value for both. Raises `InputError` for an angle <= 0, an unknown unit or axis.

    >>> e = pyramid("z", ["1 mrad", "2 mrad"])
    >>> e.row_names, e.limits
    (['rx', 'ry'], (0.001, 0.002))
    """
    written = _positive(angles, "angle", "angles", count=2)
    angles = _si(written)
    rows = tuple(3 + i for i in PERPENDICULAR[_axis(axis)])
    return Envelope("pyramid", "tool", rows, angles, False,
                    f"pyramid about {axis}_t, {_angles(angles)}", written)


def triangle(axis: str, angle) -> Envelope:
    """Pseudotriangle about a tool axis (eq. 11): rotation about it, |r_axis| <= beta.

    `axis` "x", "y" (the paper's tangent vector) or "z"; `angle` beta in rad or with units.
    Raises `InputError` for an angle <= 0, an unknown unit or axis.

    >>> e = triangle("z", "2 mrad")
    >>> e.row_names, e.limits
    (['rz'], (0.002,))
    """
    written = _positive(angle, "angle", "angle", count=1)
    (angle,) = _si(written)
    return Envelope("triangle", "tool", (3 + AXIS_INDEX[_axis(axis)],), (angle,), False,
                    f"triangle about {axis}_t, beta = {_angles([angle])}", written)


def _positive(values, kind, field: str, count: int) -> tuple[Written, ...]:
    """`count` positive quantities, as written, from one value (repeated) or `count` values."""
    many = isinstance(values, list | tuple | np.ndarray)
    values = list(values) if many else [values] * count
    if len(values) != count:
        raise InputError(field, f"give {count} values, got {len(values)}")
    out = []
    for k, value in enumerate(values):
        where = f"{field}[{k}]" if count > 1 else field
        try:
            out.append(read(value, kind))
        except InputError as exc:
            raise InputError(where, exc.message) from None
        if not out[-1].si > 0:
            raise InputError(where, "must be positive")
    return tuple(out)


def _si(written: tuple[Written, ...]) -> tuple[float, ...]:
    return tuple(w.si for w in written)


def _frame(frame: str) -> Literal["tool", "base"]:
    if frame not in ("tool", "base"):
        raise InputError("frame", f"must be 'tool' or 'base', got {frame!r}")
    return frame


def _axis(axis: str) -> str:
    if axis not in AXIS_INDEX:
        raise InputError("axis", f"must be 'x', 'y' or 'z', got {axis!r}")
    return axis


def _lengths(values) -> str:
    return " x ".join(f"{v * 1e3:.6g}" for v in values) + " mm"


def _angles(values) -> str:
    return ", ".join(f"{v * 1e3:.6g}" for v in values) + " mrad"
