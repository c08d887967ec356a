"""Problem files read as text and TOML tables: `extends` followed, sizes capped, never a
FIFO's wait. No validation here (`loader` validates and builds): `toldesign list` reads the
bundled problems' tables through this module without importing numpy or pydantic."""

import os
import stat
import tomllib
from pathlib import Path

from ..errors import InputError

__all__ = ["MAX_EXTENDS", "MAX_FILE_BYTES", "csv_tables", "file_kind", "read_problem_file",
           "read_text_file"]

MAX_FILE_BYTES = 2**20  # 1 MiB: the largest problem file read (each file of an extends chain)
MAX_EXTENDS = 16  # the most `extends` one chain may follow (17 files)


def read_problem_file(path: Path, _chain: tuple[Path, ...] = ()) -> dict:
    """The file's tables; `extends = "other.toml"` starts from that file's, and every
    top-level key or table this file gives replaces the parent's whole. The parent's
    `[[expect]]` tables are never inherited: they check the parent's answers.

    Each file is read as `read_text_file` does (a regular file of at most 1 MiB, UTF-8, a
    leading byte-order mark dropped); a chain of `extends` may be at most `MAX_EXTENDS`
    deep, and one that comes back to a file already in it is refused as a loop."""
    try:
        text = read_text_file(path)
    except InputError as exc:
        if not _chain:
            raise
        raise InputError(exc.field, f"{exc.message} (named by `extends` in "
                                    f"{_chain[-1]})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(str(path), f"invalid TOML: {exc}") from None
    except RecursionError:
        raise InputError(str(path), "invalid TOML: arrays or tables nested too deeply "
                                    "to read") from None
    robot = data.get("robot")
    if isinstance(robot, dict) and isinstance(robot.get("urdf"), str) and robot["urdf"]:
        robot["urdf"] = str(path.parent / robot["urdf"])  # from this file's folder
    for table in csv_tables(data):  # CSV files too
        table["file"] = str(path.parent / table["file"])
    parent = data.pop("extends", None)
    if parent is None:
        return data
    where = f"{path}: extends"
    if not isinstance(parent, str) or not parent.strip():
        raise InputError(where, f"must name one problem file (a path), got {parent!r}")
    chain = (*_chain, _identity(path))
    target = path.parent / parent
    if _identity(target) in chain:
        loop = " -> ".join([*(str(p) for p in chain[chain.index(_identity(target)):]),
                            str(_identity(target))])
        raise InputError(where, f"{parent!r} makes a loop: {loop}")
    if len(chain) > MAX_EXTENDS:
        raise InputError(where, f"the chain of `extends` is more than {MAX_EXTENDS} deep, "
                                "the most allowed (not a loop: every file in it differs)")
    inherited = read_problem_file(target, chain)
    inherited.pop("expect", None)
    return {**inherited, **data}


def csv_tables(data: dict) -> list[dict]:
    """The [workspace.poses] and [workspace.trajectory] tables that name a CSV file."""
    workspace = data.get("workspace")
    tables = [workspace.get(k) for k in ("poses", "trajectory")] if isinstance(
        workspace, dict) else []
    return [t for t in tables if isinstance(t, dict) and isinstance(t.get("file"), str)
            and t["file"]]


def read_text_file(path: Path, limit: int = MAX_FILE_BYTES, what: str = "problem file") -> str:
    """The text of the regular file at `path`, UTF-8, without a leading byte-order mark.

    Never blocks or reads without end: a FIFO, a device or a folder is refused before any
    byte is read (opened without blocking, then checked), and at most `limit` bytes are
    read. Raises `InputError` naming the path otherwise.
    """
    field = str(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)  # O_NONBLOCK: a FIFO opens at once, not when a writer does
    except FileNotFoundError:
        raise InputError(field, f"no such {what}") from None
    except OSError as exc:
        raise InputError(field, f"cannot open the {what} ({exc.strerror})") from None
    except ValueError:  # a NUL character in the path
        raise InputError(repr(str(path)), f"is not a valid path to a {what}") from None
    try:
        kind = file_kind(os.fstat(fd).st_mode)
        if kind:
            raise InputError(field, f"is {kind}, not a regular file: give a {what}")
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, limit + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise InputError(field, f"cannot read the {what} ({exc.strerror})") from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > limit:
        raise InputError(field, f"is larger than {_size(limit)}, the most a {what} may be")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(field, f"is not UTF-8 text (byte {data[exc.start]:#04x} at offset "
                                f"{exc.start}); save the {what} as UTF-8") from None
    return text.removeprefix("\ufeff")  # a byte-order mark some editors write


def _size(limit: int) -> str:
    return f"{limit // 2**20} MiB" if limit % 2**20 == 0 else f"{limit:,} bytes"


def _identity(path: Path) -> Path:
    """The file a path names, symbolic links and `..` resolved: a loop is the same file."""
    try:
        return path.resolve()
    except (OSError, RuntimeError, ValueError):  # a link loop, a NUL: read_text_file says
        return path.absolute()


def file_kind(mode: int) -> str:
    """'' for a regular file (`os.stat`'s st_mode), else what it is: "a folder", "a FIFO
    (named pipe)", "a character device", ..."""
    if stat.S_ISREG(mode):
        return ""
    kinds = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
             (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
             (stat.S_ISSOCK, "a socket"))
    return next((name for test, name in kinds if test(mode)), "an unknown kind of file")
