"""Catalogues of discrete options for a group's tolerance: what can be bought, at what price.

A catalogue lists options, each a tolerance (SI: m or rad) and a price per joint (each joint
of the group buys one). An encoder of b bits states its tolerance as one count,
t = 2 pi / 2^b rad, unless the option also gives `tolerance` (e.g. an accuracy of 4 counts),
which then wins. The min-cost allocation picks one option per catalogue group
(`synthesis.catalogue`).

Only the *efficient* options can be chosen: an option is dominated when another is at least
as tight and at most as dear (and differs in one), since under a monotone semantics the
tighter one meets every envelope the looser one meets and frees no less for the other
groups. `Catalogue.frontier` keeps the others, loosest (cheapest) first.
"""

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from ..errors import InputError
from ..units import to_si

__all__ = ["MAX_OPTIONS", "MAX_PRICE", "Catalogue", "Option", "build_catalogue"]

MAX_OPTIONS = 64  # per catalogue: more is a table of a process, give a cost model instead
MAX_PRICE = 1e12
MAX_BITS = 64


@dataclass(frozen=True)
class Option:
    """One purchasable option: its name, tolerance (SI) and price per joint; `bits` if an
    encoder's resolution was given."""

    name: str
    tolerance: float
    price: float
    bits: int | None = None

    def to_dict(self) -> dict:
        return {"name": self.name, "tolerance": self.tolerance, "price": self.price,
                "bits": self.bits}


@dataclass(frozen=True)
class Catalogue:
    """A group's options, in the order given."""

    options: tuple[Option, ...]

    def frontier(self) -> tuple[int, ...]:
        """Indices of the options no other dominates (at least as tight and at most as dear,
        strictly one of them), loosest first: along it tolerance falls and price rises
        strictly. Of options equal in both, the first given is kept.

        >>> c = Catalogue((Option("a", 2.0, 5.0), Option("b", 1.0, 9.0),
        ...                Option("c", 1.5, 9.0), Option("d", 1.0, 9.0)))
        >>> c.frontier()  # c is dominated by b (tighter, same price), d equals b
        (0, 1)
        """
        order = sorted(range(len(self.options)),
                       key=lambda k: (self.options[k].price, self.options[k].tolerance, k))
        kept: list[int] = []
        for k in order:  # cheapest first: keep an option only if tighter than all cheaper
            if not kept or self.options[k].tolerance < self.options[kept[-1]].tolerance:
                kept.append(k)
        return tuple(kept)

    @property
    def tightest(self) -> float:
        return min(o.tolerance for o in self.options)

    def to_dict(self) -> dict:
        return {"options": [o.to_dict() for o in self.options]}


def build_catalogue(spec, kind: str, field: str) -> Catalogue:
    """A validated catalogue from {"options": [{"name", "bits" | "tolerance", "price"}, ...]}.

    `kind` is the group's quantity ("angle" or "length"); `bits` (1 .. 64) give one encoder
    count, 2 pi / 2^bits rad, and only for angles; `tolerance` is a quantity (SI or with a
    unit) and wins over `bits` when both are given; price > 0 per joint. Errors name the
    field, e.g. ``allocation.catalogues.wrist.options[2].price``.

    >>> c = build_catalogue({"options": [{"bits": 17, "price": 66.3}]}, "angle", "cat")
    >>> c.options[0].name, round(c.options[0].tolerance * 1e6, 3)  # 2 pi / 2^17, in urad
    ('17 bit', 47.937)
    >>> try:
    ...     build_catalogue({"options": [{"bits": 17, "price": 0}]}, "angle", "cat")
    ... except InputError as exc:
    ...     print(exc)
    cat.options[0].price: must be a price > 0, got 0
    """
    if isinstance(spec, Catalogue):
        spec = spec.to_dict()
    options = spec.get("options") if isinstance(spec, Mapping) else None
    if not isinstance(options, Sequence) or isinstance(options, str) or not options:
        raise InputError(f"{field}.options", "give at least one option, e.g. "
                                             "options = [{name = '17 bit', bits = 17, price = 66}]")
    if len(options) > MAX_OPTIONS:
        raise InputError(f"{field}.options", f"{len(options)} options; at most {MAX_OPTIONS} "
                                             "(a finer table is a cost model: allocation.costs)")
    built = tuple(_option(o, kind, f"{field}.options[{k}]", k) for k, o in enumerate(options))
    names = [o.name for o in built]
    for k, name in enumerate(names):
        if name in names[:k]:
            raise InputError(f"{field}.options[{k}].name", f"{name!r} names an earlier option "
                                                           "too; each option needs its own name")
    return Catalogue(built)


def _option(spec, kind: str, field: str, index: int) -> Option:
    if isinstance(spec, Option):
        spec = spec.to_dict()
    if not isinstance(spec, Mapping):
        raise InputError(field, "give an option as {name, bits or tolerance, price}")
    unknown = set(spec) - {"name", "bits", "tolerance", "price"}
    if unknown:
        raise InputError(f"{field}.{sorted(unknown)[0]}", "unknown key; an option has name, "
                                                          "bits, tolerance and price")
    bits, tolerance = spec.get("bits"), spec.get("tolerance")
    if bits is not None:
        if isinstance(bits, bool) or not isinstance(bits, int) or not 1 <= bits <= MAX_BITS:
            raise InputError(f"{field}.bits", f"must be a whole number of bits, 1 to "
                                              f"{MAX_BITS}, got {bits!r}")
        if kind != "angle":
            raise InputError(f"{field}.bits", "bits give an encoder's count in rad; this group "
                                              "is prismatic: give its `tolerance` as a length")
    if tolerance is None and bits is None:
        raise InputError(field, "give the option's `tolerance` (a quantity) or its encoder "
                                "`bits` (one count, 2 pi / 2^bits rad)")
    if tolerance is not None:
        try:
            t = to_si(tolerance, kind)
        except InputError as exc:
            raise InputError(f"{field}.tolerance", exc.message) from None
        if not 0 < t < 1e100:
            raise InputError(f"{field}.tolerance", f"must be positive (and below 1e100), "
                                                   f"got {tolerance!r}")
    else:
        t = 2 * math.pi / 2.0**bits
    price = spec.get("price")
    if (isinstance(price, bool) or not isinstance(price, int | float)
            or not math.isfinite(price) or price <= 0):
        raise InputError(f"{field}.price", f"must be a price > 0, got {price!r}")
    if price >= MAX_PRICE:
        raise InputError(f"{field}.price", f"must be below {MAX_PRICE:g}, got {price!r}")
    name = spec.get("name")
    if name is None:
        name = f"{bits} bit" if bits is not None else f"option {index + 1}"
    if not isinstance(name, str) or not name.strip():
        raise InputError(f"{field}.name", f"must be a non-empty string, got {name!r}")
    return Option(name, t, float(price), bits)
