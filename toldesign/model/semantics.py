"""What "the envelope holds" means for joint tolerances t (|dq_j| <= t_j): one class each.

An envelope hands its scaled Jacobian rows A (M, r, N: rows divided by their allowed values)
to a semantics, which says how large the error may get, as a utilisation (1.0 is the
boundary), and as *pieces*: maps whose |.| (one row) or ||.|| (several) must stay <= 1, the
form the exact domains and the convex programs use (their cvxpy form is
`synthesis.constraints`, kept apart as cvxpy keeps its atoms apart from their
canonicalisers). Adding a semantics is a class here, its constraint there, and its test.

- `WorstCase` (``worst-case``, the default, exact): the largest error over the whole box of
  joint errors. Per-component limits give abs-sums `sum_j |A_ij| t_j`; Euclidean ones the
  largest norm over the box's vertices, `max_s ||A diag(s) t||` (a convex function peaks at
  a vertex).
- `Paper` (``paper``): eq. (17)/(26) as printed, every joint error at +t_j: `|A t|` per
  component, `||A t||` for Euclidean limits. Reproduces the paper's tables; not a bound.
- `AbsBound` (``abs-bound``): eq. (26)'s conservative `|| |A| t ||` for Euclidean limits
  (for per-component limits it equals the worst case).
- `Statistical` (``statistical``): joint errors random, normal with sigma_j = t_j / z_t or
  uniform on [-t_j, t_j] (sigma_j = t_j / sqrt 3); a component's error then has standard
  deviation ||A_i * sigma||, and z_e of them must fit: `z_e ||A_i * sigma|| <= 1`; for a
  Euclidean limit, `z_e sqrt(E ||e||^2) = z_e ||A * sigma||_F <= 1`.
"""

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np

from ..errors import InputError

if TYPE_CHECKING:
    from .envelopes import Envelope

__all__ = ["MAX_VERTEX_JOINTS", "SEMANTICS", "AbsBound", "Paper", "Semantics", "Statistical",
           "WorstCase", "as_semantics", "sign_vertices"]

SEMANTICS: tuple[str, ...] = ("worst-case", "paper", "abs-bound", "statistical")
MAX_VERTEX_JOINTS = 16  # 2**15 sign vertices per configuration is the most we enumerate
CHUNK = 4096


class Semantics:
    """Base class: how the error of tolerances t is measured against an envelope."""

    name: ClassVar[str]
    certifiable: ClassVar[bool] = True  # `smooth_piece` is defined: one row or sign vertex

    def utilisations(self, envelope: "Envelope", A: np.ndarray, T: np.ndarray,
                     rows: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Utilisation of each tolerance vector T[d] (D, N) at each configuration: (M, D),
        and the limiting row (M, D): -1 for a Euclidean envelope, or when `rows` is False."""
        raise NotImplementedError

    def pieces(self, envelope: "Envelope", A: np.ndarray) -> np.ndarray:
        """The envelope as maps whose |.| or ||.|| must stay <= 1: (M, P, r', N).

        Valid for t >= 0 (where |A| t = A' t with A' = |A|)."""
        raise NotImplementedError

    def linear_pieces(self, envelope: "Envelope") -> bool:
        """Whether every piece is one row bounded on one side (a half-plane for t >= 0)."""
        return False

    def smooth_piece(self, envelope: "Envelope", A: np.ndarray, t: np.ndarray):
        """The smooth piece that is worst at one configuration (A: (r, N) scaled rows):
        (positions k of the envelope rows it uses, signs S (len(k), N)) such that the
        utilisation there is ||(S * A[k]) t||. Used to follow the worst case continuously."""
        raise NotImplementedError

    def to_dict(self) -> dict:
        return {"name": self.name}

    def __str__(self) -> str:
        return self.name


def _per_row(values: np.ndarray, rows: bool) -> tuple[np.ndarray, np.ndarray]:
    """(M, r, D) per-row utilisations -> their max over rows and (if `rows`) which row."""
    best = values.max(axis=1)
    return best, values.argmax(axis=1) if rows else np.full(best.shape, -1)


def _whole(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return values, np.full(values.shape, -1)


@dataclass(frozen=True)
class WorstCase(Semantics):
    """The exact worst case over the box |dq_j| <= t_j (``"worst-case"``, the default).

    With A an envelope's rows divided by their limits: per-component envelopes (prism,
    pyramid, triangle) ``max_i sum_j |A_ij| t_j``; Euclidean ones (sphere, cone)
    ``max_s ||A diag(s) t||`` over the sign vectors s (a convex function peaks at a vertex).

    >>> import numpy as np
    >>> from toldesign import prism, sphere
    >>> A = np.array([[[1.0, -1.0], [0.0, 0.0], [0.0, 0.0]]])  # (M, r, N): e_x = dq1 - dq2
    >>> round(float(prism(1.0).utilisation(A, [1.0, 1.0], WorstCase())[0][0]), 6)  # |1| + |-1|
    2.0
    >>> B = np.array([[[1.0, 1.0], [1.0, -1.0], [0.0, 0.0]]])
    >>> round(float(sphere(1.0).utilisation(B, [1.0, 1.0], WorstCase())[0][0]), 6)  # ||(2, 0)||
    2.0
    """

    name: ClassVar[str] = "worst-case"

    def utilisations(self, envelope, A, T, rows=True):
        if not envelope.euclidean:
            return _per_row(np.abs(A) @ T.T, rows)
        return _whole(_vertex_norms(A, T))

    def pieces(self, envelope, A):
        if not envelope.euclidean:
            return np.abs(A)[:, :, None, :]
        signs = sign_vertices(A.shape[2])
        return A[:, None, :, :] * signs[None, :, None, :]

    def linear_pieces(self, envelope):
        return not envelope.euclidean

    def smooth_piece(self, envelope, A, t):
        if not envelope.euclidean:
            k = int(np.argmax(np.abs(A) @ t))
            return [k], np.where(A[[k]] >= 0, 1.0, -1.0)
        signs = sign_vertices(A.shape[1])
        best = signs[int(np.argmax(np.linalg.norm(A @ (signs * t).T, axis=0)))]
        return list(range(A.shape[0])), np.broadcast_to(best, A.shape).copy()


@dataclass(frozen=True)
class Paper(Semantics):
    """Eq. (17)/(26) as printed: every joint error at +t_j at once (``"paper"``; not a bound).

    ``|sum_j A_ij t_j|`` per component, ``||A t||`` for Euclidean envelopes: reproduces the
    paper's tables, but errors of opposite signs cancel.

    >>> import numpy as np
    >>> from toldesign import prism
    >>> A = np.array([[[1.0, -1.0], [0.0, 0.0], [0.0, 0.0]]])  # e_x = dq1 - dq2
    >>> round(float(prism(1.0).utilisation(A, [1.0, 1.0], Paper())[0][0]), 6)  # 1 - 1; worst: 2
    0.0
    """

    name: ClassVar[str] = "paper"

    def utilisations(self, envelope, A, T, rows=True):
        if not envelope.euclidean:
            return _per_row(np.abs(A @ T.T), rows)
        return _whole(np.linalg.norm(A @ T.T, axis=1))

    def pieces(self, envelope, A):
        return A[:, :, None, :] if not envelope.euclidean else A[:, None]

    def smooth_piece(self, envelope, A, t):
        if not envelope.euclidean:
            k = int(np.argmax(np.abs(A @ t)))
            return [k], np.ones((1, A.shape[1]))
        return list(range(A.shape[0])), np.ones(A.shape)


@dataclass(frozen=True)
class AbsBound(WorstCase):
    """Eq. (26)'s conservative bound || |A| t || (``"abs-bound"``).

    For Euclidean envelopes ``|| |A| t ||`` >= the worst case (up to sqrt(r) times it); for
    per-component limits it equals the worst case, ``max_i sum_j |A_ij| t_j``.

    >>> import numpy as np
    >>> from toldesign import sphere
    >>> B = np.array([[[1.0, 1.0], [1.0, -1.0], [0.0, 0.0]]])  # worst case: ||(2, 0)|| = 2
    >>> round(float(sphere(1.0).utilisation(B, [1.0, 1.0], AbsBound())[0][0]), 6)  # 2 sqrt 2
    2.828427
    """

    name: ClassVar[str] = "abs-bound"

    def utilisations(self, envelope, A, T, rows=True):
        if not envelope.euclidean:  # per component it is the worst case
            return super().utilisations(envelope, A, T, rows)
        return _whole(np.linalg.norm(np.abs(A) @ T.T, axis=1))

    def pieces(self, envelope, A):
        return super().pieces(envelope, A) if not envelope.euclidean else np.abs(A)[:, None]

    def smooth_piece(self, envelope, A, t):
        if not envelope.euclidean:
            return super().smooth_piece(envelope, A, t)
        return list(range(A.shape[0])), np.where(A >= 0, 1.0, -1.0)


@dataclass(frozen=True)
class Statistical(Semantics):
    """Random joint errors (``"statistical"``): z_e standard deviations must fit the envelope.

    sigma_j = t_j / z_t (normal) or t_j / sqrt 3 (uniform on [-t_j, t_j]); per component
    ``z_e ||A_i * sigma|| <= 1``, Euclidean ``z_e ||A * sigma||_F <= 1`` (A: rows / limits).

    Parameters
    ----------
    distribution : {"normal", "uniform"}, default "normal"
    z_t : float, default 3
        Normal: t_j = z_t sigma_j (unused for uniform).
    z_e : float, default 3
        Standard deviations of the task-space error that must fit.

    Raises
    ------
    InputError
        Another distribution, a z_t or z_e that is not a positive number.

    Examples
    --------
    >>> import numpy as np
    >>> from toldesign import sphere
    >>> B = np.array([[[1.0, 1.0], [1.0, -1.0], [0.0, 0.0]]])  # ||B||_F = 2
    >>> round(float(sphere(1.0).utilisation(B, [1.0, 1.0], Statistical())[0][0]), 6)  # 3/3 * 2
    2.0
    >>> uniform = Statistical("uniform")  # z_e / sqrt 3 * 2 = 2 sqrt 3
    >>> round(float(sphere(1.0).utilisation(B, [1.0, 1.0], uniform)[0][0]), 6)
    3.464102
    """

    name: ClassVar[str] = "statistical"
    certifiable: ClassVar[bool] = False
    distribution: Literal["normal", "uniform"] = "normal"
    z_t: float = 3.0  # normal: t_j = z_t sigma_j
    z_e: float = 3.0  # the task-space requirement is z_e standard deviations

    def __post_init__(self):
        if self.distribution not in ("normal", "uniform"):
            raise InputError("distribution", f"use 'normal' or 'uniform', not "
                                              f"{self.distribution!r}")
        for key in ("z_t", "z_e"):
            value = getattr(self, key)
            if (isinstance(value, bool) or not isinstance(value, int | float)
                    or not np.isfinite(value) or value <= 0):
                raise InputError(key, f"must be a positive number, got {value!r}")

    @property
    def factor(self) -> float:
        """z_e sigma_j / t_j: the statistical gauge is factor * ||A_i * t||."""
        sigma_per_t = 1 / self.z_t if self.distribution == "normal" else 1 / np.sqrt(3)
        return self.z_e * sigma_per_t

    def utilisations(self, envelope, A, T, rows=True):
        variances = (A**2) @ (T**2).T  # (M, r, D): squared standard deviations / t-scale
        if envelope.euclidean:
            return _whole(self.factor * np.sqrt(variances.sum(axis=1)))
        return _per_row(self.factor * np.sqrt(variances), rows)

    def pieces(self, envelope, A):
        diagonal = self.factor * A[..., None] * np.eye(A.shape[2])  # (M, r, N, N)
        if envelope.euclidean:
            return diagonal.reshape(A.shape[0], 1, -1, A.shape[2])
        return diagonal

    def to_dict(self) -> dict:
        return {"name": self.name, "distribution": self.distribution, "z_t": self.z_t,
                "z_e": self.z_e}

    def __str__(self) -> str:
        return (f"statistical ({self.distribution}, z_t = {self.z_t:g}, z_e = {self.z_e:g})"
                if self.distribution == "normal" else
                f"statistical (uniform, z_e = {self.z_e:g})")


_BY_NAME = {"worst-case": WorstCase, "paper": Paper, "abs-bound": AbsBound}


def as_semantics(value: "Semantics | str", statistical: Statistical | None = None) -> Semantics:
    """A semantics object from itself or its name.

    Names: "worst-case", "paper", "abs-bound", "statistical"; "statistical" takes
    `statistical`'s parameters (default: normal, z_t = z_e = 3). Anything else raises
    `InputError` naming "semantics".

    >>> as_semantics("paper")
    Paper()
    >>> as_semantics("statistical", Statistical("uniform", z_e=2.0))
    Statistical(distribution='uniform', z_t=3.0, z_e=2.0)
    """
    if isinstance(value, Semantics):
        return value
    if value == "statistical":
        return statistical or Statistical()
    if value in _BY_NAME:
        return _BY_NAME[value]()
    raise InputError("semantics", f"unknown semantics {value!r}; use one of "
                                  f"{', '.join(SEMANTICS)}")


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


def _vertex_norms(A: np.ndarray, T: np.ndarray) -> np.ndarray:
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
