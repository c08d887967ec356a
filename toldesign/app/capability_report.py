"""The text of `toldesign yield`: worst case, RSS and Monte Carlo side by side, and Cp/Cpk.

Yields in percent, defects per million (DPM) with their 95 % intervals in brackets; joint
quantities in mm and mrad (`report.quantity`).
"""

from ..analysis.capability import Capability, YieldEstimate
from ..analysis.statistics import Yield
from .report import angle, fixed, length, quantity, table

__all__ = ["capability"]


def capability(c: Capability) -> str:
    """The side-by-side table (one line per envelope, then all at once) and the Cp/Cpk lines."""
    p = c.problem
    joints = p.robot.joints
    stop = (f"each 95 % interval within {_precision(c)}" if c.reached else
            f"stopped by the cap before each 95 % interval was within {_precision(c)}")
    lines = [f"{p.title}: yield of given tolerances, {c.distribution} joint errors, "
             f"{len(p.configurations):,} configurations, {c.draws:,} draws ({stop})",
             "tolerances: " + ", ".join(f"{j.name} = {quantity(v, j.unit)}"
                                        for j, v in zip(joints, c.tolerances, strict=True)),
             "sigma: " + ", ".join(f"{j.name} = {quantity(v, j.unit)}"
                                   for j, v in zip(joints, c.sigma, strict=True))]
    if c.mean.any():
        lines.append("mean: " + ", ".join(f"{j.name} = {quantity(v, j.unit)}"
                                          for j, v in zip(joints, c.mean, strict=True)))
    rows = [_row(f"[{e.index}] {e.envelope.label}", e.estimate) for e in c.envelopes]
    rows.append(_row("all at once", c.overall))
    lines.append(table(("envelope", "worst case", "RSS yield", "RSS DPM", "linearised MC",
                        "DPM [95 %]", "nonlinear MC", "DPM [95 %]"), rows))
    lines.append(f"worst case: {_box(c)}; RSS: normal theory of J dq; MC: Monte Carlo "
                 "through J dq and through fk(q + dq), the same draws")
    for e in c.envelopes:
        for r in e.rows:
            lines.append(f"[{e.index}] {r.component}: Cp {_index(r.cp_at_worst)}, Cpk "
                         f"{_index(r.cpk.worst)} at sample {r.worst_configuration} (least "
                         f"Cpk{_mean_error(e.envelope, r)}); over the workspace Cpk 5th "
                         f"percentile {_index(r.cpk.p5)}, median {_index(r.cpk.median)}")
    return "\n".join(lines)


def _box(c: Capability) -> str:
    """What the worst-case column is over: the uniform errors' own box, or the tolerances."""
    if c.box.over == "drawn":
        return ("the largest utilisation over the box the uniform errors are drawn from, "
                "mu +- sqrt(3) sigma (<= 1: inside at every draw)")
    return ("the largest utilisation over |dq| <= t (<= 1: inside at every sign; normal "
            "errors are unbounded: some draws exceed t)")


def _row(name: str, y: YieldEstimate) -> tuple:
    verdict = "inside" if y.worst_case_inside else "OUT"
    return (name, f"{fixed(y.worst_case)} {verdict}", f"{100 * y.rss:.4f} %",
            f"{1e6 * (1 - y.rss):.4g}", _percent(y.linear), _dpm(y.linear),
            _percent(y.nonlinear), _dpm(y.nonlinear))


def _mean_error(envelope, r) -> str:
    """', mean error +0.9 mrad' where the process is off centre (a mean shift), else ''."""
    if r.mean_error_at_worst == 0:
        return ""
    show = length if envelope.rows[0] < 3 else angle
    sign = "+" if r.mean_error_at_worst > 0 else "-"
    return f", mean error {sign}{show(abs(r.mean_error_at_worst))}"


def _percent(y: Yield) -> str:
    return f"{100 * y.fraction:.4f} %"


def _dpm(y: Yield) -> str:
    return (f"{1e6 * (1 - y.fraction):.4g} [{1e6 * (1 - y.high):.4g}, "
            f"{1e6 * (1 - y.low):.4g}]")


def _index(value: float) -> str:
    return fixed(value) if value < float("inf") else "inf (no spread)"


def _precision(c: Capability) -> str:
    text = f"+-{c.precision:g}"
    if c.relative_precision is not None:
        text += f" and +-{c.relative_precision:.0%} of DPM"
    return text
