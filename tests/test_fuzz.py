"""The hostile user: generated and mutated problem files and mangled flags, through the CLI.

Every case must end with exit 0 or 1, or 2 with one line on stderr; never an internal
error (3), a traceback, a Python warning, a `nan` in an answer, or a hang (tests/fuzzing.py
says how cases are made and judged). A bounded number of examples here (derandomised, so CI
runs the same cases every time), of problem files and of URDFs (tests/fuzzing_urdf.py);
`python scripts/fuzz.py --cases 10000` (and `--urdf`) runs the large set.
Kernels run on CasADi's virtual machine (no C compiler per generated robot).
"""

import pytest
from fuzzing import cases, run
from fuzzing_urdf import urdf_cases
from hypothesis import HealthCheck, given, settings

from toldesign.app.cli import cli

EXAMPLES = 400
URDF_EXAMPLES = 150  # issue 20's URDF mutations, each held to what it must give


@pytest.fixture(autouse=True)
def _virtual_machine(monkeypatch, tmp_path):
    monkeypatch.setenv("TOLDESIGN_NO_COMPILE", "1")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                 HealthCheck.function_scoped_fixture])
@given(cases())
@pytest.mark.slow
def test_every_case_ends_with_a_meaningful_exit(case):
    problem, _ = run(cli, case)
    assert problem is None, f"{problem}\nargs: {case[0]}\nfile:\n{case[1]['problem.toml']}"


@settings(max_examples=URDF_EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                 HealthCheck.function_scoped_fixture])
@given(urdf_cases())
@pytest.mark.slow
def test_every_urdf_case_is_read_one_way(case):
    """A mutated URDF is answered as its unmutated twin where the mutation keeps the answer,
    refused where it makes no tree, no direction or no robot's size, and never fails."""
    problem, _ = run(cli, case)
    assert problem is None, f"{problem}\nargs: {case[0]}\nfiles: {case[1]}"
