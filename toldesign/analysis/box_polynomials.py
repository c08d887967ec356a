"""A chain's Jacobian over a box of configurations, exactly, as a polynomial of small
variables; and its largest values over the box, from the polynomial's vertices.

Inside a box with centre qc and half-widths h, write q = qc + d. Each revolute joint's
angle enters the chain once, through cos(qc_k + d_k) = cos qc_k (1 + u_k) - sin qc_k v_k and
sin(qc_k + d_k) = sin qc_k (1 + u_k) + cos qc_k v_k, with u_k = cos d_k - 1 and
v_k = sin d_k; each prismatic joint's value through qc_k + w_k, w_k = d_k. A product of
the chain's transforms multiplies factors of different joints only, so every entry of every
frame, lever and Jacobian column is a polynomial of degree at most one in each joint's
(u_k, v_k) together (or w_k): a sum over monomials that take, per joint, 1, u_k or v_k (1 or
w_k). `Polynomial` keeps the coefficients as an array with one axis per varying joint, of
size 3 (2), or 1 where the joint does not enter; products broadcast, sums pad with zeros.
The representation is exact: no remainder. (The tool frame's columns are computed term by
term so that every product is one of different joints: `_tool_columns`.)

Rounding. The coefficients are computed in floating point (`mid`) and, alongside, the same
program on magnitudes (`size`: |x| for every input, + for every -). Every operation is a +,
- or *, each rounded to nearest (relative error at most u = 2**-53), and the trigonometric
inputs are within 8 ulps (16 u) of the exact values: so each coefficient is a sum of products
of inputs each carrying at most K = ROUNDINGS_PER_STEP (depth + 1) factors (1 + delta),
|delta| <= u, depth the operations that led to it (each step rounds at most 3 times, an
input counts 16), and the exact coefficient is within gamma_K = K u / (1 - K u) of |size|
(`Polynomial.radius`; the computed size is itself within gamma_K of its exact value, which
the radius's (1 + 2 gamma_K) covers). An angle
qc_k + offset rounded to a double moves the expansion's centre: the half-width grows by that
rounding (`chain_polynomials` returns the grown half-widths).

Over the box, (u_k, v_k) lies on the arc {(cos d - 1, sin d) : |d| <= h_k}. Up to TRIANGLE
the arc lies in the triangle of its chord and the tangents at its ends, vertices
(cos h - 1, +-sin h) and (u_c, 0), u_c = (1 - cos h) / cos h; beyond, in the trapezoid of the
tangents at 0 and +-h and a line u = u_min below cos h - 1 (the box [u_min, 0] x [-1, 1]
from pi/2). A polynomial of degree one in each joint's pair is affine in that pair for any
values of the others, so its largest value over a product of convex polygons, and the
largest value of any convex function of a vector of them (a norm, a sum of magnitudes), is
at a product of vertices (`Vertices`): 3 or 4 per revolute joint, 2 per prismatic one. The
bound exceeds the box's maximum only by the polygons' excess over the arcs, about
|d f / d u_k| h_k^2 / 2 per joint at most: tight to second order, with no wrapping.
"""

import numpy as np

from . import intervals as iv
from .intervals import Iv, up

__all__ = ["Polynomial", "Vertices", "chain_polynomials"]

EXPAND = 1 + 1e-9  # the vertex polygons' growth about their centre (`_expanded`)
TRIANGLE = 0.15  # up to this half-width the triangle (3 vertices, corner ~h^2/2 beyond the
# arc), beyond the trapezoid (4, ~h^2/8): the triangle costs (3/4)^m of the vertices
ROUNDINGS_PER_STEP = 16  # a bound: an operation's (a product and two additions) 3, cos/sin's 16


class Polynomial:
    """Coefficients (n, *lead, *sizes), one axis per varying joint, of size 1 where the
    joint does not enter (module docstring): `mid` the computed values, `size` the same
    program on magnitudes; `depth` the transforms that went into them (for the rounding)."""

    __slots__ = ("mid", "size", "m", "depth")

    def __init__(self, mid: np.ndarray, size: np.ndarray, m: int, depth: int):
        self.mid, self.size, self.m, self.depth = mid, size, m, depth

    @property
    def lead(self) -> tuple[int, ...]:
        return self.mid.shape[1:self.mid.ndim - self.m]

    @property
    def sizes(self) -> tuple[int, ...]:
        return self.mid.shape[self.mid.ndim - self.m:]

    def __mul__(self, other: "Polynomial") -> "Polynomial":
        """The product of polynomials of different joints (broadcast)."""
        return Polynomial(self.mid * other.mid, self.size * other.size, self.m,
                          max(self.depth, other.depth) + 1)

    def __add__(self, other: "Polynomial") -> "Polynomial":
        sizes = tuple(max(a, b) for a, b in zip(self.sizes, other.sizes, strict=True))
        a, b = self.padded(sizes), other.padded(sizes)
        return Polynomial(a.mid + b.mid, a.size + b.size, self.m, max(a.depth, b.depth) + 1)

    def __neg__(self) -> "Polynomial":
        return Polynomial(-self.mid, self.size, self.m, self.depth)

    def scaled(self, k) -> "Polynomial":
        """Times an exact constant (array broadcast over the leading axes)."""
        return Polynomial(self.mid * k, self.size * np.abs(k), self.m, self.depth + 1)

    def padded(self, sizes: tuple[int, ...]) -> "Polynomial":
        """The same polynomial with zero coefficients on the monomials of joints it does not
        enter, to `sizes`."""
        if self.sizes == sizes:
            return self
        shape = self.mid.shape[:self.mid.ndim - self.m] + sizes
        mid, size = np.zeros(shape), np.zeros(shape)
        where = tuple(slice(0, s) for s in self.mid.shape)
        mid[where], size[where] = self.mid, self.size
        return Polynomial(mid, size, self.m, self.depth)

    def combined(self, weights: np.ndarray) -> "Polynomial":
        """sum_j weights[j, s] p[:, :, j] for every column s: (n, r, N, *) -> (n, r, S, *),
        the weights exact (a product, then a sum of N: depth 1 + N / 16 more)."""
        w = weights.reshape((1, 1) + weights.shape + (1,) * self.m)
        return Polynomial((self.mid[:, :, :, None] * w).sum(axis=2),
                          (self.size[:, :, :, None] * np.abs(w)).sum(axis=2), self.m,
                          self.depth + 2 + len(weights) // ROUNDINGS_PER_STEP)

    def take(self, index) -> "Polynomial":
        """The polynomial's entries `index` of its leading axes (a numpy index)."""
        return Polynomial(self.mid[index], self.size[index], self.m, self.depth)

    @property
    def radius(self) -> np.ndarray:
        """How far each exact coefficient may be from `mid` (module docstring)."""
        K = ROUNDINGS_PER_STEP * (self.depth + 1)
        gamma = K * 2.0**-53 / (1 - K * 2.0**-53)
        return up(gamma * (1 + 2 * gamma) * self.size)

    def constant(self) -> Iv:
        """The value at the box's centre: the coefficient of the monomial 1, enclosed."""
        index = (Ellipsis,) + (0,) * self.m
        mid, radius = self.mid[index], self.radius[index]
        return Iv(iv.down(mid - radius), up(mid + radius))


def _constant(value: np.ndarray, m: int, depth: int = 0) -> Polynomial:
    value = np.asarray(value, dtype=float)
    index = (...,) + (None,) * m
    return Polynomial(value[index], np.abs(value)[index], m, depth)


def _on_axis(parts: list[np.ndarray], axis: int, m: int) -> Polynomial:
    """A polynomial of one joint: coefficients `parts` (each (n,)) on its axis."""
    shape = [len(parts[0])] + [1] * m
    shape[1 + axis] = len(parts)
    mid = np.stack(parts, -1).reshape(shape)
    return Polynomial(mid, np.abs(mid), m, 1)


def _matmul(A: Polynomial, B: Polynomial) -> Polynomial:
    """(n, 3, 3) x (n, 3, 3) matrices of polynomials in different joints (a product, then a
    sum of three: one step of depth)."""
    return Polynomial((A.mid[:, :, :, None] * B.mid[:, None]).sum(axis=2),
                      (A.size[:, :, :, None] * B.size[:, None]).sum(axis=2), A.m,
                      max(A.depth, B.depth) + 1)


def _matvec(A: Polynomial, v: Polynomial) -> Polynomial:
    """(n, 3, 3) x (n, 3) of polynomials in different joints."""
    return Polynomial((A.mid * v.mid[:, None]).sum(axis=2),
                      (A.size * v.size[:, None]).sum(axis=2), A.m, max(A.depth, v.depth) + 1)


def _rotation(axis, c: Polynomial, s: Polynomial, zero: Polynomial,
              one: Polynomial) -> Polynomial:
    """The rotation matrix (n, 3, 3) about a unit axis from its cosine and sine polynomials:
    exact structure about a coordinate axis, else Rodrigues' c I + s K + (1 - c) a a^T."""
    a = np.asarray(axis, dtype=float)
    if np.count_nonzero(a) == 1:
        i = int(np.flatnonzero(a)[0])
        s = s if a[i] > 0 else -s
        j, k = (i + 1) % 3, (i + 2) % 3
        entries = {(i, i): one, (j, j): c, (k, k): c, (j, k): -s, (k, j): s}
    else:
        K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        entries = {}
        for i in range(3):
            for j in range(3):
                outer = one.scaled(a[i]).scaled(a[j])
                delta = one if i == j else zero
                entries[i, j] = outer + (delta + -outer) * c + s.scaled(K[i, j])
    sizes = tuple(max(x) for x in zip(c.sizes, s.sizes, one.sizes, strict=True))
    rows = [[entries.get((i, j), zero).padded(sizes) for j in range(3)] for i in range(3)]
    mid = np.stack([np.stack([e.mid for e in row], axis=1) for row in rows], axis=1)
    size = np.stack([np.stack([e.size for e in row], axis=1) for row in rows], axis=1)
    return Polynomial(mid, size, one.m, max(c.depth, s.depth))


def chain_polynomials(chain, centre: np.ndarray, h: np.ndarray, varying: list[int],
                      frames: set[str]):
    """Per frame: (omega, J) as polynomials (n, N, 3, *sizes) over the boxes with centres
    `centre` and half-widths `h` (n, N); `varying` the joints whose half-width is not 0, in
    axis order. Also the half-widths (n, len(varying)) the polynomials hold over, grown by
    the rounding of the angles (module docstring). The formulas are `box_bounds.Chain`'s
    (forward rotations, backward levers; the tool frame's by `_tool_columns`)."""
    n, N = centre.shape
    m = len(varying)
    axis_of = {j: k for k, j in enumerate(varying)}
    grown = h[:, varying].copy()
    one = _constant(np.ones(n), m)
    zero = _constant(np.zeros(n), m)

    def argument(e) -> np.ndarray:
        """offset + qc, and the half-width grown by its rounding (an exact sum needs none)."""
        if e.joint is None:
            return np.full(n, e.offset)
        total = centre[:, e.joint] + e.offset
        if e.offset and e.joint in axis_of:
            k = axis_of[e.joint]
            grown[:, k] = up(grown[:, k] + 2.0**-52 * np.abs(total))
        return total

    def value(e) -> Polynomial:
        """A translation's length: qc + w (varying), qc + offset (held) or a constant."""
        base = argument(e)
        if e.joint is None or e.joint not in axis_of:
            return _constant(base, m, 1)
        return _on_axis([base, np.ones(n)], axis_of[e.joint], m)

    def rotation(e) -> Polynomial:
        angle = argument(e)
        c0, s0 = np.cos(angle), np.sin(angle)
        if e.joint is None or e.joint not in axis_of:
            return _rotation(e.axis, _constant(c0, m, 1), _constant(s0, m, 1), zero, one)
        k = axis_of[e.joint]
        return _rotation(e.axis, _on_axis([c0, c0, -s0], k, m), _on_axis([s0, s0, c0], k, m),
                         zero, one)

    rotations = {k: rotation(e) for k, e in enumerate(chain.transforms) if e.kind == "r"}
    tool = "tool" in frames
    lever = _constant(np.zeros((n, 3)), m)
    turn = _identity(n, m)  # N: the current frame's coordinates -> the tool's
    moment = _constant(np.zeros((n, 3, 3)), m)  # Y: sum over translations of N_t [a_t v_t]x M_t
    levers, tool_turns, moments = [None] * N, [None] * N, [None] * N
    for k in range(len(chain.transforms) - 1, -1, -1):
        e = chain.transforms[k]
        if e.kind == "t":
            step = value(e)
            along = np.asarray(e.axis).reshape((1, 3) + (1,) * m)
            lever = lever + step.take((slice(None), None)).scaled(along)
            if tool:
                skewed = _times_constant(turn, _skew(e.axis))
                moment = moment + skewed * step.take((slice(None), None, None))
        else:
            lever = _matvec(rotations[k], lever)
            if tool:
                back = _transpose(rotations[k])
                turn, moment = _matmul(turn, back), _matmul(moment, back)
        if e.joint is not None:
            levers[e.joint], tool_turns[e.joint], moments[e.joint] = lever, turn, moment
    out = {}
    if tool:
        out["tool"] = _tool_columns(chain, tool_turns, moments, n, m)
    if "base" in frames:
        turn, base_turns = _identity(n, m), [None] * N
        for k, e in enumerate(chain.transforms):
            if e.joint is not None:
                base_turns[e.joint] = turn
            if e.kind == "r":
                turn = _matmul(turn, rotations[k])
        out["base"] = _columns(chain, base_turns, levers, n, m)
    return out, grown


def _skew(a) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _times_constant(A: Polynomial, C: np.ndarray) -> Polynomial:
    """A (n, 3, 3, *) times an exact constant matrix C on the right."""
    shape = (1, 1, 3, 3) + (1,) * A.m
    return Polynomial((A.mid[:, :, :, None] * C.reshape(shape)).sum(axis=2),
                      (A.size[:, :, :, None] * np.abs(C).reshape(shape)).sum(axis=2), A.m,
                      A.depth + 1)


def _tool_columns(chain, turns, moments, n: int, m: int) -> tuple[Polynomial, Polynomial]:
    """Tool-frame omega~_j = N a_j and J~_j = -Y a_j (revolute) or N a_j (prismatic): with
    Y = sum over the translations t after j of N_t [a_t v_t]x M_t (M_t: j's frame -> t's),
    J~_j = a~_j x r~_j term by term, N_t and M_t of different joints, so every product is
    one of different joints (a~_j x r~_j itself would multiply polynomials of the same
    joints, which the representation cannot)."""
    omega, J = [], []
    for j in range(chain.dof):
        a = _constant(np.broadcast_to(chain.axes[j], (n, 3)), m)
        u = _matvec(turns[j], a)
        if chain.revolute[j]:
            omega.append(u)
            J.append(-_matvec(moments[j], a))
        else:
            omega.append(u.scaled(0.0))
            J.append(u)
    sizes = tuple(max(x) for x in zip(*(p.sizes for p in omega + J), strict=True))
    return _stacked(omega, sizes, m), _stacked(J, sizes, m)


def _identity(n: int, m: int) -> Polynomial:
    return _constant(np.broadcast_to(np.eye(3), (n, 3, 3)), m)


def _transpose(A: Polynomial) -> Polynomial:
    return Polynomial(np.swapaxes(A.mid, 1, 2), np.swapaxes(A.size, 1, 2), A.m, A.depth)


def _columns(chain, turns, levers, n: int, m: int) -> tuple[Polynomial, Polynomial]:
    """omega and J (n, N, 3, *sizes), each padded to the joints any column enters."""
    omega, J = [], []
    for j in range(chain.dof):
        axis = chain.axes[j]
        a = _constant(np.broadcast_to(axis, (n, 3)), m)
        u = _matvec(turns[j], a)
        if chain.revolute[j]:
            omega.append(u)
            J.append(_matvec(turns[j], _times_constant_vector(levers[j], _skew(axis))))
        else:
            omega.append(u.scaled(0.0))
            J.append(u)
    sizes = tuple(max(x) for x in zip(*(p.sizes for p in omega + J), strict=True))
    return _stacked(omega, sizes, m), _stacked(J, sizes, m)


def _stacked(polynomials: list[Polynomial], sizes: tuple[int, ...], m: int) -> Polynomial:
    """(n, 3, *) polynomials -> (n, N, 3, *sizes), padded to `sizes`."""
    padded = [p.padded(sizes) for p in polynomials]
    return Polynomial(np.stack([p.mid for p in padded], 1), np.stack([p.size for p in padded], 1),
                      m, max(p.depth for p in padded))


def _times_constant_vector(v: Polynomial, C: np.ndarray) -> Polynomial:
    """An exact constant matrix C times v (n, 3, *): here the skew matrix of an axis, a x v."""
    shape = (1, 3, 3) + (1,) * v.m
    return Polynomial((C.reshape(shape) * v.mid[:, None]).sum(axis=2),
                      (np.abs(C).reshape(shape) * v.size[:, None]).sum(axis=2), v.m, v.depth + 1)


class Vertices:
    """The polygons' vertices of each varying joint's (u, v) (or w) over boxes of
    half-widths h (n, m), as basis values (1, u, v) (or (1, w)) per vertex, exact doubles:
    a triangle (3 vertices) where every box's half-width is at most TRIANGLE, else the
    trapezoid or box (4); a prismatic joint's interval's ends (2)."""

    def __init__(self, h: np.ndarray, revolute: np.ndarray):
        self.tables = []  # per joint: (n, vertices, basis) exact doubles
        for k in range(h.shape[1]):
            hk = up(h[:, k])
            if not revolute[k]:
                self.tables.append(_prismatic_table(hk))
            elif np.all(hk <= TRIANGLE):
                self.tables.append(_triangle_table(hk))
            else:
                self.tables.append(_revolute_table(hk))

    def values(self, p: Polynomial) -> tuple[np.ndarray, np.ndarray]:
        """The polynomial at every product vertex, as (mid, radius) (n, *lead, V) with the
        exact value within radius of mid; V the product of the vertex counts of the joints
        it enters. Contracted one joint at a time in floating point: each level multiplies
        and adds three terms, so the computed mid is within gamma = (3 m + 2) 2^-52 of the
        sum of the terms' magnitudes (the contraction of |mid| with |table|), which the
        radius adds to the coefficients' own (the contraction of their radii)."""
        mid, radius = p.mid, p.radius
        size = np.abs(mid)
        first = 1 + len(p.lead)
        for k, table in enumerate(self.tables):
            axis = first + k
            if mid.shape[axis] == 1:
                continue
            mid = _contract(mid, table, axis)
            size = _contract(size, np.abs(table), axis)
            radius = _contract(radius, np.abs(table), axis)
        gamma = (3 * p.m + 2) * 2 * iv.EPS
        radius = up((radius + gamma * size) * (1 + 2 * gamma))
        n = mid.shape[0]
        shape = (n,) + p.lead + (-1,)
        return mid.reshape(shape), radius.reshape(shape)

    def upper(self, p: Polynomial) -> np.ndarray:
        """An upper bound of p at every product vertex (n, *lead, V)."""
        mid, radius = self.values(p)
        return up(mid + radius)

    def largest(self, p: Polynomial) -> np.ndarray:
        """An upper bound of |p| at every product vertex (n, *lead, V)."""
        mid, radius = self.values(p)
        return up(np.abs(mid) + radius)

    def magnitude(self, p: Polynomial) -> np.ndarray:
        """An upper bound of |p| over the boxes, cheaply: the sum of each monomial's
        coefficient times its largest magnitude (no vertices). (n, *lead)."""
        terms = self._terms(p)
        axes = tuple(range(terms.ndim - p.m, terms.ndim))
        return _sum_up(terms, axes)

    def shares(self, p: Polynomial) -> np.ndarray:
        """Per varying joint, the part of `magnitude` from monomials that vary with it:
        (n, *lead, m), what the joint's half-width costs."""
        terms = self._terms(p)
        first = terms.ndim - p.m
        axes = tuple(range(first, terms.ndim))
        out = []
        for k in range(p.m):
            moving = np.moveaxis(terms, first + k, -1)[..., 1:]  # monomials with joint k
            out.append(_sum_up(moving, tuple(range(first, moving.ndim))) if moving.size
                       else np.zeros(terms.shape[:first]))
        del axes
        return np.stack(out, axis=-1) if out else np.zeros(terms.shape[:first] + (0,))

    def _terms(self, p: Polynomial) -> np.ndarray:
        """|coefficient| times the monomial's largest magnitude over the box, each."""
        lead = p.lead
        n = p.mid.shape[0]
        weight = np.ones((n,) + (1,) * (len(lead) + p.m))
        for k, table in enumerate(self.tables):
            size = p.mid.shape[1 + len(lead) + k]
            if size == 1:
                continue
            largest = np.max(np.abs(table), axis=1)  # (n, B)
            shape = [n] + [1] * (len(lead) + p.m)
            shape[1 + len(lead) + k] = size
            weight = up(weight * largest.reshape(shape))
        return up(up(np.abs(p.mid) + p.radius) * weight)


def _sum_up(x: np.ndarray, axes: tuple[int, ...]) -> np.ndarray:
    """An upper bound of the exact sum of nonnegative floats over `axes`."""
    m = int(np.prod([x.shape[a] for a in axes])) if axes else 1
    return up(x.sum(axis=axes) * (1 + (m + 1) * 2 * iv.EPS)) if axes else x


def _revolute_table(h: np.ndarray) -> np.ndarray:
    """(n, 4, 3): basis values (1, u, v) at the trapezoid of the tangents at 0 and +-h and
    the chord, (0, +-tan(h / 2)) and (cos h - 1, +-sin h); from pi/2 the box
    [cos h - 1, 0] x [-1, 1], from pi [-2, 0] x [-1, 1]. `_expanded`."""
    n = len(h)
    chord = np.where(h >= np.pi, -2.0, -2.0 * np.sin(0.5 * np.minimum(h, np.pi)) ** 2)
    wide = h >= np.pi / 2
    top = np.where(wide, 1.0, np.tan(0.5 * np.minimum(h, np.pi / 2)))
    side = np.where(wide, 1.0, np.sin(np.minimum(h, np.pi / 2)))
    table = np.zeros((n, 4, 3))
    table[:, 2:, 1] = chord[:, None]
    for row, v in ((0, -top), (1, top), (2, -side), (3, side)):
        table[:, row, 2] = v
    return _expanded(table)


def _prismatic_table(h: np.ndarray) -> np.ndarray:
    table = np.ones((len(h), 2, 2))
    table[:, :, 1] = np.stack([-h, h], axis=1)
    return table


def _triangle_table(h: np.ndarray) -> np.ndarray:
    """(n, 3, 3): basis values (1, u, v) at the triangle of the chord and the tangents at
    +-h (h <= pi/4): (cos h - 1, +-sin h) and (u_c, 0), u_c = (1 - cos h) / cos h where the
    tangents cross (the arc lies between the chord and the tangents). `_expanded`."""
    n = len(h)
    chord = -2.0 * np.sin(0.5 * h) ** 2  # cos h - 1 without cancellation
    table = np.zeros((n, 3, 3))
    table[:, 0, 1], table[:, 1, 1], table[:, 2, 1] = chord, chord, -chord / np.cos(h)
    table[:, 0, 2], table[:, 1, 2] = -np.sin(h), np.sin(h)
    return _expanded(table)


def _expanded(table: np.ndarray) -> np.ndarray:
    """The polygons (n, V, 3) grown about their vertices' mean by EXPAND, their basis
    value 1 set. The vertices are computed in floating point, each coordinate within a few
    ulps of the exact one (no cancellation: 1 - cos h as 2 sin^2(h / 2)); growing by 1e-9
    moves every edge out by 1e-9 of its distance from the mean, which for these polygons
    (u spans ~h^2, v ~h, the long edges' normals ~(1, h)) is far more than those errors
    move it, so the grown polygon holds the exact one, and the arc."""
    middle = table[:, :, 1:].mean(axis=1, keepdims=True)
    grown = table.copy()
    grown[:, :, 1:] = middle + (table[:, :, 1:] - middle) * EXPAND
    grown[:, :, 1:] += np.sign(table[:, :, 1:] - middle) * iv.SUBNORMAL
    grown[:, :, 0] = 1.0
    return grown


def _contract(x: np.ndarray, table: np.ndarray, axis: int) -> np.ndarray:
    """x (n, ..., B at `axis`, ...) contracted with table (n, V, B): the axis becomes V
    (one batched matrix product, no transposes)."""
    n, B = x.shape[0], x.shape[axis]
    X, Y = int(np.prod(x.shape[1:axis])), int(np.prod(x.shape[axis + 1:]))
    out = np.matmul(table[:, None], x.reshape(n, X, B, Y))  # (n, X, V, Y)
    return out.reshape(x.shape[:axis] + (table.shape[1],) + x.shape[axis + 1:])
