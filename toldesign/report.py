"""Human-readable numbers and tables for the CLI: lengths in mm, angles in mrad."""

import math
from collections.abc import Sequence


def length(value: float) -> str:
    return f"{value * 1e3:.6g} mm"


def angle(value: float) -> str:
    return f"{value * 1e3:.6g} mrad"


def quantity(value: float, unit: str) -> str:
    """A joint quantity in SI `unit` ("m" or "rad"), shown in mm or mrad."""
    return length(value) if unit == "m" else angle(value)


def limit(value: float, unit: str) -> str:
    """A joint limit: metres for prismatic joints, degrees for revolute ones."""
    return f"{value:.6g} m" if unit == "m" else f"{value * 180 / math.pi:.6g} deg"


def table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    cells = [[str(h) for h in headers]] + [[str(c) for c in row] for row in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(headers))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
             for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
