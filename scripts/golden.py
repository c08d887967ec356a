"""Golden outputs of the command line: record them, or compare the current code with them.

`python scripts/golden.py record [NAME ...]` runs every command of tests/golden/commands.txt
(or only those named, keeping the others' records) in-process and writes what it printed
(stdout, stderr, exit code) to tests/golden/outputs.json;
tests/test_golden.py runs the same commands and compares: text exactly, JSON numbers to a
relative 1e-9. Record only when an output is meant to change, and say which in the commit.
Each line of commands.txt is `name: arguments` (shell words); `#` starts a comment.
"""

import json
import os
import shlex
import sys
import tempfile
from pathlib import Path

from click.testing import CliRunner

HERE = Path(__file__).resolve().parent.parent / "tests" / "golden"
COMMANDS = HERE / "commands.txt"
OUTPUTS = HERE / "outputs.json"


def commands() -> dict[str, list[str]]:
    """name -> arguments, in file order."""
    out = {}
    for line in COMMANDS.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, _, args = line.partition(":")
        if name.strip() in out:
            raise SystemExit(f"{COMMANDS}: {name.strip()!r} is given twice")
        out[name.strip()] = shlex.split(args)
    return out


def run(cli, args: list[str]) -> dict:
    """The command's stdout, stderr and exit code, run in a fresh temporary folder (so that
    the files it writes, e.g. --out fig.png, land there and their names stay the same)."""
    runner = CliRunner()
    with tempfile.TemporaryDirectory() as folder:
        cwd = os.getcwd()
        os.chdir(folder)
        try:
            result = runner.invoke(cli, args, catch_exceptions=False)
            written = sorted(str(p) for p in Path(".").rglob("*") if p.is_file())
        finally:
            os.chdir(cwd)
    return {"args": args, "exit_code": result.exit_code, "stdout": result.stdout,
            "stderr": result.stderr, "files": written}


def main() -> None:
    if sys.argv[1:2] != ["record"]:
        raise SystemExit(__doc__)
    os.environ["COLUMNS"] = "100"
    from toldesign.app.cli import cli

    names = sys.argv[2:]
    known = commands()
    unknown = sorted(set(names) - set(known))
    if unknown:
        raise SystemExit(f"not in {COMMANDS}: {', '.join(unknown)}")
    old = json.loads(OUTPUTS.read_text()) if names else {}
    outputs = {}
    for name, args in known.items():
        if names and name not in names:
            if name in old:
                outputs[name] = old[name]
            continue
        outputs[name] = run(cli, args)
        print(f"{name}: exit {outputs[name]['exit_code']}", file=sys.stderr)
    OUTPUTS.write_text(json.dumps(outputs, indent=1) + "\n")


if __name__ == "__main__":
    main()
