"""Fixtures. Shared test helpers (references, sample sets) live in tests/helpers.py."""

import contextlib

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
