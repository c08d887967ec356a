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
  a vertex): enumerated up to ENUMERATED contributors, beyond that (up to
  MAX_SEARCH_JOINTS) found by an exact branch and bound over the signs (`worst_vertex`).
  Its pieces, the sign vertices the convex programs and exact domains take as constraints,
  exist up to MAX_VERTEX_JOINTS contributors only.
- `Paper` (``paper``): eq. (17)/(26) as printed, every joint error at +t_j: `|A t|` per
  component, `||A t||` for Euclidean limits. Reproduces the paper's tables; not a bound.
- `AbsBound` (``abs-bound``): eq. (26)'s conservative `|| |A| t ||` for Euclidean limits
  (for per-component limits it equals the worst case).
- `Statistical` (``statistical``): joint errors random, normal with sigma_j = t_j / z_t or
  uniform on [-t_j, t_j] (sigma_j = t_j / sqrt 3); a component's error then has standard
  deviation ||A_i * sigma||, and z_e of them must fit: `z_e ||A_i * sigma|| <= 1`; for a
  Euclidean limit, `z_e sqrt(E ||e||^2) = z_e ||A * sigma||_F <= 1`.
"""

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np

from ..errors import InputError
from .names import SEMANTICS

if TYPE_CHECKING:
    from .envelopes import Envelope

__all__ = ["MAX_SEARCH_JOINTS", "MAX_VERTEX_JOINTS", "SEMANTICS", "Z_RANGE", "AbsBound", "Paper",
           "Semantics", "Statistical", "WorstCase", "as_semantics", "sign_vertices",
           "worst_vertex", "z_out_of_range"]

MAX_VERTEX_JOINTS = 16  # 2**15 sign vertices per configuration is the most we enumerate
# utilisations enumerate up to this many joints, beyond it the branch and bound is faster
# (scripts/bench.py vertices: equal at 13, 2x-40x faster at 16, 256 configurations at once)
ENUMERATED = 13
MAX_SEARCH_JOINTS = 64  # the branch and bound's sign vectors are 64-bit integers (the robot cap)
# nodes the branch and bound may expand per configuration (~0.5 s of one core): columns
# evenly spread over a plane (the hardest family found) need 8e4 at n = 48 and 4.3e5 at
# n = 56 (refused), random ones 2.5e3 at n = 56
NODES_PER_PROBLEM = 200_000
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

    def worst_signs(self, envelope: "Envelope", A: np.ndarray, t: np.ndarray) -> np.ndarray:
        """`smooth_piece`'s signs at every configuration at once: A (M, k, N) the rows of the
        piece (a per-component envelope's limiting row alone, k = 1), the signs (M, k, N) or
        broadcastable to it. A semantics whose error is a standard deviation has none."""
        raise NotImplementedError(f"the {self.name} semantics measures no signed error")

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
        if A.shape[2] > MAX_VERTEX_JOINTS:
            raise InputError("envelopes", f"{envelope.label}: its worst case over "
                             f"{A.shape[2]} contributors is 2**{A.shape[2] - 1} sign vertices; "
                             f"the programs (solve, domain) take every sign vertex as a "
                             f"constraint, for at most {MAX_VERTEX_JOINTS} contributors per "
                             f"Euclidean envelope (analyze and validate go up to "
                             f"{MAX_SEARCH_JOINTS}); give fewer contributors a tolerance, or "
                             f"bound this error with a per-component envelope (prism)")
        signs = sign_vertices(A.shape[2])
        return A[:, None, :, :] * signs[None, :, None, :]

    def linear_pieces(self, envelope):
        return not envelope.euclidean

    def smooth_piece(self, envelope, A, t):
        if not envelope.euclidean:
            k = int(np.argmax(np.abs(A) @ t))
            return [k], np.where(A[[k]] >= 0, 1.0, -1.0)
        best = worst_vertex(A[None], t)[1][0]
        return list(range(A.shape[0])), np.broadcast_to(best, A.shape).copy()

    def worst_signs(self, envelope, A, t):
        if not envelope.euclidean:
            return np.where(A >= 0, 1.0, -1.0)
        return worst_vertex(A, t)[1][:, None, :]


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

    def worst_signs(self, envelope, A, t):
        return np.ones(1)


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

    def worst_signs(self, envelope, A, t):
        return np.where(A >= 0, 1.0, -1.0)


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
            if not Z_RANGE[0] <= value <= Z_RANGE[1]:
                raise InputError(key, z_out_of_range(value))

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


# z_t and z_e, in standard deviations: beyond these no design means them (0.01 sigma covers
# 0.8 % of normal errors; past 38 the normal tail is below the smallest double), and the
# programs solve throughout (rays, min-cost, max-volume checked at both ends)
Z_RANGE = (0.01, 100.0)


def z_out_of_range(value: float) -> str:
    return (f"{value:g} standard deviations is no design's: give between {Z_RANGE[0]:g} and "
            f"{Z_RANGE[1]:g} (0.01 covers 0.8 % of normal errors; beyond 38 the normal tail "
            "is below the smallest double)")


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
    # row i: entry k > 0 is -1 where bit count-1-k of i is set (itertools.product's order)
    bits = np.arange(2 ** (count - 1))[:, None] >> np.arange(count - 1, -1, -1)
    return 1.0 - 2.0 * (bits & 1)


def worst_vertex(A: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """max_s ||A diag(s) t|| at each configuration, and a sign vector s that attains it.

    A: (M, r, N) rows, t: (N,) >= 0. Returns the norms (M,) and the signs (M, N), +1 for
    the joints that add nothing (t_j = 0 or a zero column). Up to ENUMERATED joints that
    do, every sign vertex is tried; beyond, up to MAX_SEARCH_JOINTS, the branch and
    bound `_branch_and_bound` finds the same maximum exactly (to rounding).
    """
    A, t = np.asarray(A, dtype=float), np.asarray(t, dtype=float)
    active = _active(A, t[None])
    signs = np.ones((A.shape[0], A.shape[2]))
    if len(active) <= ENUMERATED:
        vertices = sign_vertices(len(active))
        W = (vertices * t[active]).T  # (n, K)
        step = max(1, CHUNK * 16 // len(vertices))
        norms = []
        for start in range(0, A.shape[0], step):
            E = A[start:start + step][:, :, active] @ W  # (m, r, K)
            values = np.sqrt(np.einsum("mrk,mrk->mk", E, E))
            best = values.argmax(axis=1)
            norms.append(values[np.arange(len(values)), best])
            signs[start:start + step, active] = vertices[best]
        return (np.concatenate(norms) if norms else np.zeros(0)), signs
    norms, found = _searched(A[:, :, active], t[None, active])
    signs[:, active] = found[:, 0]
    return norms[:, 0], signs


def _active(A: np.ndarray, T: np.ndarray) -> np.ndarray:
    """The joints that add to some error: a tolerance in T (D, N) and a column of A that is
    not zero somewhere. Refuses more than MAX_SEARCH_JOINTS of them."""
    active = np.flatnonzero(np.any(T > 0, axis=0) & np.any(A != 0, axis=(0, 1)))
    if len(active) > MAX_SEARCH_JOINTS:
        raise InputError("envelopes", f"exact worst case over {len(active)} joints: at most "
                                      f"{MAX_SEARCH_JOINTS} are supported")
    return active


def _vertex_norms(A: np.ndarray, T: np.ndarray) -> np.ndarray:
    """max over sign vertices s of ||A diag(s) t|| for each t in T: (M, D).

    Every vertex of the joints that add something up to ENUMERATED of them, all of T at
    once; beyond, the branch and bound per configuration and tolerance vector."""
    active = _active(A, T)
    if len(active) > ENUMERATED:
        return _searched(A[:, :, active], T[:, active])[0]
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


# --- the exact worst sign vector beyond enumeration ---------------------------------------
#
# With columns c_j = A[:, j] t_j, the worst case is max over s in {-1, 1}^n of ||sum_j s_j c_j||
# (s and -s alike: s_0 = +1). Branch and bound over the signs, the columns in decreasing
# norm: a node fixes s_0..s_{d-1}, with partial sum p; whatever the other signs, the sum's
# square is ||p||^2 + 2 sum_{j>=d} s_j p.c_j + ||sum_{j>=d} s_j c_j||^2, at most
#     bound = ||p||^2 + 2 sum_{j>=d} |p.c_j| + W_d^2,   W_d = max_s ||sum_{j>=d} s_j c_j||,
# and a node whose bound is not above the best sum found (the incumbent) holds nothing
# better. W_d is the same problem on the columns d.., so the W_d are solved first, from the
# last column back (each search using the ones after it; W_0 is the answer): with exact
# W_d the bound is tight for a partial sum that the rest can follow, and prunes far more
# than the sum of the norms would. Each node's completion s_j = sign(p.c_j) is a sign
# vector too, and keeps the incumbent close; the first incumbent of the search for W_d is
# the maximiser of W_{d+1} with c_d added on its side, and for W_0 also the better of that
# and a greedy ascent from the top singular vector. Nodes are expanded a block at a time
# (numpy over every configuration of a batch), depth first.

SEARCH_BATCH = 1024  # problems (configurations x tolerance vectors) searched together
BLOCK = 4096  # nodes expanded at once: bounded memory, ~BLOCK n r doubles per step


def _searched(A: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`_branch_and_bound` for every configuration of A (M, r, n) and tolerance vector of
    T (D, n), on the columns c_j = A[:, j] t_j: the norms (M, D) and signs (M, D, n), a few
    configurations at a time (SEARCH_BATCH problems)."""
    (M, r, n), D = A.shape, len(T)
    step = max(1, SEARCH_BATCH // max(D, 1))
    norms, signs = np.zeros((M, D)), np.ones((M, D, n))
    for start in range(0, M, step):
        C = A[start:start + step, None] * T[None, :, None, :]  # (m, D, r, n)
        values, found = _branch_and_bound(C.reshape(-1, r, n))
        norms[start:start + step] = values.reshape(-1, D)
        signs[start:start + step] = found.reshape(-1, D, n)
    return norms, signs


def _branch_and_bound(C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """max over sign vectors s of ||C s|| for each of K problems C (K, r, n), and an s that
    attains it (K, n), exactly up to rounding: no node is pruned whose bound exceeds the
    incumbent. Zero columns get +1; a problem with an entry that is not finite gets nan
    (a bound of inf - inf would prune at random)."""
    K, r, n = C.shape
    finite = np.isfinite(C).all(axis=(1, 2))
    C = np.where(finite[:, None, None], C, 0.0)
    norms = np.sqrt(np.einsum("krj,krj->kj", C, C))
    order = np.argsort(-norms, axis=1, kind="stable")  # decreasing norm, zero columns last
    used = int(np.count_nonzero(norms, axis=1).max(initial=0))  # the rest are zero everywhere
    columns = np.take_along_axis(C.transpose(0, 2, 1), order[:, :used, None], axis=1)
    tails = np.zeros((K, used + 1))  # W_d, the exact maximum over the columns d..
    bits = np.zeros(K, dtype=np.uint64)  # bit j set: s_j = -1 (columns in sorted order)
    budget = [NODES_PER_PROBLEM * K]
    for first in range(used - 1, -1, -1):
        bits, best = _seeded(columns, first, bits)
        _search(columns, tails, first, best, bits, budget)
        tails[:, first] = np.sqrt(best)
    signs = np.ones((K, n))
    np.put_along_axis(signs, order[:, :used], _signs(bits, used), axis=1)
    return np.where(finite, tails[:, 0], np.nan), signs


def _seeded(columns: np.ndarray, first: int, bits: np.ndarray):
    """The first incumbent of the search for W_first: the maximiser of W_{first+1} (`bits`)
    with c_first added on its side (s_first = +1, the rest flipped if c_first points away
    from their sum); for W_0 also a greedy ascent, the better of the two. Returns the bits
    and the squared norm."""
    K, used, _ = columns.shape
    signs = _signs(bits, used)
    signs[:, :first + 1] = 0.0  # the bits of W_{first+1} are those of columns first+1..
    rest = np.einsum("kjr,kj->kr", columns, signs)
    c = columns[:, first]
    away = np.einsum("kr,kr->k", rest, c) < 0
    later = np.uint64(((1 << used) - 1) ^ ((1 << (first + 1)) - 1))  # bits first+1 .. used-1
    bits = np.where(away, bits ^ later, bits)
    total = c + np.where(away, -1.0, 1.0)[:, None] * rest
    best = np.einsum("kr,kr->k", total, total)
    if first == 0:
        greedy, value = _greedy(columns)
        better = value > best
        bits[better], best[better] = _bits(greedy[better]), value[better]
    return bits, best


def _greedy(columns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A good sign vector (K, n), s_0 = +1, and its squared norm: s = sign(C^T u) for u the
    top left singular vector of C, then s <- sign(C^T C s) while that raises ||C s||.

    Each step cannot lower it (G = C^T C is positive semidefinite, so for s' = sign(G s),
    s'^T G s' >= 2 s'^T G s - s^T G s and s'^T G s = sum_j |(G s)_j| >= s^T G s); it stops,
    as the value rises strictly over finitely many sign vectors."""
    u = np.linalg.svd(columns.transpose(0, 2, 1), full_matrices=False)[0][:, :, 0]
    signs = np.where(np.einsum("kjr,kr->kj", columns, u) >= 0, 1.0, -1.0)
    total = np.einsum("kjr,kj->kr", columns, signs)
    value = np.einsum("kr,kr->k", total, total)
    rising = np.ones(len(signs), dtype=bool)
    while rising.any():
        step = np.where(np.einsum("kjr,kr->kj", columns, total) >= 0, 1.0, -1.0)
        moved = np.einsum("kjr,kj->kr", columns, step)
        new = np.einsum("kr,kr->k", moved, moved)
        rising = new > value
        signs[rising], total[rising], value[rising] = step[rising], moved[rising], new[rising]
    return signs * signs[:, :1], value


def _search(columns: np.ndarray, tails: np.ndarray, first: int, best: np.ndarray,
            bits: np.ndarray, budget: list[int]) -> None:
    """Raise `best` (K,) to max ||sum_{j>=first} s_j c_j||^2 over s with s_first = +1, with
    `bits` its maximiser, in place: branch and bound from the incumbents given, the
    columns sorted (K, n, r) and tails[:, d] = W_d for d > first. `budget` holds the nodes
    left to expand; an InputError says so when they run out (the search is exponential in
    the worst case: columns spread evenly over a plane prune least)."""
    K, n, _ = columns.shape
    stack = [(first + 1, np.arange(K), columns[:, first].copy(), np.zeros(K, dtype=np.uint64))]
    while stack:
        d, k, p, node_bits = stack.pop()  # s_first..s_{d-1} fixed, p their signed sum
        budget[0] -= len(k)
        if budget[0] < 0:
            raise InputError("envelopes", f"the exact worst case over {n} contributors did "
                             f"not settle within {NODES_PER_PROBLEM:,} branch-and-bound nodes "
                             "per configuration (their Jacobian columns nearly tie in many "
                             "directions): give fewer contributors a tolerance, or bound "
                             "this error with a per-component envelope (prism)")
        rest = columns[k, d:]  # (F, n - d, r)
        dots = np.einsum("fjr,fr->fj", rest, p)
        along = np.where(dots >= 0, 1.0, -1.0)  # the completion s_j = sign(p.c_j)
        done = p + np.einsum("fjr,fj->fr", rest, along)
        value = np.einsum("fr,fr->f", done, done)
        better = value > best[k]
        if better.any():
            _improve(best, bits, k[better], value[better],
                     node_bits[better] | (_bits(along[better]) << np.uint64(d)))
        if d == n:
            continue
        c = rest[:, 0]
        turns = np.einsum("fjr,fr->fj", rest[:, 1:], c)  # c_d . c_j, j > d
        nonzero = np.any(c != 0, axis=1)  # a zero column needs no minus child
        k2 = np.concatenate([k, k[nonzero]])
        p2 = np.concatenate([p + c, (p - c)[nonzero]])
        dots2 = np.concatenate([dots[:, 1:] + turns, (dots[:, 1:] - turns)[nonzero]])
        bits2 = np.concatenate([node_bits, node_bits[nonzero] | np.uint64(1 << d)])
        bound = (np.einsum("fr,fr->f", p2, p2) + 2 * np.abs(dots2).sum(axis=1)
                 + tails[k2, d + 1] ** 2)
        keep = np.flatnonzero(bound > best[k2])
        for lo in range(0, len(keep), BLOCK):
            block = keep[lo:lo + BLOCK]
            stack.append((d + 1, k2[block], p2[block], bits2[block]))


def _improve(best: np.ndarray, bits: np.ndarray, k: np.ndarray, value: np.ndarray,
             new_bits: np.ndarray) -> None:
    """best[k] = value and bits[k] = new_bits where that raises best, the largest value of
    each problem winning (in place; each value is above its problem's best)."""
    top = best.copy()
    np.maximum.at(top, k, value)
    wins = value == top[k]
    best[k[wins]], bits[k[wins]] = value[wins], new_bits[wins]


def _bits(signs: np.ndarray) -> np.ndarray:
    """Sign vectors (F, m) as integers: bit j set where s_j = -1."""
    weights = np.uint64(1) << np.arange(signs.shape[1], dtype=np.uint64)
    return np.where(signs < 0, weights, np.uint64(0)).sum(axis=1, dtype=np.uint64)


def _signs(bits: np.ndarray, n: int) -> np.ndarray:
    """`_bits` undone: (K,) integers -> (K, n) signs."""
    set_ = (bits[:, None] >> np.arange(n, dtype=np.uint64)) & np.uint64(1)
    return 1.0 - 2.0 * set_.astype(float)
