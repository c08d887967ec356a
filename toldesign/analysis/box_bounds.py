"""Rigorous upper bounds on an envelope's nonlinear utilisation over boxes of configurations.

For a box B of configurations and the joint-error box |dq| <= t, an envelope's error is a
vector function v(q, dq) with v(q, 0) = 0 (`Piece`: the tool point's displacement, the
axial vector of R(q)^T R(q + dq), or a tool axis's tilt). Its Taylor expansion in dq with
the Lagrange remainder,

    v_i(q, dq) = A_i(q) dq + 1/2 dq^T V_i(q, xi) dq,   xi on the segment 0..dq,

splits it into a part linear in dq and a second-order part, O(t^2), bounded apart:

- A(q) over B exactly, as polynomials of each joint's (cos d - 1, sin d) about the box's
  centre (`box_polynomials`). sum_j |A_ij(q)| t_j (a per-component row's worst case over
  the error box) and ||A(q) (s t)|| (a Euclidean piece's, at sign vertex s: a convex
  function of dq peaks at a vertex) are convex in each joint's pair, so their largest over
  the box is at a vertex of the polygons enclosing the pairs' arcs: no wrapping, tight to
  second order in the box's size. Over MAX_SIGNED joints the sign vertices give way to the
  abs-bound ||(sum_j |A_ij| t_j)_i||, sound and looser.
- G = dv/ddq and V = d2v/ddq2 over B x [-t, t], enclosed by the chain's natural interval
  extension (`interval_chain`) over B' = B + [-t, t]. Where G_ij keeps one sign over the
  whole box (j "decided"), v_i is monotone in dq_j and its largest |v_i| is at
  dq_j = s_j t_j, s_j = sign(G_ij), or minus that, for every q of B: with x = s t on the
  decided joints, the second-order part is at most
  1/2 |x^T V_i x| + 1/2 sum_{(j,k) not both decided} |V_ijk| t_j t_k, which keeps its sign
  (a Euclidean piece takes 1/2 ||(sum_jk |V_ijk| t_j t_k)_i||).

(|.| of an interval: its largest magnitude.)

Orientation. With Theta = the sum of the revolute tolerances, R(q)^T R(q + dq) turns by at
most Theta (each joint's error turns it by at most t_j, and the angle between rotations is
a metric invariant under rotating both), so every entry of dR = R(q)^T R(q + dq) lies
within delta = Theta + Theta^2 / 2 of the identity's. Below pi/2 (refused otherwise) the
rotation vector of dR is (theta / sin theta) w, w its axial vector of length sin theta, and
a tilt is asin(s) for s the sine of the tilt: both at most Theta / sin(Theta) times |w| or s
(theta / sin theta grows with theta). Orientation pieces bound w and s and carry that
factor; their G and V take dR as within delta of the identity.

Rotations are taken as exact rotations about their unit axes; a URDF axis normalised in
floating point is unit within a few ulps, which moves each formula by less than 1e-14
relative: every bound is raised by MODEL_MARGIN.
"""

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..errors import InputError
from ..kinematics import parallel
from ..kinematics.robot import Robot
from ..model.envelopes import AXIS_INDEX, PERPENDICULAR, Envelope
from . import box_polynomials
from . import intervals as iv
from .box_polynomials import Polynomial, Vertices, chain_polynomials
from .interval_chain import Chain, cross, stack
from .intervals import Iv, mag, point, up

__all__ = ["MAX_SIGNED", "MODEL_MARGIN", "Chain", "Piece", "PieceBounds", "orientation_limit",
           "pieces"]

MAX_SIGNED = 12  # joints whose 2**(n-1) sign vertices a Euclidean bound enumerates
MODEL_MARGIN = 1e-12  # relative: rotations taken exact about unit axes (module docstring)
BOXES = 64  # boxes bounded at once (the vertex arrays: boxes x rows x joints x vertices)
SIGN_CHUNK = 8  # sign vectors of a Euclidean piece evaluated at once
EPS = iv.EPS


@dataclass(frozen=True)
class Piece:
    """One part of an envelope's error: rows of a 3-vector quantity, each limited on its own
    (`limits` one per row) or together (`euclidean`: one limit for their norm).

    quantity "position": the tool point's displacement p(q + dq) - p(q), in `frame`
    (tool: R(q)^T of it); "rotation": the axial vector w of R(q)^T R(q + dq), tool frame;
    "tilt": the two components of R(q)^T R(q + dq) e_axis off the tool axis `axis` (their
    norm is the sine of the tilt), ordered as the cone's rows (for z: about x, then y)."""

    quantity: Literal["position", "rotation", "tilt"]
    frame: Literal["base", "tool"]
    rows: tuple[int, ...]
    limits: tuple[float, ...]
    euclidean: bool
    axis: int | None = None

    @property
    def orientation(self) -> bool:
        return self.quantity != "position"

    def to_dict(self) -> dict:
        return {"quantity": self.quantity, "frame": self.frame, "rows": list(self.rows),
                "limits": list(self.limits), "euclidean": self.euclidean, "axis": self.axis}


def pieces(envelope: Envelope, pivot: int | None = None) -> list[Piece]:
    """The pieces whose largest utilisation is the envelope's, as `validate` measures it:
    position rows 0-2 of a prism (each) or sphere (their norm), rotation-vector rows of a
    pyramid or triangle (each), a cone's tilt (the norm of the two off-axis components).
    With `pivot`, a base axis a base rotation turns a prism about (`analysis.reductions`):
    the norm of the two rows across it and the row along it."""
    rows = tuple(envelope.rows)
    if pivot is not None:
        across = ((pivot + 1) % 3, (pivot + 2) % 3)
        return [Piece("position", "base", across, (envelope.limits[across[0]],), True),
                Piece("position", "base", (pivot,), (envelope.limits[pivot],), False)]
    if rows[0] < 3:
        return [Piece("position", envelope.frame, rows, tuple(envelope.limits),
                      envelope.euclidean)]
    if envelope.kind == "cone":
        axis = next(a for a, r in PERPENDICULAR.items() if tuple(3 + i for i in r) == rows)
        return [Piece("tilt", "tool", (0, 1), tuple(envelope.limits), True, AXIS_INDEX[axis])]
    return [Piece("rotation", "tool", tuple(r - 3 for r in rows), tuple(envelope.limits),
                  False)]


def orientation_limit(t: np.ndarray, robot: Robot) -> tuple[float, float, float]:
    """(Theta, delta, factor): the largest turn of R(q)^T R(q + dq) (the revolute
    tolerances' sum), every entry's largest distance from the identity's, and
    Theta / sin(Theta), each rounded up. Raises `InputError` at Theta >= pi / 2."""
    revolute = np.array([j.type == "revolute" for j in robot.joints])
    theta = float(up(np.sum(t[revolute]) * (1 + 4 * robot.dof * EPS)))
    if not theta < np.pi / 2:
        raise InputError("tolerances", f"the revolute tolerances add up to {theta:.4g} rad, "
                                       "a turn of pi/2 or more: the proof's orientation form "
                                       "holds below pi/2")
    delta = float(up(theta + up(theta * theta) / 2))
    if theta < 1e-4:  # theta / sin(theta) = 1 + theta^2 / 6 + 7 theta^4 / 360 + ...
        factor = float(up(1.0 + theta * theta / 5))
    else:
        factor = float(up(theta / iv.down(np.sin(theta)) * (1 + 16 * EPS)))
    return theta, delta, factor


@dataclass(frozen=True)
class PieceBounds:
    """Upper bounds of one piece's utilisation over boxes, and per box how much of the bound
    each joint's variation makes (what splitting that joint could save)."""

    bound: np.ndarray  # (n,)
    sensitivity: np.ndarray  # (n, N)
    natural: np.ndarray  # (n,) the bound the natural interval extension alone gives


def second_order(chain: Chain, piece: Piece, wide, delta: float) -> tuple[Iv, Iv]:
    """G = dv/ddq (n, r, N) and V = d2v/ddq2 (n, r, N, N) over B x [-t, t], component
    first, from the chain's (omega, J) over B' = B + [-t, t] in the piece's frame."""
    w1, J1 = wide
    rows = list(piece.rows)
    if piece.quantity == "position":
        H = chain.hessian(w1, J1)
        G, V = (J1, H) if piece.frame == "base" else (_turned(J1, delta), _turned(H, delta))
        return _rows(G, rows), _rows_pair(V, rows)
    both = (chain.revolute[chain.first] & chain.revolute[chain.second])[None, :, :, None]
    bar = _turned(w1, delta)  # R(q)^T omega_k(q + dq)
    if piece.quantity == "rotation":
        norm = _l1(bar)
        G = _turned(bar, delta)
        V = _turned(cross(w1[:, chain.first], w1[:, chain.second]), delta) * 0.5
        V = V.inflate(up(2 * delta * up(norm[:, chain.first] * norm[:, chain.second]))[..., None])
    else:
        e = np.zeros(3)
        e[piece.axis] = 1.0
        c = point(e).inflate(delta)  # dR e_axis
        G = cross(bar, c[None, None, :])
        V = cross(bar[:, chain.first], cross(bar[:, chain.second], c[None, None, None, :]))
    V = Iv(np.where(both, V.lo, 0.0), np.where(both, V.hi, 0.0))
    if piece.quantity == "tilt":
        G, V = _tilt_rows(G, piece.axis), _tilt_rows(V, piece.axis)
    return _rows(G, rows), _rows_pair(V, rows)


def linear_part(piece: Piece, polynomials) -> Polynomial:
    """A (n, r, N, *sizes): the piece's rows of dv/ddq at dq = 0, as polynomials over the
    boxes (`box_polynomials`), from the chain's (omega, J) polynomials in its frame."""
    omega, J = polynomials
    if piece.quantity == "position":
        x = J
    elif piece.quantity == "rotation":
        x = omega
    else:  # omega x e_axis, then the signed off-axis pair
        # (-(omega x e)_q, (omega x e)_p) = (omega_p, omega_q), (axis, p, q) cyclic: for z,
        # (omega_x, omega_y)
        p, q = PERPENDICULAR["xyz"[piece.axis]]
        x = Polynomial(np.stack([omega.mid[:, :, p], omega.mid[:, :, q]], axis=2),
                       np.stack([omega.size[:, :, p], omega.size[:, :, q]], axis=2),
                       omega.m, omega.depth)
    rows = list(piece.rows)
    return Polynomial(np.swapaxes(x.mid[:, :, rows], 1, 2), np.swapaxes(x.size[:, :, rows], 1, 2),
                      x.m, x.depth)


def _tilt_rows(x: Iv, axis: int, at: int = -1) -> Iv:
    """The tilt's two components (-x_q, x_p) of a vector x along axis `at`, (p, q) the
    cone's perpendicular axes."""
    p, q = PERPENDICULAR["xyz"[axis]]
    lead = (slice(None),) * (at % x.lo.ndim)
    return stack([-x[lead + (q,)], x[lead + (p,)]], axis=at)


def bound_piece(piece: Piece, A: Polynomial, vertices: Vertices, G: Iv, V: Iv,
                t: np.ndarray, factor: float, active: np.ndarray) -> PieceBounds:
    """The piece's utilisation bounds over each box (module docstring): `A` the linear
    part's polynomials, `vertices` the boxes' polygons, `factor` Theta / sin Theta for
    orientation pieces (else 1), `active` (N,) the joints whose columns a Euclidean bound
    enumerates signs of. Each row's bound is the lesser of the vertices' and the natural
    one (which takes the linear part from G alone: sound, cheaper to check, looser)."""
    if piece.euclidean:
        exact, natural, sensitivity = _euclidean(A, vertices, G, V, t, active)
        limits = np.full(1, piece.limits[0])
        exact, natural, sensitivity = exact[:, None], natural[:, None], sensitivity[:, None]
    else:
        exact, natural, sensitivity = _per_component(A, vertices, G, V, t)
        limits = np.asarray(piece.limits)
    scale = float(up(factor * (1 + MODEL_MARGIN)))
    exact, natural = (_utilisation(x, scale, limits) for x in (exact, natural))
    best = np.minimum(exact, natural)
    worst = np.argmax(best, axis=1)
    rows = np.arange(len(worst))
    return PieceBounds(best[rows, worst], sensitivity[rows, worst] * scale / limits[worst][:, None],
                       natural.max(axis=1))


def _utilisation(value: np.ndarray, scale: float, limits: np.ndarray) -> np.ndarray:
    """Errors (n, r) as utilisations, rounded up; NaN (0 * inf) read as unbounded."""
    out = up(up(value * scale) / limits)
    return np.where(np.isnan(out), np.inf, out)


def _second_order(x: np.ndarray, decided: np.ndarray, V: Iv, t: np.ndarray) -> np.ndarray:
    """1/2 |x^T V_i x| + 1/2 sum_{(j,k) not both decided} |V_ijk| t_j t_k, (n, r)."""
    quadratic = mag((V * (x[..., :, None] * x[..., None, :])).sum(axis=-1).sum(axis=-1))
    both = decided[..., :, None] & decided[..., None, :]
    rest = _upper_sum(_upper_sum(up(mag(V) * np.where(both, 0.0, np.outer(t, t))), -1), -1)
    return _upper_sum(np.stack([up(quadratic / 2), up(rest / 2)]), 0)


def _per_component(A: Polynomial, vertices: Vertices, G: Iv, V: Iv, t: np.ndarray):
    """Bounds of |v_i| (n, r) at the vertices and naturally, and the parts of the linear
    bound each joint's variation makes (n, r, N).

    Where G_ij keeps its sign over the box, so does A_ij on it (G holds A at dq = 0):
    there sum_j |A_ij| t_j = sum_j s_j t_j A_ij, affine in each joint's (u, v), and the
    undecided columns' |A_ij| t_j convex: the sum's largest over the box is at a vertex."""
    decided = (t > 0) & ((G.lo > 0) | (G.hi < 0))
    x = np.where(decided, np.where(G.lo > 0, 1.0, -1.0) * t, 0.0)  # (n, r, N), exact
    n, r, N = x.shape
    mid, radius = vertices.values(A)  # (n, r, N, V)
    signed = (mid * x[..., None]).sum(axis=2)  # float: its rounding below
    size = (np.abs(mid) * t[None, None, :, None]).sum(axis=2)
    loose = np.where(decided, 0.0, t)[..., None]
    linear = up(signed + up(size * (2 * N * iv.EPS))
                + _upper_sum(up(radius * t[None, None, :, None]), axis=2)
                + _upper_sum(up(np.abs(mid) * loose), axis=2)).max(axis=-1)  # (n, r)
    natural = _upper_sum(up(mag(G) * t), axis=-1)  # G holds A over the box
    second = _second_order(x, decided, V, t)
    shares = _upper_sum(up(vertices.shares(A) * t[None, None, :, None]), axis=2)
    return up(linear + second), up(natural + second), shares


def _euclidean(A: Polynomial, vertices: Vertices, G: Iv, V: Iv, t: np.ndarray,
               active: np.ndarray):
    """Bounds of ||v|| (n,) at the vertices and naturally, and the parts each joint's
    variation makes (n, N).

    For each sign vector s, ||A(q) (s t)|| is convex in each joint's (u, v): its largest at
    a product vertex, where every column's value is known within its radius; so the bound
    is the largest over the vertices and the sign vectors of the norm of
    |sum_j s_j t_j mid_j| + sum_j t_j radius_j (the float sum's own rounding added). The
    natural bound takes the norm of sum_j s_j t_j G_j instead."""
    n, r, N = A.mid.shape[:3]
    on = active & (t > 0)
    off = ~active & (t > 0)
    mid, radius = vertices.values(A)  # (n, r, N, V)
    spread = _upper_sum(up(radius * t[None, None, :, None]), axis=2)  # (n, r, V)
    if np.count_nonzero(on) <= MAX_SIGNED:
        signs = _sign_vectors(np.count_nonzero(on))
        X = np.zeros((len(signs), N))
        X[:, on] = signs * t[on]  # (S, N), exact
        linear, natural = np.zeros(n), np.zeros(n)
        for chunk in range(0, len(X), SIGN_CHUNK):
            part = X[chunk:chunk + SIGN_CHUNK]  # (s, N)
            combined = np.einsum("nrjv,sj->nrsv", mid, part)
            size = np.einsum("nrjv,sj->nrsv", np.abs(mid), np.abs(part))
            bound = up(np.abs(combined) + up(size * (4 * N * iv.EPS)) + spread[:, :, None, :])
            norms = iv.sqrt_up(_upper_sum(up(bound * bound), axis=1))  # (n, s, V)
            linear = np.maximum(linear, norms.max(axis=(1, 2)))
            moved = mag((G[:, :, :, None] * part.T).sum(axis=2))  # (n, r, s)
            natural = np.maximum(natural, iv.sqrt_up(_upper_sum(up(moved * moved), axis=1))
                                 .max(axis=1))
    else:  # every column at its largest: the abs-bound, still at the vertices
        column = up(np.abs(mid) + radius)
        row = _upper_sum(up(column * np.where(on, t, 0.0)[None, None, :, None]), axis=2)
        linear = iv.sqrt_up(_upper_sum(up(row * row), axis=1)).max(axis=-1)
        row = _upper_sum(up(mag(G) * np.where(on, t, 0.0)), axis=-1)
        natural = iv.sqrt_up(_upper_sum(up(row * row), axis=1))
    rest = _upper_sum(up(mag(G) * np.where(off, t, 0.0)), axis=-1)  # (n, r)
    second = _upper_sum(_upper_sum(up(mag(V) * np.outer(t, t)), -1), -1)  # (n, r)
    tail = up(iv.sqrt_up(_upper_sum(up(rest * rest), -1))
              + iv.sqrt_up(_upper_sum(up(second * second), -1)) / 2)
    shares = _upper_sum(up(vertices.shares(A) * np.where(on, t, 0.0)[None, None, :, None]),
                        axis=(1, 2))
    return up(linear + tail), up(natural + tail), shares


def _sign_vectors(count: int) -> np.ndarray:
    """The 2**(count-1) sign vectors with first entry +1 (s and -s give the same norm)."""
    if count == 0:
        return np.ones((1, 0))
    bits = np.arange(2 ** (count - 1))[:, None] >> np.arange(count - 1, -1, -1)
    return 1.0 - 2.0 * (bits & 1)


def _upper_sum(x: np.ndarray, axis) -> np.ndarray:
    """An upper bound of the exact sum of nonnegative floats (see `intervals`)."""
    m = np.prod([x.shape[a] for a in np.atleast_1d(axis)]) if x.ndim else 1
    return up(x.sum(axis=axis) * (1 + (m + 1) * 2 * EPS))


def _turned(v: Iv, delta: float) -> Iv:
    """dR v for every rotation dR within delta of the identity entrywise: v inflated by
    delta times its 1-norm (over the last axis)."""
    return v.inflate(up(delta * _l1(v))[..., None])


def _l1(v: Iv) -> np.ndarray:
    return _upper_sum(mag(v), axis=-1)


def _rows(x: Iv, rows: list[int]) -> Iv:
    """(n, N, 3) -> (n, r, N): the piece's rows, component first."""
    return Iv(np.swapaxes(x.lo[..., rows], 1, 2), np.swapaxes(x.hi[..., rows], 1, 2))


def _rows_pair(x: Iv, rows: list[int]) -> Iv:
    """(n, N, N, 3) -> (n, r, N, N)."""
    return Iv(np.moveaxis(x.lo[..., rows], -1, 1), np.moveaxis(x.hi[..., rows], -1, 1))


class EnvelopeBound:
    """Upper bounds of one envelope's utilisation over boxes of configurations, for joint
    tolerances t: its pieces' largest (`bound`)."""

    def __init__(self, chain: Chain, envelope_pieces: list[Piece], t: np.ndarray):
        self.chain, self.pieces = chain, envelope_pieces
        self.t = np.asarray(t, dtype=float)
        self.theta, self.delta, self.factor = orientation_limit(self.t, chain.robot)
        self.frames = {p.frame for p in envelope_pieces}
        self.active = [np.ones(chain.dof, dtype=bool) for _ in envelope_pieces]

    def set_active(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """Which joints' sign vertices each Euclidean piece enumerates: those whose column
        is not negligible over the box [lo, hi] (the others are bounded apart)."""
        over = self.chain.evaluate(Iv(lo[None], hi[None]).inflate(self.t), self.frames)
        for k, piece in enumerate(self.pieces):
            if piece.euclidean:
                G = second_order(self.chain, piece, over[piece.frame], self.delta)[0]
                size = np.max(mag(G)[0], axis=0) * self.t
                self.active[k] = size > 1e-9 * max(float(size.max()), 1e-300)

    def bound(self, lo: np.ndarray, hi: np.ndarray) -> PieceBounds:
        """The bound over each box [lo, hi] (n, N), and the worst piece's sensitivity: in
        chunks of BOXES boxes (the vertices' arrays stay small), spread over the cores
        (`kinematics.parallel`: numpy releases the GIL)."""
        n = len(lo)
        bound, natural = np.empty(n), np.empty(n)
        sensitivity = np.empty((n, self.chain.dof))
        # boxes with the same polygons together (a triangle where a joint's half-width
        # allows one), so that chunks are alike and each box gets its own polygons
        pattern = (hi - lo) <= 2 * box_polynomials.TRIANGLE
        order = np.lexsort(pattern.T[::-1]) if n else np.arange(0)

        def work(start: int, stop: int) -> None:
            for a in range(start, stop, BOXES):
                b = min(a + BOXES, stop)
                chunk = order[a:b]
                found = self._bound(lo[chunk], hi[chunk])
                bound[chunk], sensitivity[chunk] = found.bound, found.sensitivity
                natural[chunk] = found.natural

        parallel.split(n, work, grain=BOXES)
        return PieceBounds(bound, sensitivity, natural)

    def _bound(self, lo: np.ndarray, hi: np.ndarray) -> PieceBounds:
        centre = 0.5 * (lo + hi)
        h = up(np.maximum(centre - lo, hi - centre))
        varying = [j for j in range(self.chain.dof) if np.any(hi[:, j] > lo[:, j])]
        polynomials, grown = chain_polynomials(self.chain, centre, h, varying, self.frames)
        vertices = Vertices(grown, self.chain.revolute[varying])
        over = self.chain.evaluate(Iv(lo, hi).inflate(self.t), self.frames)
        best = None
        for k, piece in enumerate(self.pieces):
            factor = self.factor if piece.orientation else 1.0
            G, V = second_order(self.chain, piece, over[piece.frame], self.delta)
            A = linear_part(piece, polynomials[piece.frame])
            found = bound_piece(piece, A, vertices, G, V, self.t, factor, self.active[k])
            shares = np.zeros((len(lo), self.chain.dof))
            shares[:, varying] = found.sensitivity
            found = PieceBounds(found.bound, shares, found.natural)
            if best is None:
                best = found
            else:
                worse = found.bound > best.bound
                best = PieceBounds(np.where(worse, found.bound, best.bound),
                                   np.where(worse[:, None], found.sensitivity,
                                            best.sensitivity),
                                   np.maximum(found.natural, best.natural))
        return best
