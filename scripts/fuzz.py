"""The large fuzz run, by hand: `python scripts/fuzz.py [--cases 10000] [--seed 0]`.

Draws cases from tests/fuzzing.py (generated and mutated problem files, mangled flags) or,
with `--urdf`, tests/fuzzing_urdf.py (mutated URDFs, each held to what it must give), runs
each through the command line in-process on CasADi's virtual machine, and reports how many
ended with each exit code, and every finding (an internal error, a traceback, a warning, a
nan in an answer, a hang, an answer other than the one the case must give) with the case
that caused it. Exits 1 if any.
"""

import argparse
import collections
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--urdf", action="store_true",
                        help="Only cases that read a mutated URDF (tests/fuzzing_urdf.py).")
    parser.add_argument("--limit", type=float, default=None,
                        help="Seconds a case may take before it is a hang (default: "
                             "fuzzing.LIMIT, 30; a certified solve on the VM of a loaded "
                             "machine can take longer)")
    options = parser.parse_args()
    os.environ["TOLDESIGN_NO_COMPILE"] = "1"
    os.environ["XDG_CACHE_HOME"] = tempfile.mkdtemp()
    import fuzzing
    from fuzzing import cases, run
    from fuzzing_urdf import urdf_cases

    if options.limit is not None:
        fuzzing.LIMIT = options.limit
    from hypothesis import HealthCheck, given, settings
    from hypothesis import seed as hypothesis_seed

    from toldesign.app.cli import cli

    codes, findings = collections.Counter(), []
    start = time.perf_counter()

    @hypothesis_seed(options.seed)
    @settings(max_examples=options.cases, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(urdf_cases() if options.urdf else cases())
    def one(case):
        problem, code = run(cli, case)
        codes[code] += 1
        if problem is not None:
            findings.append((problem, case))
        done = sum(codes.values())
        if done % 500 == 0:
            print(f"{done:,} cases, {len(findings)} findings, "
                  f"{time.perf_counter() - start:.0f} s", file=sys.stderr)

    one()
    done = sum(codes.values())
    exits = ", ".join(f"exit {c}: {n:,}" for c, n in sorted(codes.items(), key=str))
    print(f"{done:,} cases in {time.perf_counter() - start:.0f} s ({exits}); "
          f"findings: {len(findings)}")
    for problem, (args, files, _) in findings[:50]:
        print(f"- {problem}\n  args: {args}")
        for name, text in files.items():
            print(f"  {name}: {text!r}")
    raise SystemExit(1 if findings else 0)


if __name__ == "__main__":
    main()
