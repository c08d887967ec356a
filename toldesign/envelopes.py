"""Task-space tolerance envelopes (paper section II) as limits on linearised tool errors.

Every envelope takes some rows of the 6 x N Jacobian, in its frame, divided by its allowed
values, so that the requirement reads `g(A, t) <= 1` with `A` those scaled rows and `t` the
joint tolerances (|dq_j| <= t_j). `g` is the envelope's *utilisation*; how it is computed is
the semantics:

- ``worst-case`` (default, exact): the largest error over the whole box of joint errors.
  Per-component limits give abs-sums `sum_j |A_ij| t_j`; Euclidean ones the largest norm
  over the box's vertices, `max_s ||A diag(s) t||` (a convex function peaks at a vertex).
- ``paper``: eq. (17)/(26) as printed, every joint error at +t_j: `|A t|` per component,
  `||A t||` for Euclidean limits. Reproduces the paper's tables; not a bound.
- ``abs-bound``: eq. (26)'s conservative `|| |A| t ||` for Euclidean limits (for
  per-component limits it equals worst-case).
- `Statistical` (``statistical``): joint errors random, normal with sigma_j = t_j / z_t or
  uniform on [-t_j, t_j] (sigma_j = t_j / sqrt 3); a component's error then has standard
  deviation ||A_i * sigma||, and z_e of them must fit: `z_e ||A_i * sigma|| <= 1`; for a
  Euclidean limit, `z_e sqrt(E ||e||^2) = z_e ||A * sigma||_F <= 1`. Second-order cones.
"""

import itertools
from dataclasses import dataclass
from typing import Literal

import cvxpy as cp
import numpy as np

from .errors import InputError

SEMANTICS: tuple[str, ...] = ("worst-case", "paper", "abs-bound", "statistical")


@dataclass(frozen=True)
class Statistical:
    """Random joint errors: `distribution` of dq_j given t_j, and the z_e errors required."""

    distribution: Literal["normal", "uniform"] = "normal"
    z_t: float = 3.0  # normal: t_j = z_t sigma_j
    z_e: float = 3.0  # the task-space requirement is z_e standard deviations

    @property
    def factor(self) -> float:
        """z_e sigma_j / t_j: the statistical gauge is factor * ||A_i * t||."""
        sigma_per_t = 1 / self.z_t if self.distribution == "normal" else 1 / np.sqrt(3)
        return self.z_e * sigma_per_t

    def __str__(self) -> str:
        return (f"statistical ({self.distribution}, z_t = {self.z_t:g}, z_e = {self.z_e:g})"
                if self.distribution == "normal" else
                f"statistical (uniform, z_e = {self.z_e:g})")


Semantics = Literal["worst-case", "paper", "abs-bound"] | Statistical
ROW_NAMES = ("dx", "dy", "dz", "rx", "ry", "rz")
PERPENDICULAR = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}  # tool axes spanning the tilt of an axis
AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
MAX_VERTEX_JOINTS = 16  # 2**15 sign vertices per configuration is the most we enumerate
CHUNK = 4096


@dataclass(frozen=True)
class Envelope:
    """Rows `rows` of the Jacobian in `frame`, each limited by `limits` (SI: m or rad).

    `euclidean`: the rows form one vector whose norm is limited by `limits[0]`; otherwise
    each row's absolute value is limited by its own entry of `limits`.
    """

    kind: str
    frame: Literal["base", "tool"]
    rows: tuple[int, ...]
    limits: tuple[float, ...]
    euclidean: bool
    label: str = ""

    def scaled_rows(self, J: np.ndarray) -> np.ndarray:
        """(M, r, N) rows of the Jacobians J (M, 6, N) divided by their allowed values."""
        first, last = self.rows[0], self.rows[-1]
        contiguous = list(self.rows) == list(range(first, last + 1))
        A = J[:, first:last + 1, :] if contiguous else J[:, list(self.rows), :]
        return A / np.asarray(self.limits)[None, :, None]

    @property
    def row_names(self) -> list[str]:
        return [ROW_NAMES[r] for r in self.rows]

    def utilisation(self, A: np.ndarray, t: np.ndarray, semantics: Semantics = "worst-case"):
        """Per configuration: utilisation (M,) and the index of the limiting row (M,).

        For a Euclidean envelope the limiting row is -1: the whole vector is limited.
        """
        values, rows = self.utilisations(A, np.asarray(t, dtype=float)[None], semantics)
        return values[:, 0], rows[:, 0]

    def utilisations(self, A: np.ndarray, T: np.ndarray, semantics: Semantics = "worst-case",
                     rows: bool = True):
        """Utilisation of each tolerance vector T[d] (D, N) at each configuration: (M, D),
        and (unless `rows` is False) the limiting row (M, D), -1 for a Euclidean envelope."""
        _check_semantics(semantics)
        M, D = A.shape[0], T.shape[0]
        whole = np.full((M, D), -1)
        if isinstance(semantics, Statistical):
            variances = (A**2) @ (T**2).T  # (M, r, D): squared standard deviations / t-scale
            if self.euclidean:
                return semantics.factor * np.sqrt(variances.sum(axis=1)), whole
            per_row = semantics.factor * np.sqrt(variances)
        elif not self.euclidean:
            per_row = np.abs(A @ T.T) if semantics == "paper" else np.abs(A) @ T.T
        elif semantics == "paper":
            return np.linalg.norm(A @ T.T, axis=1), whole
        elif semantics == "abs-bound":
            return np.linalg.norm(np.abs(A) @ T.T, axis=1), whole
        else:
            return self._vertex_norms(A, T), whole
        return per_row.max(axis=1), per_row.argmax(axis=1) if rows else whole

    def _vertex_norms(self, A: np.ndarray, T: np.ndarray) -> np.ndarray:
        """max over sign vertices s of ||A diag(s) t|| for each t in T: (M, D)."""
        active = np.flatnonzero(np.any(T > 0, axis=0) & np.any(A != 0, axis=(0, 1)))
        signs = sign_vertices(len(active))  # joints that add nothing need no sign
        K, D = len(signs), len(T)
        W = (signs[:, None, :] * T[None, :, active]).reshape(K * D, len(active))
        step = max(1, CHUNK * 16 // (K * D))
        out = []
        for start in range(0, A.shape[0], step):
            E = A[start:start + step][:, :, active] @ W.T  # (m, r, K D)
            norms = np.sqrt(np.einsum("mrk,mrk->mk", E, E))
            out.append(norms.reshape(-1, K, D).max(axis=1))
        return np.concatenate(out) if out else np.zeros((0, D))

    def pieces(self, A: np.ndarray, semantics: Semantics) -> np.ndarray:
        """The envelope as maps whose |.| or ||.|| must stay <= 1: (M, P, r', N).

        Linear pieces (r' = 1) for per-component limits, one vector piece per sign vertex for
        Euclidean worst-case limits. Valid for t >= 0, where |A| t = A' t with A' = |A|.
        """
        _check_semantics(semantics)
        if isinstance(semantics, Statistical):
            diagonal = semantics.factor * A[..., None] * np.eye(A.shape[2])  # (M, r, N, N)
            if self.euclidean:
                return diagonal.reshape(A.shape[0], 1, -1, A.shape[2])
            return diagonal
        if not self.euclidean:
            B = A if semantics == "paper" else np.abs(A)
            return B[:, :, None, :]
        if semantics == "paper":
            return A[:, None]
        if semantics == "abs-bound":
            return np.abs(A)[:, None]
        signs = sign_vertices(A.shape[2])
        return A[:, None, :, :] * signs[None, :, None, :]

    def constraints(self, A: np.ndarray, semantics: Semantics, T: np.ndarray, t0: np.ndarray,
                    x: cp.Variable) -> list[cp.Constraint]:
        """cvxpy form of `utilisation <= 1` at every configuration for t = t0 + T x >= 0."""
        moving = np.flatnonzero((np.any(T != 0, axis=1) | (t0 != 0))
                                & np.any(A != 0, axis=(0, 1)))  # other joints add nothing
        P = self.pieces(A[:, :, moving], semantics)
        M, K, r, _ = P.shape
        C = (P @ T[moving]).reshape(M * K, r, -1)  # (MK, r, nx)
        c = (P @ t0[moving]).reshape(M * K, r)
        if r == 1:
            expr = C[:, 0, :] @ x + c[:, 0]
            return [expr <= 1, expr >= -1] if semantics == "paper" else [expr <= 1]
        rows = cp.vstack([C[:, k, :] @ x + c[:, k] for k in range(r)])
        return [cp.norm(rows, 2, axis=0) <= 1]


def sign_vertices(count: int) -> np.ndarray:
    """The 2**(count-1) sign vectors with first entry +1 (s and -s give the same norm)."""
    if count > MAX_VERTEX_JOINTS:
        raise InputError("envelopes", f"exact worst case over {count} joints needs "
                                      f"2**{count - 1} sign vertices; at most "
                                      f"{MAX_VERTEX_JOINTS} joints are supported")
    if count == 0:
        return np.ones((1, 0))
    rest = list(itertools.product((1.0, -1.0), repeat=count - 1))
    return np.array([(1.0, *signs) for signs in rest])


def _check_semantics(semantics) -> None:
    if not isinstance(semantics, Statistical) and semantics not in SEMANTICS[:3]:
        raise InputError("semantics", f"unknown semantics {semantics}; "
                                      f"use one of {', '.join(SEMANTICS)}")


def prism(half_widths, frame="tool") -> Envelope:
    """Pseudoprism / pseudocube (eqs. 4-5): |e_x| <= c_x, |e_y| <= c_y, |e_z| <= c_z."""
    return Envelope("prism", frame, (0, 1, 2), tuple(half_widths), False,
                    f"prism {_lengths(half_widths)} half-widths ({frame} frame)")


def sphere(radius, frame="tool") -> Envelope:
    """Pseudosphere (eq. 3): ||e|| <= R."""
    return Envelope("sphere", frame, (0, 1, 2), (radius,), True, f"sphere R = {_lengths([radius])}")


def cone(axis, angle) -> Envelope:
    """Pseudocone about a tool axis (eq. 10): the tilt of that axis, ||(r_a, r_b)|| <= angle."""
    rows = tuple(3 + i for i in PERPENDICULAR[axis])
    return Envelope("cone", "tool", rows, (angle,), True,
                    f"cone about {axis}_t, alpha = {_angles([angle])}")


def pyramid(axis, angles) -> Envelope:
    """Pseudopyramid about a tool axis (eq. 15): |r_a| <= a1, |r_b| <= a2."""
    rows = tuple(3 + i for i in PERPENDICULAR[axis])
    return Envelope("pyramid", "tool", rows, tuple(angles), False,
                    f"pyramid about {axis}_t, {_angles(angles)}")


def triangle(axis, angle) -> Envelope:
    """Pseudotriangle about a tool axis (eq. 11): rotation about it, |r_axis| <= beta."""
    return Envelope("triangle", "tool", (3 + AXIS_INDEX[axis],), (angle,), False,
                    f"triangle about {axis}_t, beta = {_angles([angle])}")


def _lengths(values) -> str:
    return " x ".join(f"{v * 1e3:.6g}" for v in values) + " mm"


def _angles(values) -> str:
    return ", ".join(f"{v * 1e3:.6g}" for v in values) + " mrad"
