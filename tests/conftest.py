"""Fixtures. Shared test helpers (references, sample sets) live in tests/helpers.py."""

import contextlib
import gc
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
def postgres():
    """One PostgreSQL for the session (tests/helpers.py's `postgres_server`): its URL
    without a database. Skipped where PostgreSQL or psycopg is missing, unless
    TOLDESIGN_REQUIRE_POSTGRES is set (.ci/run sets it where the binaries are): then a
    PostgreSQL that cannot be started fails the tests that need it."""
    import os

    from helpers import postgres_binaries, postgres_server

    required = bool(os.environ.get("TOLDESIGN_REQUIRE_POSTGRES"))
    try:
        import psycopg  # noqa: F401
    except ImportError:
        if required:
            raise
        pytest.skip("psycopg is not installed (the test extra has it)")
    if postgres_binaries() is None and not required:
        pytest.skip("no PostgreSQL binaries (apt-get install postgresql; .ci/run does)")
    with contextlib.ExitStack() as stack:
        try:
            url = stack.enter_context(postgres_server())
        except RuntimeError as exc:
            if required:
                raise
            pytest.skip(f"PostgreSQL did not start: {exc}")
        yield url


@pytest.fixture(scope="module", autouse=True)
def _garbage_collected_with_its_file():
    """Each test file's garbage collected at its end: an object left in a reference cycle
    (an unclosed socket of a server's test) otherwise warns whenever a later file, on the
    same xdist worker, happens to trigger a collection; the URDF fuzz counts any warning
    during a case as a finding, and failed on one in CI."""
    yield
    gc.collect()


# Where TOLDESIGN_REQUIRE_POSTGRES is set (.ci/run sets it where the binaries are), a test
# that needs PostgreSQL and was skipped all the same fails the session. Under pytest-xdist
# the workers collect and the controller sees only reports: the mark travels in the
# report's user_properties.
NEEDS_POSTGRES = ("needs", "postgres")
_skipped_postgres: list[str] = []


# The files that take the longest on one worker (a run on main, 2026-12-18, 574 s: test_prove
# 93 s, the wheel's install 84, test_optimality 60, test_check_proof 56, the geometric
# analyses 53, the service fuzz 49), started first: xdist hands out whole files (--dist
# loadfile) in collection order, and one of these drawn last leaves a worker running it
# alone at the end (the service fuzz did, for its last 49 s).
LONGEST_FIRST = ("tests/test_prove.py", "tests/test_wheel.py", "tests/test_optimality.py",
                 "tests/test_check_proof.py", "tests/test_geometric_analyses.py",
                 "tests/test_service_fuzz.py")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(rank)))
    for item in items:
        if "postgres" in getattr(item, "fixturenames", ()):
            item.user_properties.append(NEEDS_POSTGRES)


def pytest_runtest_logreport(report):
    needs = NEEDS_POSTGRES in [tuple(p) for p in report.user_properties]
    if report.skipped and needs and report.nodeid not in _skipped_postgres:
        _skipped_postgres.append(report.nodeid)


def _postgres_required() -> bool:
    import os

    return bool(os.environ.get("TOLDESIGN_REQUIRE_POSTGRES"))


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
    if _postgres_required() and _skipped_postgres:
        terminalreporter.write_line(
            f"FAILED: TOLDESIGN_REQUIRE_POSTGRES is set, and {len(_skipped_postgres)} "
            f"PostgreSQL test(s) were skipped: {', '.join(_skipped_postgres)}", red=True)


def pytest_sessionfinish(session, exitstatus):
    if _postgres_required() and _skipped_postgres:
        session.exitstatus = 1
