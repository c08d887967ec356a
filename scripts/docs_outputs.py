"""The command outputs the documentation shows: run them again and compare, or record them.

    python scripts/docs_outputs.py check [PATTERN]     (CI: .ci/run; exit 1 on a difference)
    python scripts/docs_outputs.py record [PATTERN]    (rewrite the blocks with what is printed)

Every fenced block of docs/**/*.md and README.md whose language is `console` holds one or
more commands, each a line `$ toldesign ...`, followed by what it prints (stdout and stderr
as a terminal shows them, 100 columns). `check` runs each command in-process (click's runner,
as scripts/golden.py does) and compares the text exactly (trailing spaces aside); a block's
commands run in order in one fresh folder that sees the checkout's `problems/`, `studies/`
and `docs/`, so a later command reads the files an earlier one wrote (`init`, then
`solve`). A block whose output depends on time (a proof's budget, a progress line, the
bench) is marked on the line above its fence with `<!-- measured: WHEN AND WHERE -->` and
is not run; it must say when and on what machine it was measured. PATTERN limits the run to
pages whose path contains it.
A bare fence (no language) is refused: a block says what it is (`console`, `toml`, `sh`,
`text` for output that no command prints as shown, ...).
"""

import difflib
import os
import re
import shlex
import sys
import tempfile
from pathlib import Path

from click.testing import CliRunner

ROOT = Path(__file__).resolve().parent.parent
FENCE = re.compile(r"^(\s*)```(\S*)\s*$")
MEASURED = re.compile(r"<!--\s*measured:\s*\S.*-->")


def pages(pattern: str = "") -> list[Path]:
    found = sorted((ROOT / "docs").rglob("*.md")) + [ROOT / "README.md"]
    return [p for p in found if pattern in str(p.relative_to(ROOT))]


def blocks(text: str):
    """(first line index, last line index, language, indent, body lines, measured) of each
    fenced block; the indices are of the fences."""
    lines = text.split("\n")
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, language = m.group(1), m.group(2)
        j = i + 1
        while j < len(lines) and lines[j].strip() != "```":
            j += 1
        if j == len(lines):
            raise SystemExit(f"unclosed fence at line {i + 1}")
        body = [line[len(indent):] if line.startswith(indent) else line.lstrip()
                for line in lines[i + 1:j]]
        measured = i > 0 and bool(MEASURED.search(lines[i - 1]))
        yield i, j, language, indent, body, measured
        i = j + 1


def commands(body: list[str]) -> list[tuple[list[str], list[str]]]:
    """[(arguments after `toldesign`, expected output lines)] of a console block."""
    out = []
    for line in body:
        if line.startswith("$ "):
            words = shlex.split(line[2:])
            if words[:1] != ["toldesign"]:
                raise ValueError(f"only toldesign commands are run: {line!r}")
            out.append((words[1:], []))
        elif not out:
            raise ValueError(f"a console block starts with `$ toldesign ...`, not {line!r}")
        else:
            out[-1][1].append(line)
    return out


def folder() -> tempfile.TemporaryDirectory:
    """A fresh folder that sees the checkout's problems/, studies/ and docs/."""
    made = tempfile.TemporaryDirectory()
    for name in ("problems", "studies", "docs"):
        os.symlink(ROOT / name, Path(made.name) / name)
    return made


def run(cli, args: list[str], where: str | None = None) -> list[str]:
    """What the command prints, run in `where` (a fresh `folder()` when None)."""
    if where is None:
        with folder() as fresh:
            return run(cli, args, fresh)
    cwd = os.getcwd()
    os.chdir(where)
    try:
        result = CliRunner().invoke(cli, args, catch_exceptions=False)
    finally:
        os.chdir(cwd)
    return [line.rstrip() for line in result.output.rstrip("\n").split("\n")]


def main() -> int:
    mode, pattern = (sys.argv[1:2] or [""])[0], (sys.argv[2:3] or [""])[0]
    if mode not in ("check", "record"):
        raise SystemExit(__doc__)
    os.environ["COLUMNS"] = "100"
    from toldesign.app.cli import cli

    failures = ran = skipped = 0
    for page in pages(pattern):
        where = page.relative_to(ROOT)
        text = page.read_text()
        lines = text.split("\n")
        replacements = []
        for start, end, language, indent, body, measured in blocks(text):
            if language == "":
                print(f"{where}:{start + 1}: a fence with no language", file=sys.stderr)
                failures += 1
                continue
            if language != "console":
                continue
            if measured:
                skipped += 1
                continue
            try:
                runs = commands(body)
            except ValueError as exc:
                print(f"{where}:{start + 1}: {exc}", file=sys.stderr)
                failures += 1
                continue
            new = []
            with folder() as session:
                printed_all = [run(cli, args, session) for args, _ in runs]
            for (args, expected), printed in zip(runs, printed_all, strict=True):
                ran += 1
                new += ["$ " + shlex.join(["toldesign", *args]), *printed]
                if [e.rstrip() for e in expected] != printed:
                    failures += mode == "check"
                    print(f"{where}:{start + 1}: toldesign {shlex.join(args)}: "
                          f"{'recorded' if mode == 'record' else 'differs'}", file=sys.stderr)
                    if mode == "check":
                        sys.stderr.writelines(difflib.unified_diff(
                            [e + "\n" for e in expected], [p + "\n" for p in printed],
                            "shown", "printed", n=1))
            replacements.append((start, end, [indent + line if line else line
                                              for line in new]))
        if mode == "record" and replacements:
            for start, end, new in reversed(replacements):
                lines[start + 1:end] = new
            page.write_text("\n".join(lines))
    print(f"docs outputs: {ran} commands run, {skipped} measured blocks not run, "
          f"{failures} differences", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
