"""The problems shipped with toldesign: found by name, e.g. `benhabib1987`."""

from pathlib import Path

from ..errors import InputError

__all__ = ["PROBLEMS_DIR", "bundled_problems", "resolve"]

_HERE = Path(__file__).resolve().parent.parent
# In a wheel the files are copied into the package; in a source checkout they sit beside it.
PROBLEMS_DIR = next((d for d in (_HERE / "_problems", _HERE.parent / "problems") if d.is_dir()),
                    _HERE.parent / "problems")


def bundled_problems() -> dict[str, Path]:
    """Name -> path of every bundled problem file."""
    return {p.stem: p for p in sorted(PROBLEMS_DIR.glob("*.toml"), key=lambda p: p.stem)}


def resolve(name_or_path: str) -> Path:
    """A path to a problem file, or the name of a bundled problem."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    bundled = bundled_problems()
    if name_or_path in bundled:
        return bundled[name_or_path]
    raise InputError("problem", f"{name_or_path!r} is neither a file nor a bundled problem "
                                f"({', '.join(bundled) or 'none found'})")
