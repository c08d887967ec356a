"""Compile CasADi functions to one shared library with the system C compiler, cached on disk.

`load(functions)` generates C for the functions (`casadi.CodeGenerator`), adds to each a loop
over a batch (`NAME_batch(in, out, count)`: configuration i reads `in + i * nnz_in` and writes
`out + i * nnz_out`), compiles it once per machine and loads it with `ctypes`. A ctypes call
releases the GIL, so threads evaluate disjoint parts of one batch on all cores at once (each
call has its own work arrays: CasADi's generated SX code keeps no other state). Callers may
add C of their own (`source`, e.g. a fused loop over two functions). The library is cached under
`$XDG_CACHE_HOME/toldesign` (else `~/.cache/toldesign`), named by a hash of the C source, the
compiler, its version and the flags, so a second run, or a robot with the same chain, loads it
without compiling. `load` returns None, and the caller evaluates in the CasADi VM instead, when
`TOLDESIGN_NO_COMPILE` is set (to anything but 0), when no compiler is found (`gcc`, else
`cc`), or when compiling or loading fails; and when `$CC` is set but does not run (`$CC`, if
set, is the one compiler tried). The last two issue a `Note` (a RuntimeWarning) that says
why: the command line prints it as one `toldesign: note:` line; nothing here prints.

Flags: `-O3` without `-ffast-math`, and `-ffp-contract=off`: no fused multiply-adds, so each
operation rounds as it does in the VM. Symbols are hidden but for the entry points
(`CASADI_SYMBOL_EXPORT`), and those cannot be interposed: the library's functions call each
other (CasADi's helpers, the functions the loops call) directly, inlined where the compiler
likes, rather than through the symbol table; measured about twice as fast.
"""

import ctypes
import functools
import hashlib
import math
import os
import shlex
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import InputError, Note

__all__ = ["Batch", "CacheState", "Library", "cache_dir", "cache_limit", "cache_state",
           "clear_cache", "compiler", "load"]

FLAGS = ("-O3", "-ffp-contract=off", "-fvisibility=hidden", "-DGCC_HASCLASSVISIBILITY",
         "-fno-semantic-interposition", "-fPIC", "-shared")
CACHE_MB = 256  # default cap of the library cache ($TOLDESIGN_CACHE_MB), least recently used out
TIMEOUT = 120  # seconds for one compiler run
VM = "using the CasADi virtual machine instead (the same numbers, several times slower)"


class Batch:
    """`f` compiled over batches: `batch(X, out)` evaluates f at each row of X (count, nnz_in)
    into the rows of out (count, nnz_out), both C-contiguous float64, the GIL released."""

    def __init__(self, entry, f: ca.Function):
        self._entry, self.inputs, self.outputs = entry, f.nnz_in(0), f.nnz_out(0)
        entry.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_longlong]
        entry.restype = ctypes.c_int

    def __call__(self, X: np.ndarray, out: np.ndarray) -> None:
        count = len(X)
        for array, size in ((X, self.inputs), (out, self.outputs)):
            if (array.dtype != np.float64 or not array.flags.c_contiguous
                    or array.size != count * size):  # the loop would read or write past it
                raise ValueError(f"a batch needs C-contiguous float64 ({count}, {size}) "
                                 f"arrays, got {array.dtype} {array.shape}")
        if self._entry(X.ctypes.data, out.ctypes.data, count):
            raise MemoryError("a compiled kernel found no memory for its work arrays")


@dataclass(frozen=True)
class Library:
    """A loaded library: each function's `Batch` by name, and the raw `ctypes` handle."""

    batches: dict[str, Batch]
    handle: ctypes.CDLL


def load(functions: Sequence[ca.Function], source: str = "",
         instead: str = VM) -> Library | None:
    """The functions compiled to C with their batch loops (and `source` appended) and loaded;
    None where the caller must do without (`instead`: what a note says it does then)."""
    if os.environ.get("TOLDESIGN_NO_COMPILE", "") not in ("", "0"):
        return None
    cache_limit()  # a bad cap is refused whether or not this load builds (and evicts)
    cc = compiler()
    if cc is None:
        if os.environ.get("CC", "").strip():
            warnings.warn(f"could not compile kinematics to C: $CC ({os.environ['CC']!r}) "
                          f"is not found or its --version fails; {instead}", Note, stacklevel=2)
        return None
    generator = ca.CodeGenerator("toldesign.c")
    for f in functions:
        generator.add(f)
    source = (generator.dump() + "\n#include <stdlib.h>\n"
              + "".join(batch_loop(f) for f in functions) + source)
    key = hashlib.sha256("\0".join([source, *cc, _version(cc), *FLAGS]).encode()).hexdigest()
    library = cache_dir() / f"{key[:32]}.so"
    try:
        if library.exists():
            os.utime(library)  # used now: the last to be evicted
        else:
            build(source, library, cc)
            evict(keep=library)
        handle = ctypes.CDLL(str(library))
        return Library({f.name(): Batch(getattr(handle, f"{f.name()}_batch"), f)
                        for f in functions}, handle)
    except (OSError, RuntimeError, AttributeError, subprocess.SubprocessError) as error:
        warnings.warn(f"could not compile kinematics to C ({error}); {instead}", Note,
                      stacklevel=2)
        return None


def work_arrays(f: ca.Function, prefix: str) -> str:
    """C declarations of f's argument, result and work arrays (the real work on the heap:
    a thread's stack is small), named prefix_arg, prefix_res, prefix_iw, prefix_w; the
    caller checks prefix_w and frees it."""
    return (f"  const casadi_real* {prefix}_arg[{max(f.sz_arg(), 1)}] = {{0}};\n"
            f"  casadi_real* {prefix}_res[{max(f.sz_res(), 1)}] = {{0}};\n"
            f"  casadi_int {prefix}_iw[{max(f.sz_iw(), 1)}];\n"
            f"  casadi_real* {prefix}_w = malloc({max(f.sz_w(), 1)} * sizeof(casadi_real));\n")


def batch_loop(f: ca.Function) -> str:
    """C of `NAME_batch(in, out, count)`: f at each of `count` packed inputs."""
    name, n_in, n_out = f.name(), f.nnz_in(0), f.nnz_out(0)
    return f"""
CASADI_SYMBOL_EXPORT int {name}_batch(const casadi_real* in, casadi_real* out,
                                      long long count) {{
{work_arrays(f, "f")}  if (!f_w) return 1;
  int status = 0;
  for (long long i = 0; i < count && !status; ++i) {{
    f_arg[0] = in + i * {n_in};
    f_res[0] = out + i * {n_out};
    status = {name}(f_arg, f_res, f_iw, f_w, 0);
  }}
  free(f_w);
  return status;
}}
"""


def cache_dir() -> Path:
    root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(root) / "toldesign"


def cache_limit() -> int:
    """The cache's cap in bytes: $TOLDESIGN_CACHE_MB megabytes (default CACHE_MB); a value
    that is not a finite number >= 0 is refused (`InputError` naming the variable)."""
    text = os.environ.get("TOLDESIGN_CACHE_MB", "")
    if not text.strip():
        return CACHE_MB * 2**20
    try:
        megabytes = float(text)
    except ValueError:
        megabytes = math.nan
    if not (math.isfinite(megabytes) and megabytes >= 0):
        raise InputError("TOLDESIGN_CACHE_MB", f"must be a finite number of megabytes >= 0 "
                                               f"(the cache's cap: kernels and Sobol draws), "
                                               f"got {text!r}")
    return int(megabytes * 2**20)


@dataclass(frozen=True)
class CacheState:
    """What the cache holds: its folder, its files (newest use first) and their bytes: the
    compiled libraries (.so) and the Sobol draws (.npy, `sobol`)."""

    folder: Path
    entries: list[tuple[Path, int, float]]  # (path, bytes, last used, epoch seconds)
    limit: int

    @property
    def libraries(self) -> list[tuple[Path, int, float]]:
        return [e for e in self.entries if e[0].suffix == ".so"]

    @property
    def draws(self) -> list[tuple[Path, int, float]]:
        return [e for e in self.entries if e[0].suffix == ".npy"]

    @property
    def size(self) -> int:
        return sum(size for _, size, _ in self.entries)

    def to_dict(self) -> dict:
        return {"folder": str(self.folder), "libraries": len(self.libraries),
                "draws": len(self.draws), "bytes": self.size, "limit_bytes": self.limit,
                "entries": [{"file": p.name, "bytes": b, "last_used": t}
                            for p, b, t in self.entries]}


def cache_state() -> CacheState:
    folder = cache_dir()
    entries = []
    files = [*folder.glob("*.so"), *folder.glob("*.npy")] if folder.is_dir() else []
    for path in files:
        try:
            info = path.stat()
        except OSError:  # removed meanwhile by another process
            continue
        entries.append((path, info.st_size, info.st_mtime))
    entries.sort(key=lambda e: e[2], reverse=True)
    return CacheState(folder, entries, cache_limit())


def evict(keep: Path | None = None) -> list[Path]:
    """Remove the least recently used files until the cache fits its cap (never `keep`,
    the one just stored); what was removed."""
    state = cache_state()
    total, removed = state.size, []
    for path, size, _ in reversed(state.entries):  # oldest first
        if total <= state.limit:
            break
        if path == keep:
            continue
        try:
            path.unlink()
        except OSError:
            continue
        total -= size
        removed.append(path)
    return removed


def clear_cache() -> int:
    """Remove every cached file (libraries and draws); how many."""
    count = 0
    for path, _, _ in cache_state().entries:
        try:
            path.unlink()
            count += 1
        except OSError:
            pass
    return count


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
