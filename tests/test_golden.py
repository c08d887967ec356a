"""Every command of tests/golden/commands.txt prints what it printed when recorded.

Text exactly; JSON numbers to a relative 1e-9 (the same computation, possibly summed in
another order), except an optimality certificate's residuals (feasibility, stationarity,
complementarity: an interior-point solver's round-off, 1e-13 one day and 3e-13 the next),
which must stay within the certificate's own tolerance as recorded (its `tolerance`); the
files a command writes by name. Recorded with `python scripts/golden.py record` before the
package was reorganised: a change here is a change users see.
"""

import importlib.util
import json
import math
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("golden", ROOT / "scripts" / "golden.py")
golden = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(golden)

RECORDED = json.loads(golden.OUTPUTS.read_text())
RELATIVE = 1e-9
RESIDUALS = ("feasibility", "stationarity", "complementarity")  # of a `.certificate`


def close(new, old, where: str = "") -> list[str]:
    """Differences between two parsed JSON values, numbers to RELATIVE."""
    if isinstance(old, dict) and isinstance(new, dict):
        if new.keys() != old.keys():
            return [f"{where}: keys {sorted(new)} != {sorted(old)}"]
        if where.endswith(".certificate"):  # residuals: within the recorded tolerance
            limit = old["tolerance"]
            out = [f"{where}.{k}: {new[k]!r} over {limit}" for k in RESIDUALS
                   if not abs(new[k]) <= limit]
            return out + [d for k in old if k not in RESIDUALS
                          for d in close(new[k], old[k], f"{where}.{k}")]
        return [d for k in old for d in close(new[k], old[k], f"{where}.{k}")]
    if isinstance(old, list) and isinstance(new, list):
        if len(new) != len(old):
            return [f"{where}: length {len(new)} != {len(old)}"]
        return [d for i, (a, b) in enumerate(zip(new, old, strict=True))
                for d in close(a, b, f"{where}[{i}]")]
    numbers = (int, float)
    if (isinstance(old, numbers) and isinstance(new, numbers) and not isinstance(old, bool)
            and not isinstance(new, bool)):
        if math.isclose(new, old, rel_tol=RELATIVE, abs_tol=1e-300):
            return []
        return [f"{where}: {new!r} != {old!r}"]
    return [] if new == old else [f"{where}: {new!r} != {old!r}"]


@pytest.fixture(scope="module")
def cli():
    from toldesign.app.cli import cli

    return cli


def _marked(name: str):
    """Certified and statistical solves and the reproduced figures take seconds each (most
    of this file's time): marked slow."""
    slow = "certify" in name or "statistical" in name or name == "reproduce-figures"
    return pytest.param(name, marks=pytest.mark.slow) if slow else name


@pytest.mark.parametrize("name", [_marked(name) for name in golden.commands()])
def test_output_unchanged(name, cli, monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")
    args = golden.commands()[name]
    assert name in RECORDED, f"{name} has no recorded output: run scripts/golden.py record"
    old = RECORDED[name]
    assert old["args"] == args, f"{name}: the command changed since it was recorded"
    new = golden.run(cli, args)
    assert new["exit_code"] == old["exit_code"]
    assert new["stderr"] == old["stderr"]
    assert new["files"] == old["files"]
    if "--json" in args and old["exit_code"] in (0, 1):
        assert close(json.loads(new["stdout"]), json.loads(old["stdout"])) == []
    else:
        assert new["stdout"] == old["stdout"]
