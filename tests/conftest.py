"""Fixtures. Shared test helpers (references, sample sets) live in tests/helpers.py."""

import pytest

from toldesign.model.bundled import bundled_problems
from toldesign.model.loader import load_problem


@pytest.fixture(scope="session")
def problems():
    """Every bundled problem, loaded once."""
    return {name: load_problem(path) for name, path in bundled_problems().items()}
