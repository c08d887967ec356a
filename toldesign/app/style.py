"""The project's figure style: every figure toldesign draws is made (`figure`) and finished
(`title`, `legend`, `labels`, `save`) here, so that each reads on its own when forwarded.

- Text fits. A title is wrapped to the width it has, measured with the renderer's own font
  metrics, and past `TITLE_LINES` lines shortened with an ellipsis, never clipped; the full
  title is the figure's label, written into the file's metadata (PNG ``Title``, SVG
  ``dc:title``), from which the report takes its caption. Layout is matplotlib's
  constrained layout, which makes room for every label, colour bar and legend.
- Legends sit below the axes, outside the data (`legend`); their labels wrap as titles do.
- Every axis names its quantity and unit, "name (unit)" (`label`): lengths and angles in
  the unit the input wrote them in (`units.Written`: its `symbol`, `number`), tolerances in
  mm and mrad (`TOLERANCE`), a cost in the problem's ``cost_unit``, and a quantity without
  one called what it is: "utilisation (dimensionless)", "k1/k2 (ratio, dimensionless)".
- An axis is logarithmic when asked, or when its values are positive and span more than
  `DECADES` decades (`logarithmic`).
- A constant is drawn as a constant (`constant`, `flat`): one flat line, its value written
  on it, no offset notation making zig-zags of rounding.
- Colours are Okabe & Ito's palette (`PALETTE`, told apart with the common colour-vision
  deficiencies), maps `viridis`; more than `MAX_SERIES` series get a colour map and a
  labelled colour bar (`series_colours`), or small multiples, not a repeating cycle.

Matplotlib is an optional dependency (the `plot` extra), imported when a figure
is drawn (`pyplot`).
"""

import math
import textwrap
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import InputError, install_hint
from ..units import Written, unit_of
from .printable import printable

__all__ = ["DECADES", "MAP", "MAX_SERIES", "PALETTE", "TITLE_LINES", "TOLERANCE",
           "check_target", "constant", "figure", "fit", "flat", "label", "labels", "legend",
           "log_scale", "logarithmic", "pyplot", "save", "series_colours", "title"]

# Okabe & Ito (2008), "Color universal design": blue, orange, bluish green, vermillion,
# reddish purple, sky blue, black, yellow (last: it reads poorly on white)
PALETTE = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#000000",
           "#F0E442")
MAX_SERIES = 8  # more lines than this get a colour map, not a cycle of colours
MAP = "viridis"  # perceptually uniform and colour-blind safe
DECADES = 2.0  # positive values spanning more than this many decades get a log axis
TITLE_LINES = 4  # a longer title is shortened (the figure's metadata keeps it whole)
TOLERANCE = {"length": unit_of("mm", "length"), "angle": unit_of("mrad", "angle")}
FONT = 9.0  # points, of labels and legends; titles TITLE_FONT
TITLE_FONT = 10.0
_FILL = 0.94  # share of the width given that wrapped text may take (browsers' fonts vary)


def pyplot(field: str = "out"):
    """matplotlib.pyplot on the Agg backend; InputError naming `field` without matplotlib."""
    try:
        import matplotlib
    except ImportError:
        raise InputError(field, f"figures need matplotlib: {install_hint('plot')}") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure(width: float = 7.0, height: float = 5.0, rows: int = 1, cols: int = 1,
           field: str = "out", **subplots):
    """A new figure of `width` x `height` inches in constrained layout, with `rows` x `cols`
    axes (as `plt.subplots` gives them) drawing in the palette's colours."""
    plt = pyplot(field)
    fig, axes = plt.subplots(rows, cols, figsize=(width, height), layout="constrained",
                             **subplots)
    for ax in np.atleast_1d(axes).ravel():
        ax.set_prop_cycle(color=PALETTE)
        ax.tick_params(which="both", labelsize=FONT - 0.5)
    return fig, axes


def fit(text: str, width: float, fig, size: float = FONT, lines: int | None = None) -> str:
    """`text` wrapped to `width` inches in a font of `size` points, as `fig`'s renderer
    measures it (a word too long for a line is broken); past `lines` lines the last kept is
    shortened to end in an ellipsis. Line breaks in `text` are kept.

    User text goes in as typed: nothing is read as mathtext."""
    from matplotlib.font_manager import FontProperties

    renderer = fig.canvas.get_renderer()
    font = FontProperties(size=size)
    room = width * fig.dpi * _FILL

    def wide(s: str) -> float:
        return renderer.get_text_width_height_descent(s, font, ismath=False)[0]

    out: list[str] = []
    for paragraph in printable(text, keep="\n").split("\n"):
        line = ""
        for word in paragraph.split(" "):
            candidate = f"{line} {word}" if line else word
            if wide(candidate) <= room or not line and wide(word) <= room:
                line = candidate
                continue
            if line:
                out.append(line)
            while wide(word) > room:  # a path, a hash: broken where it must be
                cut = max(1, _longest_prefix(word, room, wide))
                out.append(word[:cut])
                word = word[cut:]
            line = word
        out.append(line)
    if lines is not None and len(out) > lines:
        last = out[lines - 1]
        while last and wide(last + " …") > room:
            last = last[:-1]
        out = out[:lines - 1] + [last.rstrip() + " …"]
    return "\n".join(out)


def _longest_prefix(word: str, room: float, wide) -> int:
    low, high = 1, len(word)
    while low < high:
        mid = (low + high + 1) // 2
        low, high = (mid, high) if wide(word[:mid]) <= room else (low, mid - 1)
    return low


def title(fig, text: str, ax=None, size: float = TITLE_FONT) -> None:
    """The figure's title (or, given `ax`, that panel's), wrapped to fit and shortened past
    TITLE_LINES lines; a figure's full title becomes its label (`save` writes it into the
    file's metadata)."""
    if ax is None:
        fig.set_label(" ".join(text.split()))
        fig.suptitle(fit(text, fig.get_figwidth(), fig, size, TITLE_LINES), fontsize=size,
                     parse_math=False)
        return
    width = fig.get_figwidth() * ax.get_position().width
    ax.set_title(fit(text, width, fig, size, TITLE_LINES), fontsize=size, parse_math=False)


def label(name: str, unit: str | Written) -> str:
    """An axis label: "name (unit)"; a `Written` stands for its symbol."""
    return f"{name} ({unit.symbol if isinstance(unit, Written) else unit})"


def labels(ax, x: str | None = None, y: str | None = None) -> None:
    """Set the axes' labels (from `label`), wrapped to the axes' size, drawn as typed."""
    fig = ax.figure
    box = ax.get_position()
    if x is not None:
        ax.set_xlabel(fit(x, fig.get_figwidth() * box.width, fig), fontsize=FONT,
                      parse_math=False)
    if y is not None:
        ax.set_ylabel(fit(y, fig.get_figheight() * box.height, fig), fontsize=FONT,
                      parse_math=False)


def legend(fig, axes=None, extra: Sequence = (), columns: int | None = None):
    """One legend for the figure, below its axes: the labelled artists of `axes` (default
    every axes of the figure; a label once) and `extra` (handle, label) pairs, in as many
    columns as fit; None when nothing is labelled."""
    axes = fig.axes if axes is None else list(np.atleast_1d(axes).ravel())
    pairs: dict[str, object] = {}
    for ax in axes:
        for handle, text in zip(*ax.get_legend_handles_labels(), strict=True):
            pairs.setdefault(text, handle)
    for handle, text in extra:
        pairs.setdefault(text, handle)
    if not pairs:
        return None
    width = fig.get_figwidth()
    count = len(pairs)
    if columns is None:
        longest = max(len(t) for t in pairs) * FONT * 0.55 / 72 + 0.6  # inches, with handle
        columns = max(1, min(count, int(width * _FILL // longest), 4))
    room = width / columns - 0.6
    texts = [fit(t, room, fig) for t in pairs]
    made = fig.legend(list(pairs.values()), texts, loc="outside lower center", ncols=columns,
                      fontsize=FONT, frameon=False)
    for text in made.get_texts():
        text.set_parse_math(False)
    return made


def logarithmic(values, asked: bool = False) -> bool:
    """Whether an axis of `values` is logarithmic: when asked (and every value is above 0),
    or when they are all above 0 and span more than DECADES decades."""
    v = np.asarray([x for x in np.ravel(values) if x is not None], dtype=float)
    v = v[np.isfinite(v)]
    if not v.size or v.min() <= 0:
        return False
    return asked or math.log10(v.max() / v.min()) > DECADES


def log_scale(ax, which: str, values) -> None:
    """Put axis `which` ("x" or "y") of `ax` on a log scale, its ticks written as plain
    numbers (0.3, 1, 10, not 3 x 10^-1); `values` spanning under two decades get evenly
    stepped ticks (0.25, 0.5, 0.75, 1), which a decade's powers of ten would leave bare."""
    from matplotlib.ticker import FuncFormatter, MaxNLocator, NullFormatter, NullLocator

    axis = ax.xaxis if which == "x" else ax.yaxis
    (ax.set_xscale if which == "x" else ax.set_yscale)("log")
    v = np.asarray([x for x in np.ravel(values) if x is not None and x > 0], dtype=float)
    if v.size and math.log10(v.max() / v.min()) < 2:
        axis.set_major_locator(MaxNLocator(6, steps=[1, 2, 2.5, 5, 10]))
        axis.set_minor_locator(NullLocator())
    axis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
    axis.set_minor_formatter(NullFormatter())


def constant(values, rtol: float = 1e-6) -> bool:
    """Whether `values` are one value (within `rtol` of the largest magnitude, below the
    last of the 6 significant digits the text prints): a constant, drawn flat (`flat`), not
    as zig-zags of rounding."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return bool(v.size) and float(np.ptp(v)) <= rtol * max(float(np.abs(v).max()), 1e-300)


def flat(ax, xs, value: float, text: str, color: str = PALETTE[0], **line) -> None:
    """A constant `value` over `xs`: one flat line, `text` (its value, with unit) written on
    it, the axis spanning +-10 % about it without offset notation."""
    xs = np.asarray(xs, dtype=float)
    ax.plot(xs, np.full(len(xs), value), "-", color=color, lw=1.6, **line)
    ax.annotate(text, (0.5, value), xycoords=("axes fraction", "data"), ha="center",
                va="bottom", fontsize=FONT, xytext=(0, 4), textcoords="offset points",
                annotation_clip=False, parse_math=False)
    pad = abs(value) * 0.1 or 1.0
    ax.set_ylim(value - pad, value + pad)
    ax.ticklabel_format(axis="y", useOffset=False, style="plain")


def series_colours(count: int) -> list:
    """`count` colours: the palette's up to MAX_SERIES, else evenly along the colour map
    (with a colour bar to read them by)."""
    if count <= MAX_SERIES:
        return list(PALETTE[:count])
    from matplotlib import colormaps

    return [colormaps[MAP](v) for v in np.linspace(0.0, 1.0, count)]


def save(fig, path: Path, field: str = "out") -> None:
    """Write a finished figure to `path` and close it; the full title (the figure's label)
    goes into the file's metadata. InputError naming `field` if the file cannot be written.
    An SVG's control characters (from user text in its labels) are escaped (`printable`):
    XML admits none."""
    plt = pyplot(field)
    metadata = {"Title": fig.get_label() or ""}
    if path.suffix == ".svg":
        metadata["Date"] = None  # the same figure makes the same file
    try:
        fig.savefig(path, dpi=130, metadata=metadata)
        if path.suffix == ".svg":
            path.write_text(printable(path.read_text(encoding="utf-8"), keep="\t\n\r"),
                            encoding="utf-8")
    except OSError as exc:
        raise InputError(field, f"cannot write {str(path)!r} ({exc.strerror or exc})") from None
    finally:
        plt.close(fig)


def check_target(path: Path, field: str = "out") -> None:
    """Refuse, before anything is computed, a figure that cannot be written: a suffix
    other than .png or .svg, a missing folder, no matplotlib."""
    if path.suffix not in (".png", ".svg"):
        raise InputError(field, f"write a .png or .svg file, not {path.name!r}")
    if not path.parent.is_dir():
        raise InputError(field, f"no folder {str(path.parent)!r} to write {path.name!r} into")
    pyplot(field)


def shortened(text: str, width: int = 60) -> str:
    """One line of at most `width` characters, for a panel's or a colour bar's name."""
    return textwrap.shorten(" ".join(text.split()), width, placeholder=" …")
