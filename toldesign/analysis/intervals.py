"""Outward-rounded interval arithmetic on numpy arrays: many intervals at once.

An `Iv` holds arrays `lo` and `hi` of one shape (any, broadcasting as numpy does); every
operation returns an interval that contains the exact result of the operation on every pair
of points of its operands (a NaN bound, from 0 * inf or inf - inf, is the caller's to read as
unbounded). numpy rounds to nearest and has no directed rounding, so each
result is widened instead:

- ``+``, ``-``, ``*`` (and `sqrt_up`): IEEE 754 rounds each of these correctly, within half
  a unit in the last place (ulp) of the exact value, at most 2**-53 |x| for a result x in
  the normal range and 2**-1075 below it. `up(x) = x + 2**-51 |x| + 2**-1074` (`down`
  alike) moves past that: the added 2**-51 |x| is two ulps or more of x (one where x is
  the last double below a power of two), and rounding the sum to nearest loses at most half
  of one, so the result is at least half an ulp above x; the 2**-1074 covers results near
  zero. (`np.nextafter` would do the same, forty times slower.)
- sums of m terms (`Iv.sum`): the float sum S of m numbers with absolute sum A is within
  (m - 1) u A of the exact sum (u = 2**-53; numpy's pairwise summation does better), so the
  bounds are moved out by m 2**-52 A (twice that, which also covers the rounding of A and of
  the product), then one more ulp.
- `cos`, `sin`: the platform's libm is within a few ulps of the exact value (glibc documents
  1 ulp on x86-64; numpy's own SIMD versions 4); each value is widened by ROUNDING_ULPS ulps
  of its magnitude plus TINY, and the result kept inside [-1, 1]. An extremum inside the
  argument interval (a multiple of pi for cos, pi/2 plus one for sin) sets the bound to
  -1 or 1; one within a few ulps of an end counts as inside (sound, never tighter).

These claims are what the intervals rest on; `analysis.check_proof` re-evaluates proofs with
Codac, whose rounding is directed in hardware, and with mpmath's `iv`, which rounds in
software, as independent opinions.
"""

import contextlib
import ctypes
import ctypes.util
import functools
import math

import numpy as np

__all__ = ["Iv", "cos", "down", "mag", "nearest", "point", "sin", "sqrt_up", "up"]

ROUNDING_ULPS = 8  # ulps added to each libm cos/sin value
EPS = 2.0**-52
WIDEN = 2.0**-51  # two ulps of a double in [1, 2): the relative widening of every result
SUBNORMAL = 2.0**-1074  # the least positive double: the widening near zero
TINY = 2.0**-1060  # absolute floor of every widening: covers results near underflow
PI = math.pi  # 3.141592653589793116 < pi; the tests of extrema allow for it (see _extremum)


@functools.cache
def _libm():
    name = ctypes.util.find_library("m")
    return ctypes.CDLL(name) if name else None


@contextlib.contextmanager
def nearest():
    """Floating point rounds to nearest inside (and as it did, after): every error bound here
    assumes it, and some interval libraries leave the processor rounding upward (Codac
    does, measured: after one of its products fegetround() is FE_UPWARD)."""
    libm = _libm()
    if libm is None:
        yield
        return
    before = libm.fegetround()
    libm.fesetround(0)  # FE_TONEAREST
    try:
        yield
    finally:
        libm.fesetround(before)


def down(x):
    """A double below x by more than x's rounding error (outward rounding of a lower
    bound; see the module docstring)."""
    return x - np.abs(x) * WIDEN - SUBNORMAL


def up(x):
    """A double above x by more than x's rounding error."""
    return x + np.abs(x) * WIDEN + SUBNORMAL


def sqrt_up(x):
    """An upper bound of sqrt(x), x >= 0 (negative parts of lower bounds count as 0)."""
    return up(np.sqrt(np.maximum(x, 0.0)))


def mag(a: "Iv"):
    """max |x| over each interval."""
    return np.maximum(np.abs(a.lo), np.abs(a.hi))


def point(x) -> "Iv":
    """Degenerate intervals [x, x] (x exact doubles)."""
    x = np.asarray(x, dtype=float)
    return Iv(x, x)


class Iv:
    """Intervals [lo, hi] elementwise; arithmetic with other `Iv`s and exact constants
    (floats or arrays, taken as degenerate intervals)."""

    __slots__ = ("lo", "hi")
    __array_priority__ = 100  # ndarray * Iv calls Iv.__rmul__

    def __init__(self, lo, hi):
        self.lo, self.hi = np.broadcast_arrays(np.asarray(lo, dtype=float),
                                               np.asarray(hi, dtype=float))

    @property
    def shape(self):
        return np.broadcast_shapes(self.lo.shape, self.hi.shape)

    def __getitem__(self, key) -> "Iv":
        return Iv(self.lo[key], self.hi[key])

    def __neg__(self) -> "Iv":
        return Iv(-self.hi, -self.lo)

    def __add__(self, other) -> "Iv":
        other = _iv(other)
        return Iv(down(self.lo + other.lo), up(self.hi + other.hi))

    __radd__ = __add__

    def __sub__(self, other) -> "Iv":
        other = _iv(other)
        return Iv(down(self.lo - other.hi), up(self.hi - other.lo))

    def __rsub__(self, other) -> "Iv":
        return _iv(other) - self

    def __mul__(self, other) -> "Iv":
        if not isinstance(other, Iv):  # an exact constant: two products, ordered by sign
            c = np.asarray(other, dtype=float)
            a, b = self.lo * c, self.hi * c
            return Iv(down(np.minimum(a, b)), up(np.maximum(a, b)))
        p = (self.lo * other.lo, self.lo * other.hi, self.hi * other.lo, self.hi * other.hi)
        lo = np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3]))
        hi = np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))
        return Iv(down(lo), up(hi))

    __rmul__ = __mul__

    def sq(self) -> "Iv":
        """x**2 over each interval (0 inside when it holds 0)."""
        a, b = self.lo * self.lo, self.hi * self.hi
        inside = (self.lo < 0) & (self.hi > 0)
        lo = np.where(inside, 0.0, np.minimum(a, b))
        return Iv(np.maximum(down(lo), 0.0), up(np.maximum(a, b)))

    def sum(self, axis) -> "Iv":
        """The sum over `axis` (see the module's note on its rounding)."""
        m = int(np.prod([self.lo.shape[a] for a in np.atleast_1d(axis)])) if self.lo.ndim else 1
        slack_lo = (m * 2 * EPS) * np.abs(self.lo).sum(axis=axis) + m * TINY
        slack_hi = (m * 2 * EPS) * np.abs(self.hi).sum(axis=axis) + m * TINY
        return Iv(down(self.lo.sum(axis=axis) - slack_lo), up(self.hi.sum(axis=axis) + slack_hi))

    def hull(self, other: "Iv") -> "Iv":
        return Iv(np.minimum(self.lo, other.lo), np.maximum(self.hi, other.hi))

    def inflate(self, radius) -> "Iv":
        """[lo - radius, hi + radius], rounded outward (radius >= 0)."""
        return Iv(down(self.lo - radius), up(self.hi + radius))

    def __repr__(self) -> str:
        return f"Iv(lo={self.lo!r}, hi={self.hi!r})"


def _iv(x) -> Iv:
    return x if isinstance(x, Iv) else point(x)


def cos(a: Iv) -> Iv:
    """cos over each interval: its end values, and -1 or 1 where a multiple of pi lies inside
    (cos(k pi) = (-1)**k)."""
    return _trig(a, np.cos, 0.0)


def sin(a: Iv) -> Iv:
    """sin over each interval: sin(x) = cos(x - pi/2), extrema at pi/2 + k pi."""
    return _trig(a, np.sin, 0.5)


def _trig(a: Iv, f, shift: float) -> Iv:
    """f (cos or sin) over each interval, whose extrema lie at (k + shift) pi, +1 at even k
    and -1 at odd k."""
    lo, hi = np.broadcast_arrays(a.lo, a.hi)
    ends = np.stack([f(lo), f(hi)])
    widen = ROUNDING_ULPS * EPS * np.abs(ends) + TINY
    low = np.min(ends - widen, axis=0)
    high = np.max(ends + widen, axis=0)
    finite = np.isfinite(lo) & np.isfinite(hi)
    wide = ~finite | (hi - lo >= 2 * PI)
    # the first extremum at or above lo, and the next one: an interval narrower than 2 pi
    # holds at most two (at most one of each sign beyond the first pair's)
    with np.errstate(invalid="ignore"):
        k = np.ceil(np.where(finite, lo, 0.0) / PI - shift - _slack(lo))
    for step in (0.0, 1.0, 2.0):
        inside = _extremum(k + step, shift, lo, hi) & finite
        even = np.mod(k + step, 2.0) == 0.0
        high = np.where(inside & even, 1.0, high)
        low = np.where(inside & ~even, -1.0, low)
    low = np.where(wide, -1.0, np.clip(low, -1.0, 1.0))
    high = np.where(wide, 1.0, np.clip(high, -1.0, 1.0))
    return Iv(low, high)


def _slack(x):
    """Relative room for the float pi and the division: 8 ulps of |x| / pi, plus a little."""
    return 8 * EPS * (np.abs(x) / PI + 1.0)


def _extremum(k, shift: float, lo, hi):
    """Whether (k + shift) pi may lie in [lo, hi]: allowing for the float pi (below the exact
    value by less than 1.23e-16) and the product's rounding, both relative to |k| pi."""
    where = (k + shift) * PI
    room = 8 * EPS * np.abs(where) + TINY
    return (where + room >= lo) & (where - room <= hi)
