"""Cost-tolerance models C(t): what one joint costs at tolerance t (SI: m or rad).

All are convex and decreasing for t > 0 when their coefficients are positive, so the
cost-optimal allocation is a convex program. Each model gives its numeric value and its
cvxpy expression in scaled units t = d * tau (the solver sees tau near 1).
"""

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from .errors import InputError

MODELS = ("reciprocal", "reciprocal-square", "exponential", "power", "michael-siddall")
FORMULAS = {
    "reciprocal": "a + b/t",
    "reciprocal-square": "a + b/t^2",
    "exponential": "a + b exp(-c t)",
    "power": "a + b t^-c",
    "michael-siddall": "a t^-b exp(-c t)",
}


@dataclass(frozen=True)
class CostModel:
    model: str
    a: float = 0.0
    b: float = 0.0
    c: float = 0.0

    def value(self, t):
        t = np.asarray(t, dtype=float)
        a, b, c = self.a, self.b, self.c
        if self.model == "reciprocal":
            return a + b / t
        if self.model == "reciprocal-square":
            return a + b / t**2
        if self.model == "exponential":
            return a + b * np.exp(-c * t)
        if self.model == "power":
            return a + b * t ** (-c)
        return a * t ** (-b) * np.exp(-c * t)

    def expression(self, tau: cp.Expression, d: float, ref: float = 1.0) -> cp.Expression:
        """C(d * tau) as a convex cvxpy expression of tau > 0.

        Exponential terms are written relative to tau = ref, exp(-c d (tau - ref)) times a
        constant, so that the exponential cones see arguments near 0 (Clarabel stalls on
        exp(-15) scaled by 1e-7).
        """
        a, b, c = self.a, self.b, self.c
        if self.model == "reciprocal":
            return a + (b / d) * cp.inv_pos(tau)
        if self.model == "reciprocal-square":
            return a + (b / d**2) * cp.power(tau, -2)
        if self.model == "exponential":
            return a + b * np.exp(-c * d * ref) * cp.exp(-c * d * (tau - ref))
        if self.model == "power":
            return a + b * d ** (-c) * cp.power(tau, -c)
        at_ref = a * (d * ref) ** (-b) * np.exp(-c * d * ref)
        return at_ref * cp.exp(-b * cp.log(tau / ref) - c * d * (tau - ref))


def cost_model(model: str, a: float, b: float, c: float, field: str) -> CostModel:
    """A validated model; non-convex or increasing coefficient choices are refused."""
    if model not in MODELS:
        raise InputError(f"{field}.model", f"unknown model {model!r}; use one of "
                                           f"{', '.join(MODELS)}")
    formula = FORMULAS[model]
    if a < 0:
        raise InputError(f"{field}.a", f"must be >= 0 in {formula}: a joint cannot cost less "
                                       "than nothing")
    if model == "michael-siddall":
        if a <= 0:
            raise InputError(f"{field}.a", f"must be > 0 in {formula}: a scales the cost")
        if b < 0 or c < 0 or b + c == 0:
            raise InputError(f"{field}.b", f"b and c must be >= 0, not both 0, in {formula}: "
                             "otherwise the cost does not fall as the tolerance loosens and "
                             "is not convex")
        return CostModel(model, a, b, c)
    if b <= 0:
        raise InputError(f"{field}.b", f"must be > 0 in {formula}: with b <= 0 the cost "
                         "would fall as the tolerance tightens, and is not convex")
    if model in ("exponential", "power") and c <= 0:
        raise InputError(f"{field}.c", f"must be > 0 in {formula}: with c <= 0 the cost "
                         "does not fall as the tolerance loosens (and is not convex)")
    if model in ("reciprocal", "reciprocal-square") and c != 0:
        raise InputError(f"{field}.c", f"{formula} has no coefficient c")
    return CostModel(model, a, b, c)
