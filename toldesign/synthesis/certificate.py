"""An optimum's own proof, checked apart from the solver that produced it.

For group tolerances x of a min-cost or max-volume program (minimise f(x) subject to every
envelope piece g_i(x) = ||U_i x + W_i|| <= 1 at every configuration, and the process limits):

- feasibility: the largest utilisation over *every* row and configuration, from the numeric
  utilisation (not the solver's working set), must be at most 1 + TOLERANCE;
- optimality: the KKT conditions. The pieces active at x (g_i >= 1 - ACTIVE, at any
  configuration), the process limits at their bounds and t = 0 (for a cost finite there)
  give gradients; nonnegative multipliers are fitted by NNLS to the stationarity equation,
  written in the variables y = x / d (d: each group's largest tolerance alone, so that the
  feasible y lie in [0, 1]^G and every group weighs alike),

      sum_i lambda_i (d * grad g_i) + sum_b mu_b (+-e_b) = -(d * grad f),

  and its relative residual r must be at most TOLERANCE; complementarity c = sum_i
  lambda_i (1 - g_i), relative to ||d * grad f||, likewise. The program is convex, so the
  Lagrangian bounds the optimum from below: f(x) - f(x*) <= (c + r sqrt(G)) ||d * grad f||,
  a gap of at most about 1e-6 of the objective's variation over the box.
"""

from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from ..model.groups import Bounds
from .allocator import Allocator

__all__ = ["ACTIVE", "TOLERANCE", "Certificate", "certify_optimum"]

TOLERANCE = 1e-6  # feasibility overrun, relative stationarity and complementarity
ACTIVE = 1e-6  # a piece within this of its limit, or a limit within this relative, is active
AT_ZERO = TOLERANCE  # a group within this of t = 0, relative to d, sits there (min-cost)


@dataclass(frozen=True)
class Certificate:
    """The residuals of an optimum, and which solver form produced it."""

    solver: str
    feasibility: float  # largest utilisation - 1 over all rows (<= 0: feasible)
    stationarity: float  # relative KKT residual, log-scaled units
    complementarity: float  # relative sum of lambda_i (1 - g_i)
    active_pieces: int

    @property
    def passed(self) -> bool:
        return (self.feasibility <= TOLERANCE and self.stationarity <= TOLERANCE
                and self.complementarity <= TOLERANCE)

    def to_dict(self) -> dict:
        return {"solver": self.solver, "passed": self.passed, "tolerance": TOLERANCE,
                "feasibility": self.feasibility, "stationarity": self.stationarity,
                "complementarity": self.complementarity, "active_pieces": self.active_pieces}

    def describe(self) -> str:
        return (f"feasibility {self.feasibility:.2g}, stationarity {self.stationarity:.2g}, "
                f"complementarity {self.complementarity:.2g} (tolerance {TOLERANCE:g})")


def certify_optimum(allocator: Allocator, x: np.ndarray, gradient: np.ndarray,
                    bounds: Bounds, scales: np.ndarray, solver: str,
                    zero_allowed: bool) -> Certificate:
    """The certificate of group tolerances x (G,) SI, `gradient` the objective's grad f(x).

    `scales` (G,): d, each group's tolerance alone; `zero_allowed`: a group may sit at
    t = 0 (min-cost with a cost finite there), else t = 0 is no optimum.
    """
    t = allocator.t0 + allocator.P @ x
    worst = max(float(np.max(e.utilisation(A, t, allocator.semantics)[0]))
                for e, A in zip(allocator.envelopes, allocator.rows, strict=True))
    columns, slack = _active_pieces(allocator, x, t, scales)
    pieces = len(columns)
    G = len(x)
    for g in range(G):
        if bounds.lower[g] > 0 and x[g] <= bounds.lower[g] * (1 + ACTIVE):
            columns.append(-np.eye(G)[g])
        elif zero_allowed and x[g] <= AT_ZERO * scales[g]:
            columns.append(-np.eye(G)[g])
        if np.isfinite(bounds.upper[g]) and x[g] >= bounds.upper[g] * (1 - ACTIVE):
            columns.append(np.eye(G)[g])
    with np.errstate(over="ignore", invalid="ignore"):
        b = -np.asarray(gradient, dtype=float) * scales
    largest = float(np.max(np.abs(b)))
    if largest == 0:  # a flat objective: every feasible point is optimal
        return Certificate(solver, worst - 1, 0.0, 0.0, pieces)
    if not columns or not np.isfinite(largest):
        return Certificate(solver, worst - 1, 1.0, 0.0, pieces)
    b = b / largest
    b = b / np.linalg.norm(b)  # unit length: the residual is relative
    multipliers, residual = nnls(np.column_stack(columns), b,
                                 maxiter=50 * len(columns) + 100)
    complementarity = float(np.sum(multipliers[:pieces] * np.abs(np.asarray(slack))))
    return Certificate(solver, worst - 1, float(residual), complementarity, pieces)


def _active_pieces(allocator: Allocator, x: np.ndarray, t: np.ndarray, scales: np.ndarray):
    """Scaled gradients d * grad g_i of every piece within ACTIVE of its limit, over every
    configuration, and their slacks 1 - g_i."""
    columns, slack = [], []
    for envelope, A in zip(allocator.envelopes, allocator.rows, strict=True):
        values = envelope.utilisation(A, t, allocator.semantics)[0]
        near = np.flatnonzero(values >= 1 - ACTIVE)
        if not near.size:
            continue
        P = envelope.pieces(A[near], allocator.semantics)  # (m, K, r, N)
        U, W = P @ allocator.P, P @ allocator.t0  # (m, K, r, G), (m, K, r)
        e = U @ x + W
        norms = np.linalg.norm(e, axis=-1)
        for m, k in zip(*np.nonzero(norms >= 1 - ACTIVE), strict=True):
            gradient = U[m, k].T @ e[m, k] / norms[m, k]
            columns.append(scales * gradient)
            slack.append(1 - norms[m, k])
    return columns, slack
