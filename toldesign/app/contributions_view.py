"""`analyze --contributions` for the command line: per envelope, each contributor's share of
its worst error, at the worst configuration and over the workspace (`text`), and the same as
a bar chart (`draw`).

A share is also the error's elasticity in that tolerance, ``(t_j / E) dE / dt_j``, so the
contributor with the largest share is the one to tighten first: taking 10 % off its
tolerance takes about share x 10 % off the worst error (to first order, while the worst
configuration stays where it is).
"""

import textwrap
from pathlib import Path

import numpy as np

from ..analysis.direct import Analysis, EnvelopeResult
from . import plot
from .report import percent, table

__all__ = ["draw", "text"]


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


def draw(a: Analysis, out: Path) -> None:
    """A group of bars per envelope, one bar per contributor: its share at the worst
    configuration; a whisker from the workspace median (dot) to the largest share (bar)."""
    plot.check_target(out)
    import matplotlib.pyplot as plt  # check_target has made sure of it (Agg backend)

    names = a.envelopes[0].workspace.names
    n, groups = len(names), len(a.envelopes)
    width = 0.8 / n
    top = 100 * max(max(r.workspace.largest.max(), r.contributions.shares.max())
                    for r in a.envelopes)
    bottom = 100 * min(0.0, *(r.contributions.shares.min() for r in a.envelopes),
                       *(r.workspace.median.min() for r in a.envelopes))
    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 + groups * (0.4 + 0.35 * n)), 4.8))
    for j, name in enumerate(names):
        x = np.arange(groups) - 0.4 + width * (j + 0.5)
        worst = [100 * r.contributions.shares[j] for r in a.envelopes]
        median = np.array([100 * r.workspace.median[j] for r in a.envelopes])
        largest = np.array([100 * r.workspace.largest[j] for r in a.envelopes])
        ax.bar(x, worst, width * 0.9, color=f"C{j % 10}", label=name)
        ax.errorbar(x, median, yerr=[np.zeros(groups), largest - median], fmt="o", ms=3,
                    color="k", capsize=2, lw=0.8, label="median to largest" if j == 0 else None)
    ax.axhline(0, color="0.3", lw=0.6)
    ax.set_ylim(bottom * 1.1, max(top, 1.0) * 1.3)  # room above the bars for the legend
    ax.set_xticks(np.arange(groups))
    # user text (labels, the title, joint names) drawn as typed: no "$" read as mathtext
    ax.set_xticklabels([f"[{r.index}] {r.envelope.label}" for r in a.envelopes], fontsize=8,
                       parse_math=False)
    ax.set_ylabel("share of the error (%)")
    ax.set_title(f"{textwrap.shorten(a.problem.title, 90)}\ncontributions, {a.semantics} "
                 f"semantics\nbars: at the worst configuration; whiskers: median to largest "
                 f"over {a.problem.size:,} configurations", fontsize=9, parse_math=False)
    plot.legend(ax, fontsize=8, ncols=min(n + 1, 4), loc="upper center")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    plot.save(fig, out)
