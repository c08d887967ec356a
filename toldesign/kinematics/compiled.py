"""Compile CasADi functions to one shared library with the system C compiler, cached on disk.

`load(functions)` generates C for the functions (`casadi.CodeGenerator`), compiles it once per
machine and loads each function back with `casadi.external`. The library is cached under
`$XDG_CACHE_HOME/toldesign` (else `~/.cache/toldesign`), named by a hash of the C source, the
compiler, its version and the flags, so a second run, or a robot with the same chain, loads it
without compiling. `load` returns None, and the caller evaluates in the CasADi VM instead, when
`TOLDESIGN_NO_COMPILE` is set (to anything but 0), when no compiler is found (`gcc`, else
`cc`), or when compiling or loading fails; and when `$CC` is set but does not run (`$CC`, if
set, is the one compiler tried). The last two issue a `Note` (a RuntimeWarning) that says
why: the command line prints it as one `toldesign: note:` line; nothing here prints.

Flags: `-O3` without `-ffast-math`, and `-ffp-contract=off`: no fused multiply-adds, so each
operation rounds as it does in the VM.
"""

import functools
import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

from ..errors import Note

__all__ = ["cache_dir", "compiler", "load"]

FLAGS = ("-O3", "-ffp-contract=off", "-fPIC", "-shared")
TIMEOUT = 120  # seconds for one compiler run
VM = "using the CasADi virtual machine instead (the same numbers, about half as fast)"


def load(functions: Sequence[ca.Function]) -> list[ca.Function] | None:
    """The functions compiled to C and loaded, in order; None where the VM must serve."""
    if os.environ.get("TOLDESIGN_NO_COMPILE", "") not in ("", "0"):
        return None
    cc = compiler()
    if cc is None:
        if os.environ.get("CC", "").strip():
            warnings.warn(f"could not compile kinematics to C: $CC ({os.environ['CC']!r}) "
                          f"is not found or its --version fails; {VM}", Note, stacklevel=2)
        return None
    generator = ca.CodeGenerator("toldesign.c")
    for f in functions:
        generator.add(f)
    source = generator.dump()
    key = hashlib.sha256("\0".join([source, *cc, _version(cc), *FLAGS]).encode()).hexdigest()
    library = cache_dir() / f"{key[:32]}.so"
    try:
        if not library.exists():
            build(source, library, cc)
        return [ca.external(f.name(), str(library)) for f in functions]
    except (OSError, RuntimeError, subprocess.SubprocessError) as error:
        warnings.warn(f"could not compile kinematics to C ({error}); {VM}", Note,
                      stacklevel=2)
        return None


def cache_dir() -> Path:
    root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(root) / "toldesign"


def compiler() -> tuple[str, ...] | None:
    """The C compiler's command line: $CC if set (None if it does not run: no other is
    tried in its place), else gcc, else cc; None if none runs."""
    try:
        command = tuple(shlex.split(os.environ.get("CC", "")))
    except ValueError:  # e.g. an unclosed quote: not a command line that runs
        return None
    for cc in (command,) if command else (("gcc",), ("cc",)):
        if shutil.which(cc[0]) and _version(cc):
            return cc
    return None


def build(source: str, library: Path, cc: Sequence[str]) -> None:
    """Compile C source to the shared library at `library`, atomically (concurrent runs may
    build the same library; the last rename wins, with identical content)."""
    library.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=library.parent, prefix="build-") as tmp:
        c_file, so_file = Path(tmp) / "kinematics.c", Path(tmp) / library.name
        c_file.write_text(source)
        run = subprocess.run([*cc, *FLAGS, str(c_file), "-o", str(so_file), "-lm"],
                             capture_output=True, text=True, timeout=TIMEOUT)
        if run.returncode != 0:  # its last lines, without the temporary folder's name
            message = (run.stderr or run.stdout).replace(tmp + os.sep, "")
            raise RuntimeError(f"{shlex.join(cc)} exited with {run.returncode}: "
                               + " | ".join(message.strip().splitlines()[-5:]))
        os.replace(so_file, library)


@functools.cache
def _version(cc: tuple[str, ...]) -> str:
    """The compiler's `--version` banner, '' if it does not run."""
    try:
        run = subprocess.run([*cc, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return ""
    return run.stdout.strip() if run.returncode == 0 else ""
