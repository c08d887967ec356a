import numpy as np
import pytest

from toldesign.model.bundled import bundled_problems
from toldesign.model.loader import load_problem

BUNDLED = sorted(bundled_problems())


@pytest.fixture(scope="session")
def problems():
    """Every bundled problem, loaded once."""
    return {name: load_problem(path) for name, path in bundled_problems().items()}


def random_configurations(robot, count, seed):
    lo, hi = robot.limits[:, 0], robot.limits[:, 1]
    return lo + (hi - lo) * np.random.default_rng(seed).random((count, robot.dof))
