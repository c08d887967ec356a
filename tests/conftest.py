"""Fixtures. Shared test helpers (references, sample sets) live in tests/helpers.py."""

import os
from pathlib import Path

import pytest

from toldesign.model.bundled import bundled_problems
from toldesign.model.loader import load_problem


@pytest.fixture(scope="session")
def problems():
    """Every bundled problem, loaded once."""
    return {name: load_problem(path) for name, path in bundled_problems().items()}


@pytest.fixture(scope="session")
def figure_folder(tmp_path_factory, request):
    """Where the visual tests write their figures and screenshots, to look at: named in
    the run's summary ($TOLDESIGN_SCREENSHOT_DIR to choose it)."""
    chosen = os.environ.get("TOLDESIGN_SCREENSHOT_DIR")
    folder = Path(chosen) if chosen else tmp_path_factory.mktemp("figures")
    folder.mkdir(parents=True, exist_ok=True)
    request.config.stash[FIGURES] = folder
    return folder


FIGURES = pytest.StashKey[Path]()


def pytest_terminal_summary(terminalreporter, config):
    folder = config.stash.get(FIGURES, None)
    if folder is not None:
        terminalreporter.write_line(f"toldesign figures and screenshots: {folder}")
