"""What a figure must be to be handed on (issue 24), checked on the drawn figure itself:
`audit(fig)` lists what is wrong, [] when nothing is.

- Every visible text (titles, labels, tick labels, legend entries, annotations) lies inside
  the canvas: its window extent, as the renderer drew it, within the figure's box (half a
  pixel of anti-aliasing allowed). A clipped title is a text past the edge.
- No legend lies over plotted data: a legend's box crosses no line's drawn path, no filled
  patch or polygon, no marker and no heat map of any axes (a legend outside the axes, as
  `style.legend` puts it, crosses none).
- Every axis that shows numbers is labelled "name (unit)"; an axis of categories (tick
  labels set as text: joints, semantics) is labelled with a name. A colour bar's long axis
  is held to the same.
"""

import re

import numpy as np
from matplotlib.axis import XAxis
from matplotlib.collections import Collection, PathCollection, QuadMesh
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.text import Text
from matplotlib.transforms import Bbox

SLACK = 0.5  # pixels: a glyph's anti-aliased edge
UNIT = re.compile(r"\(([^()]+)\)\s*$", re.S)


def audit(fig) -> list[str]:
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    return (_texts_outside(fig, renderer) + _legends_over_data(fig, renderer)
            + _axes_without_units(fig))


def _texts_outside(fig, renderer) -> list[str]:
    canvas = fig.bbox.padded(SLACK)
    ticks, drawn = set(), set()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                ticks |= {tick.label1, tick.label2}
            drawn |= {t for t in _drawn_ticks(axis)}
    found = []
    for text in fig.findobj(Text):
        if text in ticks and text not in drawn:  # a tick outside the view is not drawn
            continue
        if not text.get_visible() or not text.get_text().strip() or not _shown(text):
            continue
        box = text.get_window_extent(renderer)
        if not (canvas.x0 <= box.x0 and box.x1 <= canvas.x1 and canvas.y0 <= box.y0
                and box.y1 <= canvas.y1):
            found.append(f"text {text.get_text()[:40]!r} at {box.bounds} is outside the canvas "
                         f"{fig.bbox.bounds}")
    return found


def _drawn_ticks(axis) -> list:
    """The tick labels matplotlib draws: those of ticks within the axis's view."""
    low, high = sorted(axis.get_view_interval())
    span = (high - low) * 1e-9
    return [label for tick in axis.get_major_ticks() + axis.get_minor_ticks()
            if low - span <= tick.get_loc() <= high + span
            for label in (tick.label1, tick.label2) if label.get_visible()]


def _shown(artist) -> bool:
    """Visible along its whole chain of parents (a hidden axes' ticks are not drawn)."""
    axes = getattr(artist, "axes", None)
    return axes is None or axes.get_visible()


def _legends_over_data(fig, renderer) -> list[str]:
    legends = [legend for legend in fig.legends] + [ax.get_legend() for ax in fig.axes
                                                     if ax.get_legend() is not None]
    found = []
    for legend in legends:
        box = legend.get_window_extent(renderer)
        for ax in fig.axes:
            if not ax.get_visible():
                continue
            for artist in _data(ax):
                if _crosses(artist, box, renderer):
                    found.append(f"the legend at {box.bounds} lies over {type(artist).__name__}"
                                 f" {artist.get_label()!r} of axes {ax.get_title()[:30]!r}")
                    break
    return found


def _data(ax):
    for artist in [*ax.lines, *ax.patches, *ax.collections, *ax.images]:
        if artist.get_visible() and artist is not ax.patch:
            yield artist


def _crosses(artist, box: Bbox, renderer) -> bool:
    axes_box = artist.axes.bbox
    box = Bbox.intersection(box, axes_box) if artist.get_clip_on() else box
    if box is None:  # the legend is off these axes, where clipped data cannot be
        return False
    if isinstance(artist, Line2D):
        path = artist.get_transform().transform_path(artist.get_path())
        if artist.get_linestyle() not in ("None", "", " ") and path.intersects_bbox(
                box, filled=False):
            return True
        if artist.get_marker() not in (None, "None", "", " "):
            return any(box.contains(x, y) for x, y in path.vertices)
        return False
    if isinstance(artist, Patch):
        path = artist.get_transform().transform_path(artist.get_path())
        return path.intersects_bbox(box, filled=bool(artist.get_fill() or artist.get_hatch()))
    if isinstance(artist, QuadMesh):
        return box.overlaps(artist.get_window_extent(renderer))
    if isinstance(artist, PathCollection):  # markers at the offsets
        points = artist.get_offset_transform().transform(np.asarray(artist.get_offsets()))
        return any(box.contains(x, y) for x, y in points)
    if isinstance(artist, Collection):  # lines, polygons, contours: paths in data
        return any(artist.get_transform().transform_path(p).intersects_bbox(box, filled=True)
                   for p in artist.get_paths())
    return box.overlaps(artist.get_window_extent(renderer))  # images


def _axes_without_units(fig) -> list[str]:
    found = []
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        bar = getattr(ax, "_colorbar", None)
        axes = ([ax.yaxis if bar.orientation == "vertical" else ax.xaxis] if bar is not None
                else [ax.xaxis, ax.yaxis])
        for axis in axes:
            if not axis.get_visible() or not _numbers_shown(axis):
                continue  # no tick labels: a shared axis's inner panel
            label = axis.get_label().get_text().strip()
            name = "x" if isinstance(axis, XAxis) else "y"
            categories = _categories(axis)
            if not label:
                found.append(f"the {name} axis of {ax.get_title()[:30]!r} has no label")
            elif not categories and not UNIT.search(label):
                found.append(f"the {name} axis {label!r} names no unit")
    return found


def _numbers_shown(axis) -> bool:
    """Whether the axis shows tick labels (a shared axis's inner panels show none)."""
    return any(t.get_text() for t in _drawn_ticks(axis))


def _categories(axis) -> bool:
    """Whether the axis's tick labels are names (joints, semantics), not numbers."""
    texts = [t.get_text() for t in _drawn_ticks(axis) if t.get_text()]
    return bool(texts) and not any(_number(t) for t in texts)


def _number(text: str) -> bool:
    try:
        float(text.replace("\u2212", "-"))
        return True
    except ValueError:
        return False
