"""The exact 2-D feasible joint-tolerance domain of two groups (the paper's Figs. 6, 9, 10).

Every envelope piece (a row, or a sign vertex of a Euclidean limit) at every configuration
bounds the two group tolerances v = (x, y) by a gauge sqrt(v' G v) <= 1: G = q q' for a row
(a straight edge q.v = 1) and G = [U V]'[U V] for a Euclidean piece (an elliptic arc). Along
the direction d(theta) the boundary radius is 1 / sqrt(max_i d' G_i d), and
d' G d = alpha + beta cos(2 theta) + gamma sin(2 theta): the upper envelope of sinusoids of
one frequency, swept exactly from theta = 0 to pi/2 with closed-form crossings. The result is
the boundary's pieces, each naming the envelope, row and configuration active on it, and the
breakpoints between them (for linear envelopes: the polygon's vertices).

Joints held at nonzero tolerances make Euclidean pieces affine, ||U x + V y + W|| <= 1,
whose crossings have no closed form. Then the boundary is bracketed instead: exact boundary
points along chosen directions (the closed-form ray) span an inner polygon, the supporting
lines there (the active piece's gradient) an outer one, and directions are bisected until
the two are within a certified relative gap.
"""

from dataclasses import dataclass

import numpy as np

from ..errors import InputError, UnboundedError
from ..model.envelopes import ROW_NAMES
from .allocator import Allocator

__all__ = ["Domain", "Piece", "bracketed_domain", "feasible_domain", "polygon_radius"]

MAX_BRACKET_POINTS = 20_000

TIE = 1e-12  # relative: pieces this close at a point are tied there
UNBOUNDED_GAUGE = 1e-18  # squared gauge, in axis-intercept units: no limit in that direction


@dataclass(frozen=True)
class Piece:
    start: np.ndarray  # (x, y) SI, where the piece starts (counter-clockwise from the x axis)
    end: np.ndarray
    kind: str  # "line", "arc", or "bracketed" (between the inner and outer polygons)
    quadratic: np.ndarray | None  # (2, 2) G: v' G v = 1 on this piece; None if bracketed
    envelope: int
    row: str | None  # None: a Euclidean envelope as a whole
    configuration: int

    def to_dict(self, envelopes) -> dict:
        return {"from": self.start.tolist(), "to": self.end.tolist(), "kind": self.kind,
                "quadratic": None if self.quadratic is None else self.quadratic.tolist(),
                "envelope": self.envelope,
                "row": None if self.row is None
                else envelopes[self.envelope].row_names.index(self.row),
                "component": self.row, "configuration": self.configuration}


@dataclass(frozen=True)
class Domain:
    """The feasible set {v >= 0 : g(v) <= 1} of two groups, between the axes and its pieces."""

    groups: tuple[str, str]
    vertices: np.ndarray  # (P + 1, 2): the x-axis intercept, the breakpoints, the y intercept
    pieces: list[Piece]
    outer: np.ndarray | None = None  # bracketed only: the outer polygon's vertices
    gap: float = 0.0  # bracketed only: certified relative radial gap, outer / inner - 1

    def boundary(self, points_per_arc: int = 64) -> np.ndarray:
        """(K, 2) points along the boundary, from the x-axis intercept to the y intercept."""
        if self.outer is not None:
            return self.vertices
        out = [self.vertices[:1]]
        for piece in self.pieces:
            if piece.kind == "line":
                out.append(piece.end[None])
                continue
            angles = np.linspace(np.arctan2(*piece.start[::-1]), np.arctan2(*piece.end[::-1]),
                                 points_per_arc)[1:]
            d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
            r = 1 / np.sqrt(np.einsum("ki,ij,kj->k", d, piece.quadratic, d))
            out.append(d * r[:, None])
        return np.concatenate(out)

    def radius(self, direction) -> float:
        """Distance from the origin to the boundary along `direction` (x, y >= 0), SI;
        for a bracketed domain, to its inner polygon."""
        d = np.asarray(direction, dtype=float)
        d = d / np.linalg.norm(d)
        if self.outer is not None:
            return polygon_radius(self.vertices, d)
        angle = np.arctan2(d[1], d[0])
        for piece in self.pieces:
            if angle <= np.arctan2(piece.end[1], piece.end[0]) + 1e-15:
                return _radius(piece.quadratic, d)
        return _radius(self.pieces[-1].quadratic, d)


def polygon_radius(vertices: np.ndarray, d: np.ndarray) -> float:
    """Distance from the origin along unit d to the polyline through `vertices`."""
    best = np.inf
    for a, b in zip(vertices[:-1], vertices[1:], strict=True):
        M = np.column_stack([b - a, -d])
        if abs(np.linalg.det(M)) < 1e-300:
            continue
        s, r = np.linalg.solve(M, -a)
        if -1e-12 <= s <= 1 + 1e-12 and r > 0:
            best = min(best, r)
    return float(best)


def feasible_domain(allocator: Allocator, gap: float = 1e-6) -> Domain:
    """The domain of the allocator's two groups, other joints at its fixed tolerances: exact,
    or bracketed within relative `gap` where held tolerances make Euclidean pieces affine.

    Every piece bounds v = (x, y) by a gauge sqrt(v' G v) <= 1, so along d(theta) the
    boundary radius is 1 / sqrt(max_i d' G_i d), the upper envelope of sinusoids
    alpha_i + beta_i cos(2 theta) + gamma_i sin(2 theta), swept with closed-form crossings.
    """
    if len(allocator.groups.names) != 2:
        raise InputError("groups", "a 2-D domain needs exactly two groups")
    free = allocator.unconstrained_groups()
    if free:
        raise allocator.unbounded_error(free, "a domain needs envelopes that both groups move")
    linear = all(allocator.semantics.linear_pieces(e) for e in allocator.envelopes)
    if np.any(allocator.t0) and not linear:  # affine pieces: no closed-form crossings
        return bracketed_domain(allocator, gap)
    extreme = [g for g in allocator.gains if g and not 1e-150 < g < 1e150]
    if extreme:
        raise InputError("envelopes", f"the envelopes' rows reach {extreme[0]:.3g} per SI "
                         "unit of tolerance: the domain's pieces v' G v <= 1 (G in SI) are not "
                         "representable in double precision; state the envelopes' sizes "
                         "between about 1e-140 and 1e140 of the robot's lengths")
    G, labels = _quadratics(allocator)
    scale = np.array([G[:, 0, 0].max(), G[:, 1, 1].max()])
    X, Y = 1 / np.sqrt(scale)  # the axis intercepts; the sweep runs in (x/X, y/Y)
    a, b, c = G[:, 0, 0] * X * X, G[:, 0, 1] * X * Y, G[:, 1, 1] * Y * Y
    alpha, beta, gamma = (a + c) / 2, (a - c) / 2, b
    breaks, active = _upper_envelope(alpha, beta, gamma)
    for a, b, i in zip(breaks[:-1], breaks[1:], active, strict=True):
        lowest = _lowest(alpha[i], beta[i], gamma[i], a, b)
        if lowest < UNBOUNDED_GAUGE:  # no piece grows along some direction
            phi = _lowest_angle(alpha[i], beta[i], gamma[i], a, b)
            d = np.array([np.cos(phi / 2) * X, np.sin(phi / 2) * Y])
            direction = np.round(d / np.linalg.norm(d), 6)
            raise UnboundedError(f"the domain of {' and '.join(allocator.groups.names)} is "
                                 f"unbounded along the direction {direction} (SI): no "
                                 "envelope limits that combination")
    angles = np.array(breaks) / 2
    radii = [1 / np.sqrt(alpha[i] + beta[i] * np.cos(2 * t) + gamma[i] * np.sin(2 * t))
             for i, t in zip(active + [active[-1]], angles, strict=True)]
    points = np.array([[r * np.cos(t) * X, r * np.sin(t) * Y] for r, t in zip(radii, angles,
                                                                                strict=True)])
    points[0, 1] = 0.0
    points[-1, 0] = 0.0
    pieces = []
    for k, i in enumerate(active):
        envelope, row, configuration, linear = labels(i)
        straight = linear or np.linalg.det(G[i]) <= TIE * np.trace(G[i]) ** 2  # rank one
        pieces.append(Piece(points[k], points[k + 1], "line" if straight else "arc", G[i],
                            envelope, row, configuration))
    return Domain(tuple(allocator.groups.names), points, pieces)


def _quadratics(allocator: Allocator):
    """G (n, 2, 2) of every piece, and label(i) -> (envelope, row, configuration, linear)."""
    Px, Py = allocator.P[:, 0], allocator.P[:, 1]
    t0 = allocator.t0
    quadratics, blocks = [], []
    for i, (envelope, A) in enumerate(zip(allocator.envelopes, allocator.rows, strict=True)):
        moving = np.flatnonzero(((Px != 0) | (Py != 0) | (t0 != 0))
                                & np.any(A != 0, axis=(0, 1)))  # other joints add nothing
        if not moving.size:  # no joint of the domain moves this envelope: no piece
            continue
        pieces = envelope.pieces(A[:, :, moving], allocator.semantics)  # (M, K, r, n)
        M, K, r, _ = pieces.shape
        U, V, W = pieces @ Px[moving], pieces @ Py[moving], pieces @ t0[moving]  # (M, K, r)
        if r == 1:
            q = np.stack([U[..., 0], V[..., 0]], axis=-1) / (1 - W)  # (M, K, 2); W < 1
            G = q[..., :, None] * q[..., None, :]
        else:
            B = np.stack([U, V], axis=-1)  # (M, K, r, 2)
            G = np.einsum("mkri,mkrj->mkij", B, B)
        quadratics.append(G.reshape(M * K, 2, 2))
        blocks.append((i, K, r == 1))
    offsets = np.cumsum([0] + [len(g) for g in quadratics])

    def label(index: int):
        block = int(np.searchsorted(offsets, index, side="right")) - 1
        i, K, linear = blocks[block]
        m, k = divmod(index - int(offsets[block]), K)
        envelope = allocator.envelopes[i]
        return i, None if envelope.euclidean else ROW_NAMES[envelope.rows[k]], m, linear

    return np.concatenate(quadratics), label


def _upper_envelope(alpha, beta, gamma):
    """Breakpoints phi_0 = 0 < ... < phi_P = pi of max_i alpha_i + beta_i cos + gamma_i sin,
    and the maximising index on each interval."""
    value0 = alpha + beta
    top = value0.max()
    tied = np.flatnonzero(value0 >= top - TIE * abs(top))
    current = int(tied[np.lexsort((beta[tied], -gamma[tied]))[0]])  # steepest rise first
    phi, breaks, active = 0.0, [0.0], [current]
    while True:
        dA, dB, dC = alpha - alpha[current], beta - beta[current], gamma - gamma[current]
        R = np.hypot(dB, dC)
        crossing = (R > TIE) & (np.abs(dA) < R)
        with np.errstate(divide="ignore", invalid="ignore"):
            gap = np.arccos(np.clip(-dA / R, -1, 1))
            rise = np.arctan2(dC, dB) - gap  # where piece j overtakes the current one
            ahead = np.mod(rise - phi, 2 * np.pi)
        ahead = np.where(crossing & (gap > TIE) & (ahead > TIE), ahead, np.inf)
        step = ahead.min()
        if phi + step >= np.pi:
            breaks.append(np.pi)
            return breaks, active
        phi += step
        candidates = np.flatnonzero(ahead <= step + TIE)
        slope = -beta[candidates] * np.sin(phi) + gamma[candidates] * np.cos(phi)
        current = int(candidates[np.argmax(slope)])
        breaks.append(phi)
        active.append(current)


def bracketed_domain(allocator: Allocator, gap: float = 1e-6) -> Domain:
    """Inner and outer polygons of the domain, bisecting directions until within `gap`."""
    axes = [allocator.closed_form_ray(np.eye(2)[k])[0] for k in (0, 1)]  # intercepts
    unit = np.array(axes)

    def point(angle):
        d = np.array([np.cos(angle), np.sin(angle)]) * unit
        s, active = allocator.closed_form_ray(d)
        b = s * d
        return b, _normal(allocator, b, active), active

    angles = list(np.linspace(0, np.pi / 2, 17))
    samples = {a: point(a) for a in angles}
    while True:
        apices, gaps = [], []
        for a0, a1 in zip(angles[:-1], angles[1:], strict=True):
            apex, g = _apex(samples[a0], samples[a1])
            apices.append(apex)
            gaps.append(g)
        wide = [k for k, g in enumerate(gaps) if g > gap]
        if not wide:
            break
        if len(angles) + len(wide) > MAX_BRACKET_POINTS:
            break  # report the gap reached
        for k in reversed(wide):
            middle = (angles[k] + angles[k + 1]) / 2
            samples[middle] = point(middle)
            angles.insert(k + 1, middle)
    inner = np.array([samples[a][0] for a in angles])
    inner[0, 1], inner[-1, 0] = 0.0, 0.0
    outer = np.vstack([inner[:1], apices, inner[-1:]])
    pieces, start = [], 0
    labels = [samples[a][2] for a in angles]
    for k in range(1, len(angles)):
        if k == len(angles) - 1 or labels[k] != labels[start]:
            a = labels[start]
            pieces.append(Piece(inner[start], inner[k], "bracketed", None, a.envelope, a.row,
                                a.configuration))
            start = k
    return Domain(tuple(allocator.groups.names), inner, pieces, outer, float(max(gaps)))


def _normal(allocator: Allocator, b: np.ndarray, active) -> np.ndarray:
    """Gradient, with respect to the two group tolerances, of the piece that is tight at b."""
    envelope = allocator.envelopes[active.envelope]
    A = allocator.rows[active.envelope][[active.configuration]]
    pieces = envelope.pieces(A, allocator.semantics)[0]  # (K, r, N)
    e = pieces @ (allocator.t0 + allocator.P @ b)  # (K, r)
    k = int(np.argmax(np.linalg.norm(e, axis=1)))
    return (pieces[k] @ allocator.P).T @ e[k] / np.linalg.norm(e[k])


def _apex(first, second):
    """Where the supporting lines at two boundary points meet, and the relative radial gap
    there between that apex and the chord (the most the true boundary can stray)."""
    (b0, n0, _), (b1, n1, _) = first, second
    M = np.vstack([n0, n1])
    if abs(np.linalg.det(M)) <= 1e-12 * np.linalg.norm(n0) * np.linalg.norm(n1):
        return (b0 + b1) / 2, 0.0  # one straight piece: the chord is the boundary
    apex = np.linalg.solve(M, np.array([n0 @ b0, n1 @ b1]))
    d = apex / np.linalg.norm(apex)
    chord = polygon_radius(np.vstack([b0, b1]), d)
    return apex, float(np.linalg.norm(apex) / chord - 1) if np.isfinite(chord) else 0.0


def _radius(G: np.ndarray, d: np.ndarray) -> float:
    squared = float(d @ G @ d)
    return float(1.0 / np.sqrt(squared)) if squared > 0 else float("inf")


def _lowest_angle(alpha, beta, gamma, a, b) -> float:
    """Where alpha + beta cos(phi) + gamma sin(phi) is lowest on [a, b]."""
    bottom = np.arctan2(gamma, beta) + np.pi  # the sinusoid's minimum
    candidates = [a, b] + [bottom + 2 * np.pi * k for k in (-1, 0, 1)
                           if a <= bottom + 2 * np.pi * k <= b]
    return min(candidates, key=lambda phi: alpha + beta * np.cos(phi) + gamma * np.sin(phi))


def _lowest(alpha, beta, gamma, a, b) -> float:
    phi = _lowest_angle(alpha, beta, gamma, a, b)
    return alpha + beta * np.cos(phi) + gamma * np.sin(phi)
