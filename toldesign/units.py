"""Physical quantities in problem files and on the command line, converted to SI floats.

A bare number is SI already (m, rad). A string is a number and at most one unit name:
"1 mm", "0.5 deg", "20 arcsec", "0.5mm", "12 inch"; for angles also the marks of arc,
`'` (arcminute) and `"` or `''` (arcsecond; also the primes U+2032 and U+2033), which pint
cannot parse. Lengths must be lengths and angles angles (pint calls radians dimensionless,
so "1 percent" would pass as an angle: it does not here). No arithmetic is evaluated
("9**9**9 mm" is refused, not computed).

One slip of case is refused rather than taken at its word: a length over 1 km or an angle
over 1000 rad written in a unit whose first letter, in the other case, makes another unit of
the same kind ("1 Mm", megametres, for "1 mm"; "2 Mrad" for "2 mrad"; "5 Pm" for "5 pm").
No robot's dimension or tolerance is that large; write such a value in "km", "m" or a bare
number if it is meant. Nor is any that small: a nonzero value that underflows to 0 ("1e-400
mm") or below the smallest normal double (2.2e-308, where doubles keep fewer digits, e.g.
5e-324) is refused, as a NaN or an infinity is.

The units problem files use (mm, um, deg, mrad, arcsec, ...) are converted from a table of
their factors (`FACTORS`, each pint's own, to the last bit: a test holds them to pint's
conversions): importing pint and loading its registry costs a command 0.3 s or more. Any
other unit, and every error, goes through pint.

`read` keeps how a quantity was written, as a `Written`: its SI value and the unit the input
used. Messages and notes echo a quantity in that unit (`Written.show`); a built problem keeps
it per joint (`Joint.written`, its limits) and per envelope (`Envelope.written`, its limits);
figures draw an axis in it (`Written.symbol`, `Written.number`), or in `unit_of` one a
figure chooses (mm and mrad for tolerances) where the input wrote none.
"""

import math
import re
import sys
from dataclasses import dataclass
from functools import cache, lru_cache
from typing import Literal

from .errors import InputError

__all__ = ["FACTORS", "SI_SYMBOL", "Kind", "Written", "article", "read", "to_si", "unit_of"]

Kind = Literal["length", "angle"]
_SI = {"length": "meter", "angle": "radian"}
_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:nan|inf))"
                       r"\s*(''|[\"'\u2032\u2033]|[A-Za-zµμ°Å]\w*)?\s*$", re.IGNORECASE)
# the marks of arc, which pint's parser cannot read (it fails on quotes)
MARKS = {"'": "arcminute", "\u2032": "arcminute", '"': "arcsecond", "''": "arcsecond",
         "\u2033": "arcsecond"}
# a value over these, in SI, written in a unit one case-slip away from another: refused
IMPLAUSIBLE = {"length": 1e3, "angle": 1e3}
# SI per unit, as pint converts (value * factor); no name here starts with a capital, so no
# case slip (above) can hide behind one
_LENGTHS = {("m", "meter", "metre", "meters", "metres"): 1.0,
            ("mm", "millimeter", "millimetre", "millimeters", "millimetres"): 1e-3,
            ("cm", "centimeter", "centimetre"): 1e-2,
            ("um", "µm", "μm", "micron", "micrometer", "micrometre", "microns"): 1e-6,
            ("nm", "nanometer", "nanometre"): 1e-9, ("km",): 1e3, ("inch", "in"): 0.0254}
_ANGLES = {("rad", "radian", "radians"): 1.0, ("mrad", "milliradian", "milliradians"): 1e-3,
           ("urad", "µrad", "μrad", "microradian", "microradians"): 1e-6,
           ("nrad", "nanoradian", "nanoradians"): 1e-9,
           ("deg", "degree", "degrees"): 0.017453292519943295,
           ("arcmin", "arcminute", "arcminutes"): 0.00029088820866572163,
           ("arcsec", "arcsecond", "arcseconds"): 4.84813681109536e-06}
FACTORS: dict[str, dict[str, float]] = {
    kind: {name: factor for names, factor in table.items() for name in names}
    for kind, table in (("length", _LENGTHS), ("angle", _ANGLES))}


@cache
def _registry():
    """pint's registry, its parsed definitions cached on disk (building it from the text
    costs ~0.4 s a process; the cache ~0.03 s); without the cache if that cannot be used."""
    import pint

    try:
        return pint.UnitRegistry(cache_folder=":auto:")
    except (OSError, ValueError, RuntimeError):
        return pint.UnitRegistry()


@dataclass(frozen=True)
class Written:
    """A quantity as its input wrote it: its value in SI (m, rad) and the unit written.

    `unit` is the unit as written ("mm", "deg", "arcsec", "'"), "" for a bare number (which
    is SI); `per_unit` is one such unit in SI (1 for a bare number), so the number written is
    ``si / per_unit``. `show` gives a value in that unit: what messages and notes echo, and
    what a figure may take as its display unit (``unit or "m"`` / ``"rad"``).

    >>> limit = read("170 deg", "angle")
    >>> round(limit.si, 6), limit.unit, limit.bare, limit.show(), limit.show(math.pi)
    (2.96706, 'deg', False, '170 deg', '180 deg')
    >>> read(-90, "angle").show()  # a bare number is SI
    '-90 rad'
    """

    si: float
    kind: Kind
    unit: str = ""
    per_unit: float = 1.0

    @property
    def bare(self) -> bool:
        """Written without a unit: a number taken as SI."""
        return not self.unit

    @property
    def symbol(self) -> str:
        """The unit a value is shown in: as written ("deg", "mm", "arcminute" for a '),
        the SI unit ("m", "rad") for a bare number.

        >>> read("0.5 deg", "angle").symbol, read("1'", "angle").symbol, read(2, "length").symbol
        ('deg', 'arcminute', 'm')
        """
        if self.bare:
            return SI_SYMBOL[self.kind]
        return MARKS.get(self.unit, self.unit)

    def number(self, si):
        """`si` (a float or an array, SI) as numbers of this unit: ``si / per_unit``."""
        return si / self.per_unit

    def show(self, si: float | None = None) -> str:
        """`si` (default: this quantity's value) in the unit the input used, e.g. "170 deg";
        for a bare number in SI, "2.96706 rad"."""
        value = self.si if si is None else si
        if self.bare:
            return f"{value:g} {SI_SYMBOL[self.kind]}"
        return f"{value / self.per_unit:g}{'' if self.unit in MARKS else ' '}{self.unit}"


def unit_of(name: str, kind: Kind) -> Written:
    """One `name` (a unit of `FACTORS`) as a `Written`: the unit a figure shows a quantity
    in where the input wrote it in none (``unit_of("mrad", "angle").number(1e-3)`` is 1).

    >>> unit_of("mm", "length").number(0.0025)
    2.5
    """
    factor = FACTORS[kind][name]
    return Written(factor, kind, name, factor)


def to_si(value: object, kind: Kind) -> float:
    """Return `value` in metres or radians.

    Raises `InputError` (a `ValueError`) with no field and a readable reason otherwise: the
    caller knows which field it was and says so.

    >>> to_si("20 arcsec", "angle") * 3600 * 180 / math.pi  # back to degrees x 3600
    20.0
    """
    return read(value, kind).si


def read(value: object, kind: Kind) -> Written:
    """`value` (a number in SI, a string with a unit, or a `Written` already) as a `Written`:
    its SI value and the unit it was written in. Refuses what `to_si` refuses."""
    if isinstance(value, Written):
        if value.kind != kind:
            raise InputError("", f"expected {article(kind)}, got {value.show()}")
        return value
    if isinstance(value, bool):
        raise InputError("", f"expected {article(kind)}, got {value!r}")
    if isinstance(value, int | float):
        written = Written(float(value), kind)
    elif isinstance(value, str):
        written = _parse(value, kind)
    else:
        raise InputError("", f"expected {article(kind)} (a number in SI units or a string like "
                         f"{_example(kind)!r}), got {value!r}")
    if not math.isfinite(written.si):
        raise InputError("", f"{kind} must be a finite number, got {value!r}")
    if 0 < abs(written.si) < sys.float_info.min:
        raise InputError("", f"{value!r} is {written.si:g} {SI_SYMBOL[kind]}, below "
                         f"{sys.float_info.min:.3g}, the smallest double with all its digits: "
                         f"no robot's quantity is that small (write 0 if none is meant)")
    return written


@lru_cache(maxsize=4096)  # a file's quantities repeat ("0 m", "-160 deg"), and so do reads
def _parse(text: str, kind: Kind) -> Written:
    match = _QUANTITY.match(text)
    if not match:
        raise InputError("", f"cannot read {text!r} as {article(kind)}: write a number and one "
                         f"unit, e.g. {_example(kind)!r}")
    number, unit = float(match.group(1)), match.group(2)
    if number == 0 and re.search(r"[1-9]", re.split("[eE]", match.group(1))[0]):
        raise InputError("", f"{text!r} underflows to 0 in double precision (nonzero values "
                         "below about 1e-308 are not representable): write 0 if zero is meant")
    if unit is None:
        return Written(number, kind)
    if unit in MARKS:
        if kind == "length":
            raise InputError("", f"{text!r} is not a length: ' and \" are taken as minutes and "
                             "seconds of arc, not feet and inches; write e.g. '12 inch' or "
                             "'2 ft'")
        unit = MARKS[unit]
    if unit in FACTORS[kind]:
        per_unit = FACTORS[kind][unit]
        return _nonzero(text, number, number * per_unit, kind, match.group(2), per_unit)
    ureg = _registry()
    units = _units(unit, kind, ureg)
    if units is None:
        raise InputError("", f"unknown unit {unit!r} in {text!r}")
    if not _is(units, kind, ureg):
        raise InputError("", f"{text!r} is not {article(kind)} (its unit is {unit}); "
                         f"write e.g. {_example(kind)!r}")
    value = _convert(number, units, kind, ureg)
    if abs(value) > IMPLAUSIBLE[kind] and unit[0].isupper():
        slip = unit[0].lower() + unit[1:]
        other = _units(slip, kind, ureg)
        if other is not None and _is(other, kind, ureg):
            over, instead = _SLIP[kind]
            raise InputError("", f"{text!r} is {value:g} {SI_SYMBOL[kind]}: {unit} is {units}s;"
                             f" did you mean {slip}? ({article(kind)} over {over} in a unit that "
                             f"differs from {slip} only by case is refused as a slip; write it "
                             f"in {instead} if it is meant)")
    per_unit = value / number if number else _convert(1.0, units, kind, ureg)
    return _nonzero(text, number, value, kind, match.group(2), per_unit)


def _nonzero(text: str, number: float, value: float, kind: Kind, unit: str,
             per_unit: float) -> Written:
    """The quantity read, unless a nonzero number underflowed to 0 in SI."""
    if value == 0 and number != 0:
        raise InputError("", f"{text!r} underflows to 0 {SI_SYMBOL[kind]} in double "
                         "precision: write 0 if zero is meant")
    return Written(value, kind, unit, per_unit)


SI_SYMBOL = {"length": "m", "angle": "rad"}
_SLIP = {"length": ("1 km", "km or m"), "angle": ("1000 rad", "rad or turns")}


def _units(unit: str, kind: Kind, ureg):
    """pint's unit for the name, or None if pint cannot read it (its parser raises
    more than its own errors on odd names, e.g. AssertionError or KeyError)."""
    try:
        return ureg.parse_units(unit)
    except Exception:  # noqa: BLE001 - any failure to read a user's unit name is "unknown"
        return None


def _convert(number: float, units, kind: Kind, ureg) -> float:
    try:
        return float(ureg.Quantity(number, units).to(_SI[kind]).magnitude)
    except Exception:  # noqa: BLE001 - e.g. logarithmic units, which pint will not scale
        raise InputError("", f"cannot convert {number:g} {units} to {_SI[kind]}s") from None


def _is(units, kind: Kind, ureg) -> bool:
    try:
        if kind == "length":
            return units.dimensionality == ureg.meter.dimensionality
        _, root = ureg.get_root_units(units)
    except Exception:  # noqa: BLE001 - pint refuses some units' roots (logarithmic ones)
        return False
    return dict(root._units) == {"radian": 1}  # degrees, arcsec, mrad; not percent or mm/m


def article(kind: Kind) -> str:
    return "a length" if kind == "length" else "an angle"


def _example(kind: Kind) -> str:
    return "0.5 mm" if kind == "length" else "20 arcsec"
