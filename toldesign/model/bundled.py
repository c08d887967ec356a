"""The problems shipped with toldesign: found by name, e.g. `benhabib1987`."""

import stat
from pathlib import Path

from ..errors import InputError

__all__ = ["PROBLEMS_DIR", "bundled_problems", "file_kind", "resolve"]

_HERE = Path(__file__).resolve().parent.parent
# In a wheel the files are copied into the package; in a source checkout they sit beside it.
PROBLEMS_DIR = next((d for d in (_HERE / "_problems", _HERE.parent / "problems") if d.is_dir()),
                    _HERE.parent / "problems")


def bundled_problems() -> dict[str, Path]:
    """Name -> path of every bundled problem file."""
    return {p.stem: p for p in sorted(PROBLEMS_DIR.glob("*.toml"), key=lambda p: p.stem)}


def resolve(name_or_path: str) -> Path:
    """A path to a problem file (a regular file), or the name of a bundled problem.

    A path that exists but is no regular file (a folder, a FIFO, a device) is refused with
    what it is, unless it is also a bundled problem's name.
    """
    if not str(name_or_path).strip():  # Path("") is the current folder: never meant
        raise InputError("problem", "is empty: give a problem file (TOML) or a bundled "
                                    "problem's name")
    path = Path(name_or_path)
    if path.is_file():
        return path
    bundled = bundled_problems()
    if name_or_path in bundled:
        return bundled[name_or_path]
    try:
        mode = path.stat().st_mode
    except (OSError, ValueError):
        mode = None
    if mode is not None:
        raise InputError("problem", f"{name_or_path!r} is {file_kind(mode)}, not a regular "
                                    "file: give a problem file (TOML) or a bundled problem's "
                                    "name")
    raise InputError("problem", f"{name_or_path!r} is neither a file nor a bundled problem "
                                f"({', '.join(bundled) or 'none found'})")


def file_kind(mode: int) -> str:
    """'' for a regular file (`os.stat`'s st_mode), else what it is: "a folder", "a FIFO
    (named pipe)", "a character device", ..."""
    if stat.S_ISREG(mode):
        return ""
    kinds = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
             (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
             (stat.S_ISSOCK, "a socket"))
    return next((name for test, name in kinds if test(mode)), "an unknown kind of file")
