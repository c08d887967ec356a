"""The cvxpy expression of each cost model, one function per model class, looked up by type.

Each gives C(d * tau) as a convex expression of the scaled variable tau > 0 (the solver sees
tau near 1). Exponential terms are written relative to tau = ref, exp(-c d (tau - ref))
times a constant, so that the exponential cones see arguments near 0 (Clarabel stalls on
exp(-15) scaled by 1e-7).
"""

import cvxpy as cp
import numpy as np

from ..model.costs import (
    CostModel,
    Exponential,
    MichaelSiddall,
    Power,
    Reciprocal,
    ReciprocalSquare,
)

__all__ = ["cost_expression"]


def cost_expression(model: CostModel, tau: cp.Expression, d: float,
                    ref: float = 1.0) -> cp.Expression:
    """C(d * tau) as a convex cvxpy expression of tau > 0."""
    try:
        form = _FORMS[type(model)]
    except KeyError:
        raise TypeError(f"no cvxpy form for cost model {type(model).__name__}") from None
    return form(model, tau, d, ref)


def _reciprocal(m: Reciprocal, tau, d, ref):
    return m.a + (m.b / d) * cp.inv_pos(tau)


def _reciprocal_square(m: ReciprocalSquare, tau, d, ref):
    return m.a + (m.b / d**2) * cp.power(tau, -2)


def _exponential(m: Exponential, tau, d, ref):
    return m.a + m.b * np.exp(-m.c * d * ref) * cp.exp(-m.c * d * (tau - ref))


def _power(m: Power, tau, d, ref):
    return m.a + m.b * d ** (-m.c) * cp.power(tau, -m.c)


def _michael_siddall(m: MichaelSiddall, tau, d, ref):
    at_ref = m.a * (d * ref) ** (-m.b) * np.exp(-m.c * d * ref)
    return at_ref * cp.exp(-m.b * cp.log(tau / ref) - m.c * d * (tau - ref))


_FORMS = {Reciprocal: _reciprocal, ReciprocalSquare: _reciprocal_square,
          Exponential: _exponential, Power: _power, MichaelSiddall: _michael_siddall}
