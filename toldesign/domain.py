"""The exact 2-D feasible joint-tolerance domain of two groups (the paper's Figs. 6, 9, 10).

Every envelope piece (a row, or a sign vertex of a Euclidean limit) at every configuration
bounds the two group tolerances v = (x, y) by a gauge sqrt(v' G v) <= 1: G = q q' for a row
(a straight edge q.v = 1) and G = [U V]'[U V] for a Euclidean piece (an elliptic arc). Along
the direction d(theta) the boundary radius is 1 / sqrt(max_i d' G_i d), and
d' G d = alpha + beta cos(2 theta) + gamma sin(2 theta): the upper envelope of sinusoids of
one frequency, swept exactly from theta = 0 to pi/2 with closed-form crossings. The result is
the boundary's pieces, each naming the envelope, row and configuration active on it, and the
breakpoints between them (for linear envelopes: the polygon's vertices).
"""

from dataclasses import dataclass

import numpy as np

from .allocation import Allocator
from .envelopes import ROW_NAMES
from .errors import InputError, UnboundedError

TIE = 1e-12  # relative: pieces this close at a point are tied there


@dataclass(frozen=True)
class Piece:
    start: np.ndarray  # (x, y) SI, where the piece starts (counter-clockwise from the x axis)
    end: np.ndarray
    kind: str  # "line" or "arc"
    quadratic: np.ndarray  # (2, 2) G: the boundary satisfies v' G v = 1 on this piece
    envelope: int
    row: str | None  # None: a Euclidean envelope as a whole
    configuration: int


@dataclass(frozen=True)
class Domain:
    """The feasible set {v >= 0 : g(v) <= 1} of two groups, between the axes and its pieces."""

    groups: tuple[str, str]
    vertices: np.ndarray  # (P + 1, 2): the x-axis intercept, the breakpoints, the y intercept
    pieces: list[Piece]

    def boundary(self, points_per_arc: int = 64) -> np.ndarray:
        """(K, 2) points along the boundary, from the x-axis intercept to the y intercept."""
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
        """Distance from the origin to the boundary along `direction` (x, y >= 0), SI."""
        d = np.asarray(direction, dtype=float)
        d = d / np.linalg.norm(d)
        angle = np.arctan2(d[1], d[0])
        for piece in self.pieces:
            if angle <= np.arctan2(piece.end[1], piece.end[0]) + 1e-15:
                return float(1.0 / np.sqrt(d @ piece.quadratic @ d))
        return float(1.0 / np.sqrt(d @ self.pieces[-1].quadratic @ d))


def feasible_domain(allocator: Allocator) -> Domain:
    """The exact domain of the allocator's two groups, other joints at its fixed tolerances."""
    if len(allocator.groups.names) != 2:
        raise InputError("groups", "a 2-D domain needs exactly two groups")
    G, labels = _quadratics(allocator)
    scale = np.array([G[:, 0, 0].max(), G[:, 1, 1].max()])
    for axis in (0, 1):
        if scale[axis] <= 0:
            raise UnboundedError(f"no envelope depends on group {allocator.groups.names[axis]!r}:"
                                 " its tolerance is unbounded")
    X, Y = 1 / np.sqrt(scale)  # the axis intercepts; the sweep runs in (x/X, y/Y)
    a, b, c = G[:, 0, 0] * X * X, G[:, 0, 1] * X * Y, G[:, 1, 1] * Y * Y
    alpha, beta, gamma = (a + c) / 2, (a - c) / 2, b
    breaks, active = _upper_envelope(alpha, beta, gamma)
    angles = np.array(breaks) / 2
    radii = [1 / np.sqrt(alpha[i] + beta[i] * np.cos(2 * t) + gamma[i] * np.sin(2 * t))
             for i, t in zip(active + [active[-1]], angles, strict=True)]
    points = np.array([[r * np.cos(t) * X, r * np.sin(t) * Y] for r, t in zip(radii, angles,
                                                                                strict=True)])
    points[0, 1] = 0.0
    points[-1, 0] = 0.0
    pieces = []
    for k, i in enumerate(active):
        envelope, row, configuration, linear = labels[i]
        straight = linear or np.linalg.det(G[i]) <= TIE * np.trace(G[i]) ** 2  # rank one
        pieces.append(Piece(points[k], points[k + 1], "line" if straight else "arc", G[i],
                            envelope, row, configuration))
    return Domain(tuple(allocator.groups.names), points, pieces)


def _quadratics(allocator: Allocator):
    """G (n, 2, 2) of every piece, and (envelope, row, configuration, linear) per piece."""
    Px, Py = allocator.P[:, 0], allocator.P[:, 1]
    t0 = allocator.t0
    quadratics, labels = [], []
    for i, (envelope, A) in enumerate(zip(allocator.envelopes, allocator.rows, strict=True)):
        pieces = envelope.pieces(A, allocator.semantics)  # (M, K, r, N)
        M, K, r, _ = pieces.shape
        U, V, W = pieces @ Px, pieces @ Py, pieces @ t0  # (M, K, r)
        if not envelope.euclidean:
            if allocator.semantics == "paper" and np.any(W):
                raise InputError("--hold", "the paper's signed rows with held tolerances are "
                                 "not symmetric; hold the other joints at 0 or use worst-case")
            q = np.stack([U[..., 0], V[..., 0]], axis=-1) / (1 - W)  # (M, K, 2); W < 1
            G = q[..., :, None] * q[..., None, :]
        else:
            if np.any(W):
                raise InputError("--hold", f"envelope {i} ({envelope.label}) is Euclidean: its "
                                 "domain with held tolerances is not yet supported; hold the "
                                 "other joints at 0")
            B = np.stack([U, V], axis=-1)  # (M, K, r, 2)
            G = np.einsum("mkri,mkrj->mkij", B, B)
        quadratics.append(G.reshape(M * K, 2, 2))
        for m in range(M):
            for k in range(K):
                row = None if envelope.euclidean else ROW_NAMES[envelope.rows[k]]
                labels.append((i, row, m, not envelope.euclidean))
    return np.concatenate(quadratics), labels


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
        with np.errstate(invalid="ignore"):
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
