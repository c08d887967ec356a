"""The solver forms of each cost model, one function per model class, looked up by type.

`cost_expression` gives C(d * tau) as a convex cvxpy expression of the scaled variable
tau > 0 (the solver sees tau near 1); `casadi_cost_change` gives C(t) - C(ref) for a CasADi
expression t (the log-variable program, `synthesis.log_program`). Exponential terms are
written relative to tau = ref, exp(-c d (tau - ref)) times a constant, so that the
exponential cones see arguments near 0 (Clarabel stalls on exp(-15) scaled by 1e-7).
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

__all__ = ["casadi_cost_change", "cost_expression"]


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


def casadi_cost_change(model: CostModel, t, ref: float, scale: float):
    """(C(t) - C(ref)) / scale for a CasADi expression t > 0, without cancellation (through
    expm1: a nearly flat cost, c t ~ 1e-12, still changes by what it changes) and with the
    scale applied to C(ref) before the exponential (a cost of 1e188 at ref, in units of its
    slope there, stays finite)."""
    try:
        form = _CASADI[type(model)]
    except KeyError:
        raise TypeError(f"no CasADi form for cost model {type(model).__name__}") from None
    return form(model, t, ref, scale)


def _casadi_forms():
    from casadi import expm1, log

    def scaled(log_value, s):  # exp(log_value) / s without overflow on the way
        return float(np.exp(log_value - np.log(s)))

    return {
        Reciprocal: lambda m, t, r, s: (m.b / s) * (r - t) / (t * r),
        ReciprocalSquare: lambda m, t, r, s: (m.b / s) * (r - t) * (r + t) / (t * t * r * r),
        Exponential: lambda m, t, r, s: (scaled(np.log(m.b) - m.c * r, s)
                                         * expm1(-m.c * (t - r))),
        Power: lambda m, t, r, s: (scaled(np.log(m.b) - m.c * np.log(r), s)
                                   * expm1(-m.c * log(t / r))),
        MichaelSiddall: lambda m, t, r, s: (scaled(np.log(m.a) - m.b * np.log(r) - m.c * r, s)
                                            * expm1((-m.b * log(t / r) if m.b else 0)
                                                    - m.c * (t - r))),
    }


_CASADI = _casadi_forms()
