"""Sampled joint configurations: the paper's Monte Carlo workspace, and quasi-random or grid."""

import math
import warnings
from typing import Literal

import numpy as np

from .errors import InputError

Method = Literal["random", "sobol", "grid"]
MAX_SAMPLES = 10_000_000


def sample(limits: np.ndarray, count: int, method: Method = "random", seed: int = 0) -> np.ndarray:
    """(M, N) configurations inside the joint box `limits` (N, 2), reproducible from `seed`."""
    if not 1 <= count <= MAX_SAMPLES:
        raise InputError("workspace.samples", f"must be between 1 and {MAX_SAMPLES:,}, got {count}")
    lower, upper = limits[:, 0], limits[:, 1]
    dof = limits.shape[0]
    if method == "random":
        unit = np.random.default_rng(seed).random((count, dof))
    elif method == "sobol":
        from scipy.stats import qmc

        with warnings.catch_warnings():  # a count that is no power of two is fine here
            warnings.simplefilter("ignore", UserWarning)
            unit = qmc.Sobol(d=dof, scramble=True, seed=seed).random(count)
    elif method == "grid":
        per_axis = math.floor(count ** (1.0 / dof) + 1e-9)
        if per_axis < 2:
            raise InputError("workspace.samples", f"a grid over {dof} joints needs at least "
                                                  f"2**{dof} = {2 ** dof} samples, got {count}")
        axes = [np.linspace(0.0, 1.0, per_axis)] * dof
        unit = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dof)
    else:
        raise InputError("workspace.method",
                         f"unknown method {method!r}; use random, sobol or grid")
    return lower + (upper - lower) * unit
