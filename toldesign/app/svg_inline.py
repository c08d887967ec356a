"""A figure as SVG markup to inline in an HTML page: drawn by the CLI's own figure functions.

`figures.draw_domain` and `map_view.draw` write a file; `inline` has them write an .svg into
a private temporary folder, reads it back and makes it fit to sit inside a page beside other
figures: text stays text (``svg.fonttype = none``, so the page's numbers are searchable and
no glyph outlines are embedded), the XML prolog, DOCTYPE and metadata (which name the W3C,
Dublin Core and matplotlib by URL) and the namespace declarations (which inline SVG in HTML
does not need) are removed, so the page holds no URL at all, and every id, with each
``#id`` reference to it, gets the figure's own prefix, so two figures' clip paths and
markers cannot collide. The figure's full title (`style.title`, kept in the metadata as
``dc:title``) is returned beside it, for the page's caption.
"""

import html
import re
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["inline"]

_PROLOG = re.compile(r"^.*?(?=<svg\b)", re.S)
_METADATA = re.compile(r"<metadata>.*?</metadata>\s*", re.S)
_TITLE = re.compile(r"<metadata>.*?<dc:title>(.*?)</dc:title>", re.S)
_NAMESPACES = re.compile(r'\s+xmlns(?::\w+)?="[^"]*"')
_IDS = re.compile(r'\bid="([^"]+)"')
_REFERENCES = re.compile(r'(url\(#|href="#)([^")]+)')


def inline(draw: Callable[..., None], *args, prefix: str) -> tuple[str, str]:
    """The <svg> element that ``draw(*args, path)`` writes to an .svg path, ids prefixed
    with `prefix` (e.g. "domain"), and the figure's full title ('' if it has none);
    matplotlib must be importable (the caller checks)."""
    import matplotlib

    with tempfile.TemporaryDirectory(prefix="toldesign-svg-") as folder:
        path = Path(folder) / f"{prefix}.svg"
        with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": prefix}):
            draw(*args, path)
        svg = path.read_text(encoding="utf-8")
    found = _TITLE.search(svg)
    title = html.unescape(found[1]) if found else ""
    svg = _NAMESPACES.sub("", _METADATA.sub("", _PROLOG.sub("", svg, count=1)))
    svg = _IDS.sub(lambda m: f'id="{prefix}-{m[1]}"', svg)
    svg = _REFERENCES.sub(lambda m: f"{m[1]}{prefix}-{m[2]}", svg)
    return svg.strip(), title
