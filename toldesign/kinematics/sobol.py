"""Scrambled Sobol points (scipy's `qmc.Sobol`), small draws kept in the kernel cache.

scipy's Sobol engine lives in scipy.stats, whose import takes 0.6 s and more (every
distribution is built on import): most of a small solve's start-up, and of every worker that
samples a Sobol workspace. A draw of at most CACHED points (a problem's workspace, a set of
IK starts) is therefore stored once, as .npy, under the library cache (`compiled.cache_dir`,
named by a hash of scipy's version and the draw's dimension, seed, start and count; evicted
with the libraries, least recently used first, and cleared with them) and read back in a
millisecond. A file that cannot be read or is not the draw it names is drawn again and
replaced. Larger draws (streamed workspaces) are drawn each time: they dwarf the import.
"""

import hashlib
import os
import tempfile
import warnings

import numpy as np

from . import compiled

__all__ = ["CACHED", "draw"]

CACHED = 20_000  # draws of at most this many points are kept on disk


def draw(dimension: int, count: int, seed: int, start: int = 0) -> np.ndarray:
    """Points start .. start + count - 1 of the scrambled Sobol sequence in [0, 1)^dimension
    seeded by `seed`, (count, dimension): `qmc.Sobol(dimension, scramble=True, seed=seed)`
    fast-forwarded to `start`, the same numbers whether read from the cache or drawn."""
    if count > CACHED:
        return _drawn(dimension, count, seed, start)
    import scipy

    key = hashlib.sha256(repr((scipy.__version__, dimension, count, seed, start)).encode())
    path = compiled.cache_dir() / f"sobol-{key.hexdigest()[:32]}.npy"
    try:
        unit = np.load(path, allow_pickle=False)
        if unit.shape == (count, dimension) and unit.dtype == float:
            os.utime(path)  # used now: the last to be evicted
            return unit
    except (OSError, ValueError, EOFError):  # absent, or not a draw: drawn again below
        pass
    unit = _drawn(dimension, count, seed, start)
    _store(unit, path)
    return unit


def _drawn(dimension: int, count: int, seed: int, start: int) -> np.ndarray:
    from scipy.stats import qmc

    engine = qmc.Sobol(d=dimension, scramble=True, seed=seed)
    with warnings.catch_warnings():  # a count that is no power of two is fine here
        warnings.simplefilter("ignore", UserWarning)
        if start:
            engine.fast_forward(start)
        return engine.random(count)


def _store(unit: np.ndarray, path) -> None:
    """Write atomically (concurrent runs may store the same draw: the last rename wins);
    a cache that cannot be written costs only the next run's draw."""
    temporary = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix="draw-", suffix=".tmp",
                                         delete=False) as handle:
            temporary = handle.name
            np.save(handle, unit, allow_pickle=False)
        os.replace(temporary, path)
        compiled.evict(keep=path)
    except OSError:
        if temporary is not None and os.path.exists(temporary):
            os.unlink(temporary)
