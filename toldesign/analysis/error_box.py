"""The box of joint errors whose worst case a yield analysis shows beside its yields.

Uniform errors dq_j = mu_j + sigma_j X_j, X_j on [-sqrt 3, sqrt 3], are bounded: every draw
lies in the box c +- h with c = mu and h = sqrt(3) sigma, so the worst case over that box is
an honest "inside at every draw" (a mean shift or a given sigma moves or widens it). Normal
errors are unbounded: their worst case is the tolerance check, over |dq_j| <= t_j (c = 0,
h = t), which says nothing of the draws beyond t.

Over a box c + diag(s) h, s in {-1, 1}^N, with A an envelope's rows divided by their limits:

- per component: ``max_i |A_i c| + sum_j |A_ij| h_j``;
- Euclidean: ``max_s ||A c + A diag(s) h||``.

Both are the worst case of the symmetric box (`model.semantics.WorstCase`) over N + 1
contributors, the last the column ``A c`` with tolerance 1: of the sign vectors s and -s the
worst case takes both, so its maximum over (s, s_0) is the one with s_0 = +1.
"""

import math
from dataclasses import dataclass

import numpy as np

from ..model.envelopes import Envelope

__all__ = ["ErrorBox", "error_box"]


@dataclass(frozen=True)
class ErrorBox:
    """The joint errors c - h <= dq <= c + h, SI; `over` says which box it is."""

    center: np.ndarray  # (N,)
    half_widths: np.ndarray  # (N,) >= 0
    over: str  # "drawn": the uniform errors' own box; "tolerance": |dq| <= t

    def utilisation(self, envelope: Envelope, A: np.ndarray) -> np.ndarray:
        """(M,) the largest linearised utilisation over the box at each configuration;
        A (M, r, N) the envelope's scaled rows."""
        shift = A @ self.center  # (M, r): the box centre's error
        augmented = np.concatenate([A, shift[:, :, None]], axis=2)
        return envelope.utilisation(augmented, np.append(self.half_widths, 1.0),
                                    "worst-case")[0]

    def to_dict(self, names) -> dict:
        lower, upper = self.center - self.half_widths, self.center + self.half_widths
        return {"over": self.over,
                "lower": dict(zip(names, lower.tolist(), strict=True)),
                "upper": dict(zip(names, upper.tolist(), strict=True))}


def error_box(distribution: str, t: np.ndarray, mu: np.ndarray, sigma: np.ndarray) -> ErrorBox:
    """mu +- sqrt(3) sigma for uniform errors (the box they are drawn from), |dq| <= t for
    normal ones (unbounded: the tolerances are the box)."""
    if distribution == "uniform":
        return ErrorBox(np.asarray(mu, dtype=float), math.sqrt(3) * np.asarray(sigma, float),
                        "drawn")
    return ErrorBox(np.zeros(len(t)), np.asarray(t, dtype=float), "tolerance")
