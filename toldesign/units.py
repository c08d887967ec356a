"""Physical quantities in problem files and on the command line, converted to SI floats.

A bare number is SI already (m, rad). A string is a number and at most one unit name:
"1 mm", "0.5 deg", "20 arcsec", "0.5mm", "12 inch". Lengths must be lengths and angles
angles (pint calls radians dimensionless, so "1 percent" would pass as an angle: it does
not here). No arithmetic is evaluated ("9**9**9 mm" is refused, not computed).
"""

import math
import re
from functools import cache
from typing import Literal

from .errors import InputError

__all__ = ["Kind", "article", "to_si"]

Kind = Literal["length", "angle"]
_SI = {"length": "meter", "angle": "radian"}
_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:nan|inf))"
                       r"\s*([A-Za-zµμ°'\"]\w*)?\s*$", re.IGNORECASE)


@cache
def _registry():
    import pint

    return pint.UnitRegistry()


def to_si(value: object, kind: Kind) -> float:
    """Return `value` in metres or radians.

    Raises `InputError` (a `ValueError`) with no field and a readable reason otherwise: the
    caller knows which field it was and says so.

    >>> to_si("20 arcsec", "angle") * 3600 * 180 / math.pi  # back to degrees x 3600
    20.0
    """
    if isinstance(value, bool):
        raise InputError("", f"expected {article(kind)}, got {value!r}")
    if isinstance(value, int | float):
        number = float(value)
    elif isinstance(value, str):
        number = _parse(value, kind)
    else:
        raise InputError("", f"expected {article(kind)} (a number in SI units or a string like "
                         f"{_example(kind)!r}), got {value!r}")
    if not math.isfinite(number):
        raise InputError("", f"{kind} must be a finite number, got {value!r}")
    return number


def _parse(text: str, kind: Kind) -> float:
    match = _QUANTITY.match(text)
    if not match:
        raise InputError("", f"cannot read {text!r} as {article(kind)}: write a number and one "
                         f"unit, e.g. {_example(kind)!r}")
    number, unit = float(match.group(1)), match.group(2)
    if unit is None:
        return number
    import pint

    ureg = _registry()
    try:
        units = ureg.parse_units(unit)
    except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError, ValueError):
        raise InputError("", f"unknown unit {unit!r} in {text!r}") from None
    if not _is(units, kind, ureg):
        raise InputError("", f"{text!r} is not {article(kind)} (its unit is {unit}); "
                         f"write e.g. {_example(kind)!r}")
    return float(ureg.Quantity(number, units).to(_SI[kind]).magnitude)


def _is(units, kind: Kind, ureg) -> bool:
    if kind == "length":
        return units.dimensionality == ureg.meter.dimensionality
    _, root = ureg.get_root_units(units)
    return dict(root._units) == {"radian": 1}  # degrees, arcsec, mrad; not percent or mm/m


def article(kind: Kind) -> str:
    return "a length" if kind == "length" else "an angle"


def _example(kind: Kind) -> str:
    return "0.5 mm" if kind == "length" else "20 arcsec"
