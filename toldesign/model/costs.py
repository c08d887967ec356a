"""Cost-tolerance models C(t): what one joint costs at tolerance t (SI: m or rad), one class each.

All are convex and decreasing for t > 0 when their coefficients are as each class requires,
so the cost-optimal allocation is a convex program. Each class holds its formula, its value
and the check of its coefficients with the reason; its cvxpy expression lives beside the
programs (`synthesis.cost_expressions`). Adding a model is a class here, its expression
there, and its test.
"""

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import InputError

__all__ = ["FORMULAS", "MODELS", "CostModel", "Exponential", "MichaelSiddall", "Power",
           "Reciprocal", "ReciprocalSquare", "cost_model"]


@dataclass(frozen=True)
class CostModel:
    """Base class: coefficients a, b, c of one model; `value(t)` its cost at t."""

    a: float = 0.0
    b: float = 0.0
    c: float = 0.0
    name: ClassVar[str]
    formula: ClassVar[str]

    def value(self, t):
        raise NotImplementedError

    def slope(self, t):
        """dC/dt at t (negative: looser is cheaper); the optimum's certificate uses it."""
        raise NotImplementedError

    def problem(self) -> tuple[str, str] | None:
        """(coefficient, reason) when the coefficients make the cost non-convex or let it
        rise as the tolerance loosens; None when they are fine."""
        if self.a < 0:
            return "a", (f"must be >= 0 in {self.formula}: a joint cannot cost less than "
                         "nothing")
        if self.b <= 0:
            return "b", (f"must be > 0 in {self.formula}: with b <= 0 the cost would fall as "
                         "the tolerance tightens, and is not convex")
        return None

    def to_dict(self) -> dict:
        return {"model": self.name, "a": self.a, "b": self.b, "c": self.c}


def _no_c(model: CostModel) -> tuple[str, str] | None:
    return ("c", f"{model.formula} has no coefficient c") if model.c != 0 else None


def _positive_c(model: CostModel) -> tuple[str, str] | None:
    if model.c <= 0:
        return "c", (f"must be > 0 in {model.formula}: with c <= 0 the cost does not fall as "
                     "the tolerance loosens (and is not convex)")
    return None


@dataclass(frozen=True)
class Reciprocal(CostModel):
    """C(t) = a + b/t (``"reciprocal"``): a >= 0, b > 0, no c.

    Built directly the coefficients are not checked; `cost_model` checks them.

    >>> Reciprocal(a=1.0, b=0.001).value([0.001, 0.002]).tolist()  # 1 + 1, 1 + 0.5
    [2.0, 1.5]
    """

    name: ClassVar[str] = "reciprocal"
    formula: ClassVar[str] = "a + b/t"

    def value(self, t):
        return self.a + self.b / np.asarray(t, dtype=float)

    def slope(self, t):
        return -self.b / np.asarray(t, dtype=float) ** 2

    def problem(self):
        return super().problem() or _no_c(self)


@dataclass(frozen=True)
class ReciprocalSquare(CostModel):
    """C(t) = a + b/t^2 (``"reciprocal-square"``): a >= 0, b > 0, no c.

    >>> round(float(ReciprocalSquare(a=1.0, b=1e-6).value(1e-3)), 9)  # 1 + 1e-6 / 1e-6
    2.0
    """

    name: ClassVar[str] = "reciprocal-square"
    formula: ClassVar[str] = "a + b/t^2"

    def value(self, t):
        return self.a + self.b / np.asarray(t, dtype=float) ** 2

    def slope(self, t):
        return -2 * self.b / np.asarray(t, dtype=float) ** 3

    def problem(self):
        return super().problem() or _no_c(self)


@dataclass(frozen=True)
class Exponential(CostModel):
    """C(t) = a + b exp(-c t) (``"exponential"``): a >= 0, b > 0, c > 0.

    >>> round(float(Exponential(a=1.0, b=5.0, c=300.0).value(1 / 300)), 6)  # 1 + 5 / e
    2.839397
    """

    name: ClassVar[str] = "exponential"
    formula: ClassVar[str] = "a + b exp(-c t)"

    def value(self, t):
        return self.a + self.b * np.exp(-self.c * np.asarray(t, dtype=float))

    def slope(self, t):
        return -self.b * self.c * np.exp(-self.c * np.asarray(t, dtype=float))

    def problem(self):
        return super().problem() or _positive_c(self)


@dataclass(frozen=True)
class Power(CostModel):
    """C(t) = a + b t^-c (``"power"``): a >= 0, b > 0, c > 0.

    >>> round(float(Power(a=0.0, b=1.0, c=0.5).value(0.25)), 9)  # 0.25 ** -0.5
    2.0
    """

    name: ClassVar[str] = "power"
    formula: ClassVar[str] = "a + b t^-c"

    def value(self, t):
        return self.a + self.b * np.asarray(t, dtype=float) ** (-self.c)

    def slope(self, t):
        return -self.b * self.c * np.asarray(t, dtype=float) ** (-self.c - 1)

    def problem(self):
        return super().problem() or _positive_c(self)


@dataclass(frozen=True)
class MichaelSiddall(CostModel):
    """C(t) = a t^-b exp(-c t) (``"michael-siddall"``): a > 0; b, c >= 0, not both 0.

    >>> round(float(MichaelSiddall(a=2.0, b=1.0, c=1.0).value(1.0)), 6)  # 2 / e
    0.735759
    """

    name: ClassVar[str] = "michael-siddall"
    formula: ClassVar[str] = "a t^-b exp(-c t)"

    def value(self, t):
        t = np.asarray(t, dtype=float)
        return self.a * t ** (-self.b) * np.exp(-self.c * t)

    def slope(self, t):
        t = np.asarray(t, dtype=float)
        return -self.value(t) * (self.b / t + self.c)

    def problem(self):
        if self.a < 0:
            return "a", (f"must be >= 0 in {self.formula}: a joint cannot cost less than "
                         "nothing")
        if self.a <= 0:
            return "a", f"must be > 0 in {self.formula}: a scales the cost"
        if self.b < 0 or self.c < 0 or self.b + self.c == 0:
            return "b", (f"b and c must be >= 0, not both 0, in {self.formula}: otherwise the "
                         "cost does not fall as the tolerance loosens and is not convex")
        return None


_MODELS: dict[str, type[CostModel]] = {m.name: m for m in (
    Reciprocal, ReciprocalSquare, Exponential, Power, MichaelSiddall)}
MODELS = tuple(_MODELS)
FORMULAS = {name: model.formula for name, model in _MODELS.items()}


def cost_model(model: str, a: float = 0.0, b: float = 0.0, c: float = 0.0,
               field: str = "cost") -> CostModel:
    """A validated cost-tolerance model C(t) by name, t in m or rad, coefficients SI.

    Models: "reciprocal" a + b/t, "reciprocal-square" a + b/t^2, "exponential"
    a + b exp(-c t), "power" a + b t^-c, "michael-siddall" a t^-b exp(-c t). Coefficients
    that make the cost non-convex or let it rise as t loosens are refused with the reason.

    Parameters
    ----------
    model : str
        One of `MODELS`.
    a, b, c : float, default 0
    field : str, default "cost"
        Where the error points (``allocation.costs.q1``).

    Returns
    -------
    CostModel
        ``.value(t)`` the cost, ``.formula``, ``.to_dict()``.

    Raises
    ------
    InputError
        An unknown model (field ``{field}.model``) or a refused coefficient (``{field}.b``).

    Examples
    --------
    >>> float(cost_model("reciprocal", a=2.0, b=0.004).value(0.001))  # 2 + 0.004 / 0.001
    6.0
    >>> try:  # c = 0: a constant cost, which does not fall as t loosens
    ...     cost_model("power", b=1.0)
    ... except InputError as exc:
    ...     print(exc.field)
    cost.c
    """
    if model not in _MODELS:
        raise InputError(f"{field}.model", f"unknown model {model!r}; use one of "
                                           f"{', '.join(MODELS)}")
    built = _MODELS[model](a, b, c)
    wrong = built.problem()
    if wrong is not None:
        raise InputError(f"{field}.{wrong[0]}", wrong[1])
    return built
