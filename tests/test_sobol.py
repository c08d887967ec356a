"""Small Sobol draws come from the cache (issue 20, item 4): the very numbers scipy's engine
draws, read back without importing scipy.stats; a damaged file is drawn again; the cache
command counts, evicts and clears draws with the libraries."""

import subprocess
import sys
import warnings

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.stats import qmc

from toldesign.app.cli import cli
from toldesign.kinematics import compiled, sobol


def scipys(dimension, count, seed, start=0):
    """The reference: scipy's engine, fast-forwarded by itself."""
    engine = qmc.Sobol(d=dimension, scramble=True, seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        if start:  # scipy refuses a fast-forward by 0
            engine.fast_forward(start)
        return engine.random(count)


@pytest.fixture
def cache(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("TOLDESIGN_CACHE_MB", raising=False)
    return tmp_path / "toldesign"


@pytest.mark.parametrize("dimension, count, seed, start", [
    (6, 2000, 0, 0), (3, 256, 7, 0), (7, 1000, 1, 4096), (1, 1, 0, 0)])
def test_a_draw_is_scipys_whether_drawn_or_read(cache, dimension, count, seed, start):
    expected = scipys(dimension, count, seed, start)
    first = sobol.draw(dimension, count, seed, start)
    assert len(compiled.cache_state().draws) == 1
    again = sobol.draw(dimension, count, seed, start)
    assert np.array_equal(first, expected) and np.array_equal(again, expected)


def test_draws_that_differ_in_anything_are_different_files(cache):
    for args in [(6, 100, 0, 0), (6, 100, 1, 0), (6, 101, 0, 0), (5, 100, 0, 0),
                 (6, 100, 0, 128)]:
        assert np.array_equal(sobol.draw(*args), scipys(*args))
    assert len(compiled.cache_state().draws) == 5


@pytest.mark.parametrize("damage", [b"", b"not an array", "shape"])
def test_a_damaged_draw_is_drawn_again_and_replaced(cache, damage):
    sobol.draw(4, 300, 2)
    ((path, _, _),) = compiled.cache_state().draws
    if damage == "shape":
        np.save(path, np.zeros((299, 4)))
    else:
        path.write_bytes(damage)
    assert np.array_equal(sobol.draw(4, 300, 2), scipys(4, 300, 2))
    assert np.array_equal(np.load(path), scipys(4, 300, 2))


def test_a_large_draw_is_not_stored(cache):
    count = sobol.CACHED + 1
    assert np.array_equal(sobol.draw(2, count, 0), scipys(2, count, 0))
    assert compiled.cache_state().draws == []


def test_an_unwritable_cache_costs_only_the_draw(cache):
    cache.parent.mkdir(exist_ok=True)
    cache.write_text("a file where the folder would be")
    assert np.array_equal(sobol.draw(3, 50, 0), scipys(3, 50, 0))


def test_the_cache_command_counts_evicts_and_clears_draws(cache, monkeypatch):
    sobol.draw(6, 2000, 0)
    shown = CliRunner().invoke(cli, ["cache"])
    assert shown.exit_code == 0 and "0 libraries, 1 Sobol draws" in shown.stdout
    ((kept, size, _),) = compiled.cache_state().draws
    monkeypatch.setenv("TOLDESIGN_CACHE_MB", str(1.5 * size / 2**20))  # one fits
    sobol.draw(6, 2000, 1)
    ((path, _, _),) = compiled.cache_state().draws
    assert path != kept  # the older draw went
    cleared = CliRunner().invoke(cli, ["cache", "--clear"])
    assert cleared.exit_code == 0 and "removed 1 files" in cleared.stderr
    assert compiled.cache_state().entries == []


@pytest.mark.slow
def test_a_warm_solve_of_a_sobol_problem_does_not_import_scipy_stats(cache):
    """The point of the cache: scipy.stats (0.6 s of imports) stays out of a warm solve."""
    script = ("import sys; from toldesign.model.loader import load_problem; "
              "p = load_problem('puma560').with_samples(500); p.solve('worst-case'); "
              "print('scipy.stats' in sys.modules)")
    env = {"XDG_CACHE_HOME": str(cache.parent), "PATH": "/usr/bin:/bin"}
    runs = [subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                           env=env, timeout=300) for _ in range(2)]
    assert [r.stdout.strip() for r in runs] == ["True", "False"], runs[-1].stderr
