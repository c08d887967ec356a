"""The cvxpy form of `utilisation <= 1`, one function per semantics, looked up by its type.

As cvxpy keeps its atoms apart from their canonicalisers, the model layer says what a
semantics means (`model.semantics`: its pieces, maps whose |.| or ||.|| must stay <= 1) and
this module says how a program states it. With t = t0 + T x >= 0 the pieces P give
affine maps C x + c: a single row bounds C x + c <= 1 (and >= -1 where the semantics is
signed, as the paper's reading is); several rows bound the Euclidean norm, a second-order
cone.
"""

import cvxpy as cp
import numpy as np

from ..model.envelopes import Envelope
from ..model.semantics import AbsBound, Paper, Semantics, Statistical, WorstCase

__all__ = ["envelope_constraints"]


def envelope_constraints(envelope: Envelope, A: np.ndarray, semantics: Semantics,
                         T: np.ndarray, t0: np.ndarray, x: cp.Variable,
                         bound: float | cp.Parameter = 1.0) -> list[cp.Constraint]:
    """cvxpy form of `utilisation <= bound` at every configuration of A (M, r, N) for
    t = t0 + T x >= 0. Every piece is homogeneous of degree 1 in A, so `bound` = lambda
    is the envelope with its limits scaled by lambda; a cvxpy Parameter there keeps the
    program DPP (affine in the parameter), compiled once for every lambda."""
    try:
        form = _FORMS[type(semantics)]
    except KeyError:
        raise TypeError(f"no cvxpy form for semantics {type(semantics).__name__}") from None
    moving = np.any((np.any(T != 0, axis=1) | (t0 != 0)) & np.any(A != 0, axis=(0, 1)))
    if not moving:  # no joint moves this envelope here (a planar arm's tilt): no constraint
        return []
    return form(envelope, A, semantics, T, t0, x, bound)


def _affine_pieces(envelope, A, semantics, T, t0):
    """(C (MK, r, nx), c (MK, r)): the pieces as affine maps of x, joints that add nothing
    left out."""
    moving = np.flatnonzero((np.any(T != 0, axis=1) | (t0 != 0)) & np.any(A != 0, axis=(0, 1)))
    P = semantics.pieces(envelope, A[:, :, moving])
    M, K, r, _ = P.shape
    return (P @ T[moving]).reshape(M * K, r, -1), (P @ t0[moving]).reshape(M * K, r)


def _norm_or_rows(C, c, x, signed: bool, bound) -> list[cp.Constraint]:
    if C.shape[1] == 1:
        expr = C[:, 0, :] @ x + c[:, 0]
        return [expr <= bound, expr >= -bound] if signed else [expr <= bound]
    rows = cp.vstack([C[:, k, :] @ x + c[:, k] for k in range(C.shape[1])])
    return [cp.norm(rows, 2, axis=0) <= bound]


def _one_sided(envelope, A, semantics, T, t0, x, bound):
    """Worst case, abs-bound, statistical: pieces that are nonnegative for t >= 0."""
    return _norm_or_rows(*_affine_pieces(envelope, A, semantics, T, t0), x, False, bound)


def _two_sided(envelope, A, semantics, T, t0, x, bound):
    """The paper's reading: |A t| per row, so each row is bounded on both sides."""
    return _norm_or_rows(*_affine_pieces(envelope, A, semantics, T, t0), x, True, bound)


_FORMS = {WorstCase: _one_sided, AbsBound: _one_sided, Statistical: _one_sided,
          Paper: _two_sided}
