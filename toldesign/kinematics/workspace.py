"""Sampled joint configurations: the paper's Monte Carlo workspace, and quasi-random or grid.

Configurations are generated chunk by chunk, so that millions of them never sit in memory at
once; `sample` is the same sequence in one array.
"""

import math
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from ..errors import InputError

__all__ = ["CHUNK", "IN_MEMORY", "MAX_SAMPLES", "Method", "Sampler", "Workspace", "chunk_at",
           "chunks", "sample"]

Method = Literal["random", "sobol", "grid"]
MAX_SAMPLES = 100_000_000
CHUNK = 100_000
IN_MEMORY = 200_000  # larger workspaces are streamed chunk by chunk, never held whole


def sample(limits: np.ndarray, count: int, method: Method = "random", seed: int = 0) -> np.ndarray:
    """(M, N) configurations inside the joint box `limits` (N, 2), reproducible from `seed`."""
    return np.concatenate([Q for _, Q in chunks(limits, count, method, seed)])


def chunks(limits: np.ndarray, count: int, method: Method = "random", seed: int = 0,
           size: int = CHUNK) -> Iterator[tuple[int, np.ndarray]]:
    """(start index, configurations) in chunks of at most `size`: the sequence of `sample`.

    A workspace held in memory (at most IN_MEMORY random samples) is one stream of
    `default_rng(seed)`, as it always was. A streamed one is counter-based: chunk k of a
    random workspace comes from `default_rng([seed, k])`, of a Sobol one from the scrambled
    sequence fast-forwarded to k * size, of a grid from its indices, so that any chunk can be
    made alone, in any order, on any worker (`chunk_at`). Variables held at one value
    (limits [v, v]: geometric contributors) draw nothing: the joints get the samples they
    would get without them.
    """
    count = _checked(limits, count, method)
    if method == "random" and count <= IN_MEMORY:
        rng = np.random.default_rng(seed)
        moving = _moving(limits)
        for start in range(0, count, size):
            n = min(size, count - start)
            yield start, _inside(limits, moving, rng.random((n, len(moving))))
        return
    for start in range(0, count, size):
        yield start, chunk_at(limits, count, method, seed, start, size)


def chunk_at(limits: np.ndarray, count: int, method: Method, seed: int, start: int,
             size: int = CHUNK) -> np.ndarray:
    """The chunk of a streamed workspace that begins at `start` (a multiple of `size`),
    made alone: the same configurations `chunks` gives there."""
    count = _checked(limits, count, method)
    if start % size or not 0 <= start < count:
        raise InputError("start", f"must be a multiple of {size} below {count}, got {start}")
    n = min(size, count - start)
    moving = _moving(limits)
    dof = len(moving)
    if method == "random":
        unit = np.random.default_rng([seed, start // size]).random((n, dof))
    elif method == "sobol":
        from . import sobol  # with the compiled kernels' cache: imported when drawn

        unit = sobol.draw(dof, n, seed, start)
    else:
        per_axis = _per_axis(count, dof)
        index = np.arange(start, start + n)
        digits = np.stack([(index // per_axis ** (dof - 1 - k)) % per_axis
                           for k in range(dof)], axis=1)
        unit = np.linspace(0.0, 1.0, per_axis)[digits]
    return _inside(limits, moving, unit)


def _moving(limits: np.ndarray) -> np.ndarray:
    """The columns that vary: limits [v, v] hold a variable at v."""
    return np.flatnonzero(limits[:, 1] > limits[:, 0])


def _inside(limits: np.ndarray, moving: np.ndarray, unit: np.ndarray) -> np.ndarray:
    """Unit draws (n, len(moving)) placed in the joint box; held variables at their value."""
    if len(moving) == limits.shape[0]:  # the common case, exactly as it always was
        return limits[:, 0] + (limits[:, 1] - limits[:, 0]) * unit
    out = np.tile(limits[:, 0], (len(unit), 1))
    out[:, moving] = limits[moving, 0] + (limits[moving, 1] - limits[moving, 0]) * unit
    return out


def _checked(limits: np.ndarray, count: int, method: str) -> int:
    """The count a method really draws (a grid: floor(count^(1/N))^N), once checked."""
    if not 1 <= count <= MAX_SAMPLES:
        raise InputError("workspace.samples", f"must be between 1 and {MAX_SAMPLES:,}, got {count}")
    if method not in ("random", "sobol", "grid"):
        raise InputError("workspace.method",
                         f"unknown method {method!r}; use random, sobol or grid")
    if method == "grid":
        return _grid_size(limits, count)
    return count


def _grid_size(limits: np.ndarray, count: int) -> int:
    """floor(count^(1/n))^n configurations for the n joints that move."""
    moving = len(_moving(limits))
    return _per_axis(count, moving) ** moving


@dataclass(frozen=True)
class Sampler:
    """A workspace regenerated chunk by chunk: the same configurations as `sample`."""

    limits: np.ndarray
    count: int
    method: Method = "random"
    seed: int = 0
    chunk: int = CHUNK
    part: tuple[int, int] = (0, 1)  # (k, n): only chunks k, k + n, k + 2n, ... (`parts`)

    def parts(self, count: int) -> list["Sampler"]:
        """The workspace split into `count` samplers of every count-th chunk: together they
        hold each chunk once, each made alone (counter-based), as on another machine."""
        if not self.counter_based:
            raise InputError("workspace", "an in-memory random workspace is one stream: "
                                          "only a streamed or Sobol or grid one splits")
        return [replace(self, part=(k, count)) for k in range(count)]

    @property
    def size(self) -> int:
        """How many configurations there are: for a grid, floor(count^(1/N))^N."""
        if self.method == "grid":
            return _grid_size(self.limits, self.count)
        return self.count

    @property
    def counter_based(self) -> bool:
        """Whether each chunk can be made alone (`chunk_at`): all but an in-memory random
        workspace, which is one stream."""
        return not (self.method == "random" and self.count <= IN_MEMORY)

    unit = "configurations"  # what `size` and `weight` count

    def starts(self) -> range:
        """Where the chunks begin (of this part only)."""
        k, n = self.part
        return range(k * self.chunk, self.size, n * self.chunk)

    def weight(self, start: int) -> int:
        """How many of `size` the chunk at `start` holds (what progress counts)."""
        return min(self.chunk, self.size - start)

    def chunks(self) -> Iterator[tuple[int, np.ndarray]]:
        return chunks(self.limits, self.count, self.method, self.seed, self.chunk)

    def chunk_at(self, start: int) -> np.ndarray:
        """The chunk beginning at `start`, made alone (streamed workspaces: counter-based)."""
        return chunk_at(self.limits, self.count, self.method, self.seed, start, self.chunk)

    def sample(self) -> np.ndarray:
        return sample(self.limits, self.count, self.method, self.seed)


@dataclass(frozen=True)
class Workspace:
    """Where the envelopes must hold: sampled configurations inside the joint limits, or a list.

    `samples` configurations drawn by `method` from `seed`, or an explicit list
    (`configurations`, (M, N) SI); build one with `random`, `sobol`, `grid` or `listed`. A
    sampled workspace knows no robot: `sampler(limits)` draws it inside a joint box, the same
    configurations on every call; a `Problem` streams more than 200 000 (up to 1e8).

    Parameters
    ----------
    samples : int, default 500
        1 to 1e8; None for listed configurations.
    method : {"random", "sobol", "grid"}, default "random"
    seed : int, default 0
        A whole number >= 0.
    configurations : ndarray, optional
        (M, N) in m / rad; use `listed`.

    Raises
    ------
    InputError
        Samples out of range, an unknown method, a negative or non-integer seed.

    Examples
    --------
    >>> Workspace.random(500, seed=1987)  # the paper's 500 Monte Carlo configurations
    Workspace(samples=500, method='random', seed=1987, configurations=None)
    """

    samples: int | None = 500
    method: Method = "random"
    seed: int = 0
    configurations: np.ndarray | None = None

    def __post_init__(self):
        if self.configurations is None:
            if not isinstance(self.samples, int) or not 1 <= self.samples <= MAX_SAMPLES:
                raise InputError("samples", f"must be between 1 and {MAX_SAMPLES:,}, "
                                            f"got {self.samples!r}")
            if self.method not in ("random", "sobol", "grid"):
                raise InputError("method", f"unknown method {self.method!r}; use random, "
                                           "sobol or grid")
            if not isinstance(self.seed, int) or self.seed < 0:
                raise InputError("seed", f"must be a whole number >= 0, got {self.seed!r}")

    @classmethod
    def random(cls, samples: int, seed: int = 0) -> "Workspace":
        """Uniform random configurations (the paper's Monte Carlo workspace), from `seed`.

        Drawn by numpy ``default_rng(seed)`` inside the joint box, uniformly per joint.

        >>> import numpy as np
        >>> box = np.array([[0.0, 1.0], [-0.5, 0.5]])  # (N, 2) limits
        >>> Q = Workspace.random(100, seed=1).sampler(box).sample()
        >>> Q.shape, bool((Q >= box[:, 0]).all() and (Q <= box[:, 1]).all())
        ((100, 2), True)
        """
        return cls(samples, "random", seed)

    @classmethod
    def sobol(cls, samples: int, seed: int = 0) -> "Workspace":
        """A scrambled Sobol sequence (scipy ``qmc.Sobol``): more even than random samples.

        >>> import numpy as np
        >>> Q = Workspace.sobol(256, seed=1).sampler(np.array([[0.0, 1.0]])).sample()
        >>> int(np.histogram(Q, bins=4, range=(0, 1))[0].min())  # 2^8-point net: 64 per quarter
        64
        """
        return cls(samples, "sobol", seed)

    @classmethod
    def grid(cls, samples: int) -> "Workspace":
        """A full grid of n = floor(samples^(1/N)) values per joint, end points included: n^N.

        >>> import numpy as np
        >>> box = np.array([[0.0, 1.0], [0.0, 1.0]])
        >>> Workspace.grid(10).sampler(box).size  # floor(sqrt(10)) = 3, 3 ** 2
        9
        """
        return cls(samples, "grid", 0)

    @classmethod
    def listed(cls, configurations) -> "Workspace":
        """Exactly these configurations, (M, N) in SI (m, rad); one row (N,) is (1, N).

        Raises `InputError` for an empty array or a non-finite value.

        >>> Workspace.listed([[0.0, 0.0], [0.1, 0.2]]).configurations.shape
        (2, 2)
        """
        Q = np.atleast_2d(np.asarray(configurations, dtype=float))
        if Q.ndim != 2 or not len(Q) or not np.all(np.isfinite(Q)):
            raise InputError("configurations", "give a non-empty (M, N) array of finite values")
        return cls(None, "random", 0, Q)

    def check(self, dof: int, field: str = "workspace.samples") -> None:
        """Raise `InputError` naming `field` if this sampling cannot cover `dof` joints: a
        grid needs at least 2 values per joint, 2**dof samples."""
        if self.configurations is None and self.method == "grid":
            _per_axis(self.samples, dof, field)

    def sampler(self, limits: np.ndarray) -> "Sampler":
        """The sampled configurations inside `limits` (N, 2), regenerated chunk by chunk."""
        return Sampler(limits, self.samples, self.method, self.seed)

    def with_samples(self, count: int) -> "Workspace":
        """The same sampling with `count` configurations."""
        if self.configurations is not None:
            raise InputError("samples", "the workspace lists its configurations explicitly")
        return Workspace(count, self.method, self.seed)


def _per_axis(count: int, dof: int, field: str = "workspace.samples") -> int:
    per_axis = math.floor(count ** (1.0 / dof) + 1e-9)
    if per_axis < 2:
        raise InputError(field, f"a grid over {dof} joints needs at least "
                                f"2**{dof} = {2 ** dof} samples, got {count}")
    return per_axis
