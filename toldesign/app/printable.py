"""Text from a problem file made safe to show: its control characters escaped.

A title, a label, a group's or an expectation's name may hold any character TOML can write,
"\\u001b[2J" included. Shown raw, such a character drives the terminal (clears it, recolours
it, moves the cursor), makes XML that no parser reads (XML 1.0 admits no C0 control but tab
and line breaks, not even as a character reference), or reorders what is read (the bidi
overrides). Every output that shows user text escapes them as Python writes them ("\\x1b"),
so the text stays legible and one line stays one line.
"""

import html
import re

__all__ = ["escape", "printable"]

# C0 and C1 controls and DEL (Unicode's Cc), the bidi embeddings, overrides and isolates,
# and lone surrogates (which no UTF-8 output can encode)
_UNSAFE = re.compile("[\x00-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069\ud800-\udfff]")


def printable(text: str, keep: str = "") -> str:
    r"""`text` with each unsafe character but those in `keep` as its Python escape.

    >>> printable("a\x1b[2Jb\tc\n", keep="\n")
    'a\\x1b[2Jb\\tc\n'
    """
    return _UNSAFE.sub(lambda m: m.group() if m.group() in keep else repr(m.group())[1:-1],
                       text)


def escape(text: str) -> str:
    """`text` for HTML or XML: unsafe characters escaped (tabs and line breaks kept), then
    &, <, > and quotes as entities."""
    return html.escape(printable(text, keep="\t\n"))
