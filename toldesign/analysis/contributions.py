"""Each tolerance contributor's share of an envelope's error at one configuration.

With A an envelope's scaled rows there, (r, N), and t the tolerances, every semantics but
the statistical one measures the error on one smooth piece (`Semantics.smooth_piece`: rows
k, signs S): the error vector is a sum of one term per contributor,

    e = sum_j c_j,   c_j = (S * A[k])_j t_j   (the column of contributor j at its sign),

and contributor j's share is its term's projection on the error, divided by the error's
length: ``share_j = (e . c_j) / ||e||^2``. The shares sum to 1 because the terms sum to e;
a share is what the error loses, to first order, as that contributor's tolerance shrinks
(``t_j d||e|| / dt_j / ||e|| = share_j``). Per semantics this reads:

- worst-case, per component (limiting row i, S = sign(A_i)): ``|A_ij| t_j / sum_j |A_ij| t_j``;
- worst-case, Euclidean (worst sign vertex s): ``(e . A_j s_j t_j) / ||e||^2``;
- paper (every error at +t_j): ``A_ij t_j / sum_j A_ij t_j`` on the limiting row, or
  ``(e . A_j t_j) / ||e||^2`` with e = A t (a share may be negative, or exceed 1, when
  errors cancel);
- abs-bound, Euclidean (S = sign(A)): ``(|A| t) . (|A_j| t_j) / || |A| t ||^2``;
  per component it is the worst case.

The statistical semantics measures a standard deviation, whose square is a sum of one
variance per contributor; the shares are those variances over their sum (sigma_j is
proportional to t_j, so the factor cancels):

- per component (limiting row i): ``(A_ij sigma_j)^2 / sum_j (A_ij sigma_j)^2``;
- Euclidean (Frobenius): ``||A_j||^2 sigma_j^2 / ||A diag(sigma)||_F^2``.

A zero error (no tolerance, or rows that do not move) has no split: every share is 0.
"""

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..model.semantics import Semantics, Statistical, as_semantics

if TYPE_CHECKING:
    from ..kinematics.robot import Robot
    from ..model.envelopes import Envelope

__all__ = ["Contributions", "contributions", "limiting_row", "shares", "unit_scaled"]


@dataclass(frozen=True)
class Contributions:
    """Each contributor's share of one envelope's error, and the joints' and geometry's sums."""

    names: tuple[str, ...]
    shares: np.ndarray  # (N,), summing to 1 (or all 0 for a zero error)
    geometric: tuple[bool, ...]  # which contributors are geometric, not joints

    @property
    def joints(self) -> float:
        """The joints' share: the sum of theirs."""
        return float(self.shares[~np.array(self.geometric, dtype=bool)].sum())

    @property
    def geometry(self) -> float:
        """The geometric contributors' share (0 for a robot without them)."""
        return float(self.shares[np.array(self.geometric, dtype=bool)].sum())

    def to_dict(self) -> dict:
        return {"contributions": dict(zip(self.names, self.shares.tolist(), strict=True)),
                "joints_share": self.joints, "geometry_share": self.geometry}


def contributions(robot: "Robot", envelope: "Envelope", A: np.ndarray, t,
                  semantics: Semantics | str = "worst-case", row: int | None = None
                  ) -> Contributions:
    """`shares` named by the robot's joints and contributors, marked geometric or not."""
    return Contributions(tuple(robot.joint_names), shares(envelope, A, t, semantics, row),
                         tuple(j.geometric for j in robot.joints))


def shares(envelope: "Envelope", A: np.ndarray, t, semantics: Semantics | str = "worst-case",
           row: int | None = None) -> np.ndarray:
    """Each contributor's share (N,) of the envelope's error at one configuration.

    A: (r, N) scaled rows there; t: (N,) tolerances; `row`: the limiting row's position in
    A for a per-component envelope (default: the semantics' own, `limiting_row`). The
    formulas per semantics are the module's. Shares are homogeneous of degree 0 in A and t,
    so both are scaled to a largest entry of 1 first (no square over- or underflows).

    e_x = dq1 - dq2 with t = (1, 3): worst case 1 + 3, paper 1 - 3, statistical 1^2 + 3^2:

    >>> import numpy as np
    >>> from toldesign import prism
    >>> A = np.array([[1.0, -1.0], [0.0, 0.0], [0.0, 0.0]])
    >>> [shares(prism(1.0), A, [1.0, 3.0], s).round(12).tolist()
    ...  for s in ("worst-case", "paper", "statistical")]
    [[0.25, 0.75], [-0.5, 1.5], [0.1, 0.9]]
    """
    semantics = as_semantics(semantics)
    A, t = unit_scaled(np.asarray(A, dtype=float)), unit_scaled(np.asarray(t, dtype=float))
    if not envelope.euclidean:
        A = A[[limiting_row(envelope, A, t, semantics) if row is None else row]]
    active = (t > 0) & np.any(A != 0, axis=0)  # the others add nothing and need no sign
    out = np.zeros(len(t))
    if isinstance(semantics, Statistical):
        out[active] = _variance_shares(unit_scaled(A[:, active] * t[active]))
    else:
        out[active] = _projection_shares(_terms(envelope, A[:, active], t[active], semantics))
    return out


def limiting_row(envelope: "Envelope", A: np.ndarray, t, semantics: Semantics | str) -> int:
    """The position in A (r, N) of the row with the largest utilisation (the one the
    direct analysis reports)."""
    _, rows = envelope.utilisation(np.asarray(A, dtype=float)[None], t, semantics)
    return int(rows[0])


def _terms(envelope: "Envelope", A: np.ndarray, t: np.ndarray, semantics: Semantics):
    """The contributors' terms c_j on the worst smooth piece, as columns (k, N): the piece's
    rows with the signs the semantics gives each contributor there, times t."""
    k, signs = semantics.smooth_piece(envelope, A, t)
    return unit_scaled(signs * A[k] * t)


def _projection_shares(C: np.ndarray) -> np.ndarray:
    """``(e . c_j) / ||e||^2`` with e = sum_j c_j, the columns of C (k, N).

    An error at the rounding level of its terms (||e|| <= eps sum_j ||c_j||: they cancel)
    is a zero error, whose shares are 0 rather than rounding noise divided by itself."""
    e = C.sum(axis=1)
    if np.linalg.norm(e) <= np.finfo(float).eps * np.linalg.norm(C, axis=0).sum():
        return np.zeros(C.shape[1])
    return (e @ C) / (e @ e)


def _variance_shares(C: np.ndarray) -> np.ndarray:
    """``sum_k C_kj^2 / sum_kj C_kj^2``: each column's part of the total variance."""
    variances = (C**2).sum(axis=0)
    total = variances.sum()
    return variances / total if total > 0 else np.zeros(C.shape[1])


def unit_scaled(x: np.ndarray) -> np.ndarray:
    """x scaled to a largest magnitude of 1 (unchanged if it is all zero or empty)."""
    top = float(np.abs(x).max()) if x.size else 0.0
    return x / top if top > 0 and np.isfinite(top) else x
