"""The hostile user: generated and mutated problem files and mangled flags, through the CLI.

Every case must end with exit 0 or 1, or 2 with one line on stderr; never an internal
error (3), a traceback, a Python warning, a `nan` in an answer, or a hang (tests/fuzzing.py
says how cases are made and judged). A bounded number of examples here (derandomised, so CI
runs the same cases every time); `python scripts/fuzz.py --cases 10000` runs the large set.
Kernels run on CasADi's virtual machine (no C compiler per generated robot).
"""

import pytest
from fuzzing import cases, run
from hypothesis import HealthCheck, given, settings

from toldesign.app.cli import cli

EXAMPLES = 400


@pytest.fixture(autouse=True)
def _virtual_machine(monkeypatch, tmp_path):
    monkeypatch.setenv("TOLDESIGN_NO_COMPILE", "1")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                 HealthCheck.function_scoped_fixture])
@given(cases())
def test_every_case_ends_with_a_meaningful_exit(case):
    problem, _ = run(cli, case)
    assert problem is None, f"{problem}\nargs: {case[0]}\nfile:\n{case[1]['problem.toml']}"
