"""`analyze --contributions` for the command line: per envelope, each contributor's share of
its worst error, at the worst configuration and over the workspace (`text`), and the same as
a bar chart (`draw`).

A share is also the error's elasticity in that tolerance, ``(t_j / E) dE / dt_j``, so the
contributor with the largest share is the one to tighten first: taking 10 % off its
tolerance takes about share x 10 % off the worst error (to first order, while the worst
configuration stays where it is).
"""

from pathlib import Path

import numpy as np

from ..analysis.direct import Analysis, EnvelopeResult
from . import style
from .report import percent, table

__all__ = ["draw", "text", "title"]


def text(a: Analysis) -> str:
    """One table per envelope (contributor, share at the worst configuration, median and
    largest over the workspace), sorted by the first, and the contributor to tighten first."""
    blocks = []
    for r in a.envelopes:
        w = r.workspace
        order = np.argsort(-r.contributions.shares, kind="stable")
        rows = [(w.names[j], percent(r.contributions.shares[j]), percent(w.median[j]),
                 percent(w.largest[j])) for j in order]
        blocks.append("\n".join([
            f"[{r.index}] {r.envelope.label}: shares of the worst error (at sample "
            f"{r.configuration_index}) and over the {w.configurations:,} configurations "
            f"with an error",
            table(("contributor", "at worst", "median", "largest"), rows),
            _advice(r)]))
    return "\n\n".join(blocks)


def _advice(r: EnvelopeResult) -> str:
    name = r.workspace.tighten_first
    if name is None:
        return "tighten first: none (no error)"
    share = float(r.contributions.shares[r.workspace.names.index(name)])
    return (f"tighten first: {name} ({percent(share)} of this worst error: 10 % off its "
            f"tolerance takes about {share * 10:.1f} % off the error, to first order)")


def title(a: Analysis) -> str:
    """The contributions figure's title."""
    return (f"{a.problem.title}: each contributor's share of every envelope's worst error, "
            f"{a.semantics} semantics")


def draw(a: Analysis, out: Path) -> None:
    """One panel per envelope, one bar per contributor (named under it): its share at the
    worst configuration; a whisker from the workspace median (dot) to the largest share."""
    style.check_target(out)
    names = a.envelopes[0].workspace.names
    n, count = len(names), len(a.envelopes)
    cols = min(count, 3 if n <= 4 else 2 if n <= 8 else 1)
    rows = -(-count // cols)
    panel = max(3.2, 0.9 + 0.32 * n)
    fig, axes = style.figure(min(12.0, max(7.0, cols * panel)), 1.6 + 3.0 * rows, rows, cols,
                             squeeze=False, sharey=True)
    top = 100 * max(max(r.workspace.largest.max(), r.contributions.shares.max())
                    for r in a.envelopes)
    bottom = 100 * min(0.0, *(r.contributions.shares.min() for r in a.envelopes),
                       *(r.workspace.median.min() for r in a.envelopes))
    x = np.arange(n)
    for ax, r in zip(axes.ravel(), a.envelopes, strict=False):
        worst = 100 * r.contributions.shares
        median, largest = 100 * r.workspace.median, 100 * r.workspace.largest
        ax.bar(x, worst, 0.7, color=style.PALETTE[0],
               label="share at the worst configuration")
        ax.errorbar(x, median, yerr=[np.zeros(n), np.maximum(largest - median, 0)], fmt="o",
                    ms=3, color="k", capsize=2, lw=0.8,
                    label=f"median to largest over {a.problem.size:,} configurations")
        ax.axhline(0, color="0.3", lw=0.6)
        ax.set_xticks(x, [str(v) for v in names], rotation=45 if n > 4 else 0,
                      ha="right" if n > 4 else "center", fontsize=style.FONT - 0.5)
        for text in ax.get_xticklabels():
            text.set_parse_math(False)  # joint names as typed
        ax.set_ylim(bottom * 1.1, max(top, 1.0) * 1.08)
        ax.grid(axis="y", alpha=0.3)
        style.title(fig, f"[{r.index}] {r.envelope.label}", ax=ax, size=style.FONT)
        ax.set_xlabel("contributor", fontsize=style.FONT)
    for ax in axes[:, 0]:
        style.labels(ax, y=style.label("share of the error", "%"))
    for ax in axes.ravel()[count:]:
        ax.set_visible(False)
    style.title(fig, title(a))
    style.legend(fig, axes.ravel()[:1])
    style.save(fig, out)
