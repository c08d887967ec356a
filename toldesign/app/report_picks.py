"""What `toldesign report` shows where its options say nothing, and what it must say in words.

- The result of a ratio sweep (`binding_result`): the binding ray, the one where every group
  binds: the rays' allocations all sit on the domain's boundary, but at k = 100 the
  revolute group's share of the limiting envelope's worst error is 0.1 % (its tolerance could
  grow without the error noticing) and at k = 0.001 the prismatic group's is 1 %. The ray
  whose smallest group share is largest is the one at which the groups trade against each
  other, and the one whose map and contributions say the most (the paper's robot: k = 0.1,
  55 % and 45 %).
- The map's joints (`map_joints`): the two along which the worst utilisation of the
  tolerances varies most over the workspace samples (`analysis.utilisation_map.
  joint_variation`), not the two with the largest shares of the error: a prismatic joint
  can carry the largest share and change nothing (it moves no Jacobian), as can a base
  rotation under an envelope that turns with the arm.
- The map's cells over 1 at tolerances that passed on the samples (`overrun`): the grid and
  its draws reach configurations between the samples; said, with what to do.
- The yield (`YIELD_PRECISION`, `yield_reading`): drawn until each 95 % interval of the
  defects per million is narrower than the estimate itself (or the draws run out), and
  said to be uninformative where it is not.
"""

import numpy as np

from ..analysis.utilisation_map import VARIATION_SAMPLES, joint_variation
from ..model.problem import Problem
from .report import fixed, percent

__all__ = ["YIELD_PRECISION", "binding_result", "map_joints", "overrun", "yield_reading"]

# the half-width of each DPM interval at most half the DPM: the interval narrower than it
YIELD_PRECISION = 0.5


def binding_result(problem: Problem, solution) -> tuple[int, str]:
    """The result the report is about, and why: the ray whose smallest group share of its
    limiting envelope's worst error (at the worst configuration) is largest, the first of
    equals; '' as the reason when the solve has one result."""
    results = solution.results
    if len(results) == 1:
        return 0, ""
    members = problem.allocation.groups.members
    names = problem.allocation.groups.names
    shares = []
    for r in results:
        analysis = problem.analyze(r.tolerances, semantics=solution.semantics)
        worst = analysis.envelopes[r.active.envelope].contributions.shares
        shares.append([float(sum(worst[j] for j in m)) for m in members])
    k = int(np.argmax([min(s) for s in shares]))
    split = ", ".join(f"{n} {percent(v)}" for n, v in zip(names, shares[k], strict=True))
    ratio = results[k].ratio
    which = f"k1/k2 = {ratio:g}" if ratio is not None else f"result {k}"
    others = "; ".join(f"{r.ratio:g}: {percent(min(s))}" for r, s in zip(results, shares,
                                                                         strict=True)
                       if r.ratio is not None)
    return k, (f"The sections below are about the binding ray, {which} (result {k} of "
               f"{len(results)}): the one where every group binds, its smallest share of the "
               f"limiting envelope's worst error being the largest of the rays ({split}). "
               f"The smallest group share per ray: {others}. --result chooses another.")


def map_joints(problem: Problem, tolerances, semantics) -> tuple[list[str], str]:
    """The moving joints by how much of the worst utilisation's variation over the samples
    each explains alone (most first), and the sentence that says so for the first two."""
    shares = joint_variation(problem, tolerances, semantics)
    ranked = list(shares)
    if len(ranked) < 2:
        return ranked, ""
    first, second, *rest = ranked
    samples = min(problem.size, VARIATION_SAMPLES)
    rest_text = (f"; the others at most {percent(shares[rest[0]])}" if rest else "")
    return ranked, (f"The map is over {first} and {second}: of the moving joints, the two "
                    f"along which the worst utilisation of these tolerances varies most over "
                    f"the {samples:,} workspace samples (share of its variance each explains "
                    f"alone: {first} {percent(shares[first])}, {second} "
                    f"{percent(shares[second])}{rest_text}). --map-x and --map-y choose "
                    "others.")


def overrun(m, passed: bool, certified: bool, samples: int) -> str:
    """The sentence for map cells over 1 when the tolerances passed on the samples, with
    what to do; '' when no cell is over or the analysis failed anyway (its table says so)."""
    over = int(np.sum(m.over.any(axis=0)))
    if not over or not passed:
        return ""
    worst = float(np.nanmax(m.values))
    head = (f"{over} of {m.values.size} map cells exceed 1 (up to {fixed(worst)}), though "
            f"these tolerances pass on the {samples:,} workspace samples: the map's grid and "
            f"draws reach configurations between the samples, where they overrun.")
    if certified:
        return (head + " The allocation is certified over the continuous joint box to "
                "1 + 1e-6: an excess within that is the certificate's tolerance.")
    return (head + " Certify the allocation (toldesign report ... --certify, which searches "
                   "the continuous joint box and re-solves until nothing overruns), or solve "
                   "on more workspace samples (--samples).")


def yield_reading(c) -> list[str]:
    """What the yield's Monte Carlo says, in words: how far it drew; the estimates that saw
    no defect (a bound only); and each whose 95 % interval of the defects per million is
    not narrower than the estimate itself (uninformative)."""
    rows = [(f"[{e.index}] {e.envelope.label}", e.estimate) for e in c.envelopes]
    rows.append(("all envelopes at once", c.overall))
    flawless, vague = [], []
    for name, estimate in rows:
        for how, y in (("nonlinear", estimate.nonlinear), ("linearised", estimate.linear)):
            dpm, low, high = (1e6 * (1 - v) for v in (y.fraction, y.high, y.low))
            if dpm == 0:
                flawless.append((f"{name} ({how})", high))
            elif high - low >= dpm:
                vague.append(f"{name} ({how}): [{low:.4g}, {high:.4g}] about {dpm:.4g}")
    lines = [f"The Monte Carlo drew {c.draws:,} draws, "
             + ("until each 95 % interval of the defects per million was narrower than the "
                "estimate itself." if c.reached else "the cap (--max-draws), before every "
                                                     "interval was narrower than its estimate.")]
    if flawless:
        which = ("every estimate, nonlinear and linearised" if len(flawless) == 2 * len(rows)
                 else _listed([n for n, _ in flawless]))
        lines.append(f"No defect in {c.draws:,} draws for {which}"
                     f": a bound only, fewer than {max(b for _, b in flawless):.3g} defects per "
                     "million (95 %).")
    if vague:
        lines.append("Uninformative, the 95 % interval of the defects per million wider than "
                     f"the estimate itself: {'; '.join(vague)}. Read the RSS column, or "
                     "raise --max-draws.")
    return lines


def _listed(names: list[str]) -> str:
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} and {names[-1]}"
