"""Physical quantities in problem files and on the command line, converted to SI floats.

A bare number is SI already (m, rad). A string carries its unit: "1 mm", "0.5 deg",
"20 arcsec", "0.5mm". Pint is loaded only when a string needs it.
"""

import math
from functools import cache
from typing import Literal

Kind = Literal["length", "angle"]
_SI = {"length": "meter", "angle": "radian"}


@cache
def _registry():
    import pint

    return pint.UnitRegistry()


def to_si(value: object, kind: Kind) -> float:
    """Return `value` in metres or radians; ValueError with a readable reason otherwise."""
    if isinstance(value, bool):
        raise ValueError(f"expected a {kind}, got {value!r}")
    if isinstance(value, int | float):
        number = float(value)
    elif isinstance(value, str):
        number = _parse(value, kind)
    else:
        raise ValueError(f"expected a {kind} (a number in SI units or a string like "
                         f"{_example(kind)!r}), got {value!r}")
    if not math.isfinite(number):
        raise ValueError(f"{kind} must be a finite number, got {value!r}")
    return number


def _parse(text: str, kind: Kind) -> float:
    import pint

    ureg = _registry()
    try:
        quantity = ureg.Quantity(text.strip())
    except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError) as exc:
        raise ValueError(f"unknown unit in {text!r} ({exc})") from None
    except Exception:
        raise ValueError(f"cannot read {text!r} as a {kind}; write e.g. "
                         f"{_example(kind)!r}") from None
    if not isinstance(quantity, ureg.Quantity) or quantity.unitless:
        return float(getattr(quantity, "magnitude", quantity))
    if not quantity.is_compatible_with(_SI[kind]):
        raise ValueError(f"{text!r} is not {article(kind)} (its unit is {quantity.units:~}); "
                         f"write e.g. {_example(kind)!r}")
    return float(quantity.to(_SI[kind]).magnitude)


def article(kind: Kind) -> str:
    return "a length" if kind == "length" else "an angle"


def _example(kind: Kind) -> str:
    return "0.5 mm" if kind == "length" else "20 arcsec"
