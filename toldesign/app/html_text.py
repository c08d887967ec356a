"""The command line's text, as HTML: its tables as <table>, its other lines as paragraphs.

The HTML report shows the numbers exactly as the CLI prints them by taking the CLI's own text
(`report`, `capability_report`, `map_view`) and changing only its layout. A table there is
what `report.table` writes: a header line, a rule of dash runs separated by two spaces (one
run per column, as wide as the column), then rows whose cells start where the runs do. A row
continues the table while every column boundary falls on two spaces (or past its end: empty
trailing cells are stripped); a blank line, or one that crosses a boundary, ends it. Prose
never has two spaces at every boundary, so a sentence after a table is not read as a row.
Every text is escaped: titles, labels and joint names come from the problem file.

Only the CLI's own tables become tables. The problem file's strings (a title, a robot's
`source`, a label) may hold line breaks, and a line of dashes after one (a Markdown
underline) would pass for a rule: each string given as `user` is put on one line first
(every run of white space one space), so none of its lines can stand alone.
"""

from collections.abc import Iterable

from .printable import escape

__all__ = ["block", "one_line"]


def one_line(text: str) -> str:
    """`text` with every run of white space (line breaks too) one space."""
    return " ".join(text.split())


def block(text: str, omit_first: str | None = None, user: Iterable[str] = ()) -> str:
    """`text` as HTML: tables as <table class="cli">, other lines as <p class="cli">;
    a first line equal to `omit_first` (the title the page already shows) is left out;
    the strings `user` (from the problem file) each on one line where the text has them."""
    for string in sorted({u for u in user if _broken(u)}, key=len, reverse=True):
        text = text.replace(string, one_line(string))
    lines = text.split("\n")
    if omit_first is not None and _broken(omit_first):
        omit_first = one_line(omit_first)
    if omit_first is not None and lines and lines[0] == omit_first:
        lines = lines[1:]
    parts, k = [], 0
    while k < len(lines):
        if k + 1 < len(lines) and _is_rule(lines[k + 1]):
            starts = _starts(lines[k + 1])
            end = k + 2
            while end < len(lines) and _fits(lines[end], starts):
                end += 1
            parts.append(_table(lines[k], lines[k + 2:end], starts))
            k = end
        else:
            if lines[k].strip():
                parts.append(f'<p class="cli">{escape(lines[k])}</p>')
            k += 1
    return "\n".join(parts)


def _broken(text: str) -> bool:
    return "\n" in text or "\r" in text


def _is_rule(line: str) -> bool:
    """A table's rule: dash runs (some possibly empty) joined by two spaces."""
    return "-" in line and all(set(run) <= {"-"} for run in line.split("  "))


def _starts(rule: str) -> list[int]:
    """Where each column starts, from the widths of the rule's dash runs."""
    starts, at = [], 0
    for run in rule.split("  "):
        starts.append(at)
        at += len(run) + 2
    return starts


def _fits(line: str, starts: list[int]) -> bool:
    """A row of the table: not blank, and two spaces (or the line's end) before every column."""
    return bool(line.strip()) and all(not line[s - 2:s].strip() for s in starts[1:])


def _cells(line: str, starts: list[int]) -> list[str]:
    bounds = starts[1:] + [None]
    return [line[s:e].strip() for s, e in zip(starts, bounds, strict=True)]


def _table(header: str, rows: list[str], starts: list[int]) -> str:
    head = "".join(f"<th>{escape(c)}</th>" for c in _cells(header, starts))
    body = "\n".join("<tr>" + "".join(f"<td>{escape(c)}</td>" for c in _cells(r, starts))
                     + "</tr>" for r in rows)
    return f'<table class="cli"><thead><tr>{head}</tr></thead>\n<tbody>\n{body}\n</tbody></table>'
