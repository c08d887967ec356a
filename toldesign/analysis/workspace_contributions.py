"""Each contributor's share of an envelope's error at every sampled configuration, and its
median and largest over the workspace.

The shares are those of `contributions` (whose docstring states them per semantics),
evaluated at all M configurations at once instead of one: with A (M, r, N) an envelope's
scaled rows and t the tolerances, at configuration m

- per-component envelopes, on the row i_m the semantics finds limiting there:
  ``share_mj = c_mj / sum_j c_mj``, c_mj = S_mj A_{m i_m j} t_j with S = sign(A) for the
  worst case and the abs-bound (``|A_ij| t_j / sum_j |A_ij| t_j``), S = 1 for the paper's;
- Euclidean envelopes: ``share_mj = (e_m . c_mj) / ||e_m||^2``, e_m = sum_j c_mj, the column
  c_mj = A_m[:, j] s_mj t_j at the worst sign vertex s_m (`model.semantics.worst_vertex`,
  every configuration in one call) for the worst case, s = sign(A) for the abs-bound, s = 1
  for the paper's;
- statistical: ``sum_k (A_mkj t_j)^2 / sum_kj (A_mkj t_j)^2`` over the limiting row (per
  component) or every row (Euclidean: the Frobenius form).

A designer reads the median (how much of the error a contributor typically makes) and the
largest (where it dominates) beside the share at the worst configuration. Configurations
where the envelope's error is zero have no split (every share 0) and are left out of the
statistics; `configurations` says how many remain.
"""

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..model.semantics import Semantics, Statistical
from .contributions import unit_scaled

if TYPE_CHECKING:
    from ..model.envelopes import Envelope

__all__ = ["WorkspaceShares", "share_matrix", "tighten_first", "workspace_shares"]


@dataclass(frozen=True)
class WorkspaceShares:
    """One envelope's contributor shares over the workspace (each (N,), by contributor)."""

    names: tuple[str, ...]
    median: np.ndarray  # median over the configurations with an error
    largest: np.ndarray  # largest there
    configurations: int  # how many configurations have a nonzero error
    tighten_first: str | None  # the largest share at the worst configuration (None: no error)

    def to_dict(self) -> dict:
        return {"contributions_median": dict(zip(self.names, self.median.tolist(), strict=True)),
                "contributions_largest": dict(zip(self.names, self.largest.tolist(),
                                                  strict=True)),
                "contributions_configurations": self.configurations,
                "tighten_first": self.tighten_first}


def workspace_shares(envelope: "Envelope", A: np.ndarray, t: np.ndarray, semantics: Semantics,
                     names: tuple[str, ...], at_worst: np.ndarray) -> WorkspaceShares:
    """The median and largest of `share_matrix` over the configurations with an error, and
    the contributor with the largest share `at_worst` (the worst configuration's shares)."""
    S, nonzero = share_matrix(envelope, A, t, semantics)
    kept = S[nonzero]
    empty = np.zeros(len(names))
    return WorkspaceShares(
        names=tuple(names),
        median=np.median(kept, axis=0) if len(kept) else empty,
        largest=kept.max(axis=0) if len(kept) else empty,
        configurations=int(nonzero.sum()), tighten_first=tighten_first(names, at_worst))


def tighten_first(names, shares: np.ndarray) -> str | None:
    """The contributor with the largest share, None if no share is positive (no error).

    A share is also the error's elasticity, ``(t_j / E) dE / dt_j`` (E the error's size, or
    its standard deviation for the statistical semantics), so this is the tolerance whose
    tightening lowers the error fastest, to first order."""
    shares = np.asarray(shares, dtype=float)
    if not len(shares) or shares.max() <= 0:
        return None
    return names[int(np.argmax(shares))]


def share_matrix(envelope: "Envelope", A: np.ndarray, t, semantics: Semantics
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Each contributor's share at every configuration, (M, N), and whether the error there
    is nonzero (M,) — see the module for the formulas.

    A: (M, r, N) scaled rows, t: (N,) tolerances. Shares are homogeneous of degree 0 in A
    and t, so each configuration's rows and t are scaled to a largest entry of 1 first (no
    square over- or underflows). An error at the rounding level of its terms
    (||e|| <= eps sum_j ||c_j||: they cancel) counts as zero, as in `contributions`."""
    A, t = np.asarray(A, dtype=float), unit_scaled(np.asarray(t, dtype=float))
    M = A.shape[0]
    if not envelope.euclidean:
        _, rows = envelope.utilisation(A, t, semantics)
        A = A[np.arange(M), rows][:, None, :]  # (M, 1, N): the limiting row only
    top = np.abs(A).max(axis=(1, 2), keepdims=True) if A.size else np.ones((M, 1, 1))
    A = A / np.where(top > 0, top, 1.0)
    if isinstance(semantics, Statistical):
        variances = ((A * t) ** 2).sum(axis=1)  # (M, N)
        total = variances.sum(axis=1)
        nonzero = total > 0
        return variances / np.where(nonzero, total, 1.0)[:, None], nonzero
    C = semantics.worst_signs(envelope, A, t) * A * t  # (M, k, N): the terms c_j as columns
    e = C.sum(axis=2)  # (M, k)
    size = np.sqrt(np.einsum("mk,mk->m", e, e))
    nonzero = size > np.finfo(float).eps * np.sqrt(np.einsum("mkn,mkn->mn", C, C)).sum(axis=1)
    projections = np.einsum("mk,mkn->mn", e, C)
    return projections / np.where(nonzero, size**2, 1.0)[:, None] * nonzero[:, None], nonzero
