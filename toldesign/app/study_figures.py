"""A design study's figures (`toldesign study`, figures/*.png): each output against each
swept input, one line per value of the other inputs, in the project's figure style.

The table stays SI (results.csv, results.json); a figure converts to its axes' display
units: a swept length or angle in the unit the study wrote it in (`Study.written`), a group's
tolerance in mm or mrad, a cost in the problem's cost unit, ratios and utilisations named
dimensionless. Ratios get a log axis, as do positive values spanning more than two decades;
an output that does not change is drawn as one flat line with its value; more than eight
lines get a colour map with a labelled colour bar instead of a cycle of colours.
"""

import hashlib
import json
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..model.study import Study
from ..units import Written
from . import style

__all__ = ["MAX_SLUG", "draw_figures", "outputs"]

RATIO = "k1/k2, ratio, dimensionless"
MAX_SLUG = 100  # characters of a file name's part made from user text


def outputs(table: list[dict]) -> list[str]:
    """The columns worth a figure: group tolerances, a cost, and envelope utilisations
    when there are several envelopes (with one, a ray's is 1 at every point)."""
    keys = list(dict.fromkeys(k for row in table for k in row))
    chosen = [k for k in keys if k.startswith("tolerance.")]
    if any(row.get("cost") is not None for row in table):
        chosen.append("cost")
    envelopes = [k for k in keys if k.startswith("utilisation.")]
    if len(envelopes) > 1:
        chosen += envelopes
    return chosen


def draw_figures(study: Study, out: Path, table: list[dict], units: dict[str, str]
                 ) -> list[Path]:
    """One figure per output and swept input into `out`/figures (made if missing): the
    output against that input, one line for each value of the other inputs (and each
    ratio of a ratio sweep); [] without matplotlib. `units` are the columns' SI units."""
    try:
        style.pyplot()
    except InputError:  # no matplotlib: the tables alone
        return []
    folder = out / "figures"
    folder.mkdir(exist_ok=True)
    names: dict[str, tuple[str, str]] = {}  # file name -> the (output, input) drawn there
    ok = [row for row in table if row["status"] == "ok"]
    multi = len({row["result"] for row in ok}) > 1
    written = []
    for output in outputs(ok):
        for x in study.swept:
            path = folder / f"{_figure_name(output, x, names)}.png"
            if _draw(study, ok, output, x, multi, units, path):
                written.append(path)
    return written


def _draw(study: Study, ok: list[dict], output: str, x: str, multi: bool, units: dict,
          path: Path) -> bool:
    """The figure of `output` against `x` into `path`; False when no point has both."""
    others = [p for p in study.swept if p != x]
    shown_y, y_label = _output_axis(output, units)
    lines: dict[tuple, list] = {}
    for row in ok:
        if row.get(output) is None:
            continue
        key = tuple(_key(row.get(p)) for p in others) + ((row["ratio"],) if multi else ())
        lines.setdefault(key, []).append((row.get(x), shown_y(row[output])))
    if not lines:
        return False
    labels = sorted({_key(row.get(x)) for row in ok}, key=_order)
    numeric = all(_scalar(v) is not None for v in labels)
    shown_x, x_label, ratio = _input_axis(study, x)
    fig, ax = style.figure(7.0, 4.8)
    ordered = sorted(lines.items(), key=lambda kv: [_order(k) for k in kv[0]])
    colours = style.series_colours(len(ordered))
    xs_all, ys_all = [], []
    for (key, points), colour in zip(ordered, colours, strict=True):
        points.sort(key=lambda p: _order(_key(p[0])))
        xs = [shown_x(_scalar(_key(p[0]))) if numeric else labels.index(_key(p[0]))
              for p in points]
        ys = [p[1] for p in points]
        xs_all += xs
        ys_all += ys
        series = ", ".join([f"{p} = {_show(v)}" for p, v in zip(others, key, strict=False)]
                           + ([f"k = {key[-1]:g}"] if multi else []))
        ax.plot(xs, ys, "o-", ms=3, lw=1.4, color=colour,
                label=series or None if len(ordered) <= style.MAX_SERIES else None)
    flat = style.constant(ys_all)
    if flat:  # one value everywhere: a flat line, its value on it
        for line in list(ax.lines):
            line.remove()
        style.flat(ax, sorted(set(xs_all)), ys_all[0],
                   f"constant: {ys_all[0]:.6g} {_symbol(y_label)}".rstrip())
    else:
        ax.ticklabel_format(axis="y", useOffset=False, style="plain")
        if style.logarithmic(ys_all):
            style.log_scale(ax, "y", ys_all)
    if not numeric:
        ax.set_xticks(range(len(labels)), [_show(v) for v in labels])
        for text in ax.get_xticklabels():
            text.set_parse_math(False)
    elif style.logarithmic(xs_all, asked=ratio):
        style.log_scale(ax, "x", xs_all)
    style.labels(ax, x_label if numeric else x, y_label)
    if len(ordered) > style.MAX_SERIES and not flat:
        _colour_bar(fig, ax, ordered, others, multi, study)
    style.title(fig, f"{study.spec.title or study.name}: {output} against {x}")
    ax.grid(alpha=0.3)
    style.legend(fig)
    style.save(fig, path)
    return True


def _output_axis(output: str, units: dict):
    """(SI -> display, the axis label) of an output column."""
    unit = units.get(output, "")
    if output.startswith("tolerance."):
        shown = style.TOLERANCE["length" if unit == "m" else "angle"] if unit in ("m", "rad") \
            else None
        if shown is not None:
            return shown.number, style.label(output, shown)
    if output.startswith("utilisation"):
        return float, style.label(output, "dimensionless")
    if output == "cost":
        return float, style.label("total cost", unit)
    return float, style.label(output, unit) if unit else output


def _input_axis(study: Study, x: str):
    """(SI -> display, the axis label, whether it is a ratio) of a swept input: a length
    or angle in the unit the study wrote it in."""
    if x == "allocation.ratios":
        return float, style.label(x, RATIO), True
    written: Written | None = study.written(x)
    if written is None:
        return float, x, False
    return written.number, style.label(x, written), False


def _colour_bar(fig, ax, ordered, others, multi, study) -> None:
    """The lines' colours read off a colour bar, labelled with what tells them apart: the
    one other input's values (in its unit), or each line's values in order."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import BoundaryNorm, Normalize

    cmap = style.pyplot().get_cmap(style.MAP)
    keys = [k for k, _ in ordered]
    single = len(others) == 1 and not multi and all(_scalar(k[0]) is not None for k in keys)
    if single:
        written = study.written(others[0])
        values = [_scalar(k[0]) for k in keys]
        shown = [written.number(v) if written is not None else v for v in values]
        bar = fig.colorbar(ScalarMappable(Normalize(min(shown), max(shown)), cmap), ax=ax)
        bar.set_label(style.label(others[0], written) if written is not None else others[0],
                      fontsize=style.FONT)
        return
    count = len(keys)
    norm = BoundaryNorm(np.arange(count + 1) - 0.5, cmap.N)
    bar = fig.colorbar(ScalarMappable(norm, cmap), ax=ax, ticks=range(count))
    names = others + (["k"] if multi else [])
    bar.ax.set_yticklabels([", ".join(_show(v) for v in k) for k in keys],
                           fontsize=style.FONT - 1)
    bar.set_label(style.fit(", ".join(names), 4.0, fig), fontsize=style.FONT)


def _symbol(label: str) -> str:
    """The unit of an axis label "name (unit)", or ''."""
    return label[label.rindex("(") + 1:-1] if label.endswith(")") else ""


def _key(value):
    """A hashable form of an input's value (a list becomes a tuple, a table its JSON)."""
    if isinstance(value, dict):
        return json.dumps(value, sort_keys=True)
    return tuple(_key(v) for v in value) if isinstance(value, list) else value


def _scalar(value):
    """A number to plot an input at: itself, or a list's value when every entry is equal."""
    if isinstance(value, bool):
        return None
    if isinstance(value, int | float):
        return float(value)
    if isinstance(value, tuple) and value and all(isinstance(v, int | float) for v in value) \
            and len(set(value)) == 1:
        return float(value[0])
    return None


def _order(value):
    s = _scalar(value)
    return (0, s, "") if s is not None else (1, 0.0, str(value))


def _show(value) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, tuple):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    return str(value)


def _slug(text: str) -> str:
    """A file-name part from user text (a group, a path): ASCII letters, digits, - and _
    (anything else becomes _), at most MAX_SLUG characters (a longer one is cut, and ends
    with a hash of the whole text instead)."""
    slug = "".join(c if (c.isascii() and c.isalnum()) or c in "-_" else "_"
                   for c in text).strip("_")
    return slug if len(slug) <= MAX_SLUG else f"{slug[:MAX_SLUG - 13]}-{_digest(text)}"


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _figure_name(output: str, x: str, names: dict[str, tuple[str, str]]) -> str:
    """The file name (without .png) of the figure of `output` against `x`, unique among
    `names` (those already given, kept there): two that slug alike (groups `a.b` and `a_b`)
    are told apart by a hash of their own text."""
    name = f"{_slug(output)}--{_slug(x)}"
    if names.get(name, (output, x)) != (output, x):
        name = f"{name}-{_digest(output + chr(0) + x)}"
    names[name] = (output, x)
    return name
