"""Griffe extension for the Python API pages: doctests written inline in a docstring (not
under an Examples heading) are fenced as `pycon`, so the site shows them as code, not as
Markdown quotes (`>>>`) with `[0][0]` read as links. The docstrings stay as they are."""

import griffe


def fence(text: str) -> str:
    """Each run of `>>>` / `...` lines and the output below them (to a blank line) fenced."""
    out, inside = [], False
    for line in text.split("\n"):
        stripped = line.lstrip()
        starts = stripped.startswith(">>>")
        if starts and not inside:
            indent = line[:len(line) - len(stripped)]
            out.append(f"{indent}```pycon")
            inside = True
        elif inside and not stripped:
            out.append(f"{indent}```")
            inside = False
        out.append(line)
    if inside:
        out.append(f"{indent}```")
    return "\n".join(out)


class DoctestFences(griffe.Extension):
    def on_instance(self, *, obj, **kwargs) -> None:
        if obj.docstring is not None and ">>>" in obj.docstring.value \
                and "```" not in obj.docstring.value:
            obj.docstring.value = fence(obj.docstring.value)
