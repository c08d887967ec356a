"""Text of `toldesign prove` and `toldesign check-proof`: one table, and a verdict."""

import math

from .report import _tolerance_line, table

__all__ = ["check_text", "progress_line", "text"]

VERDICTS = {
    "proved": "PROVED: every envelope holds over the whole workspace and error box",
    "disproved": "DISPROVED: a configuration and joint error overrun an envelope (below)",
    "open": "OPEN: the budget ended between the bounds (a larger --budget or --gap closes it)",
}


def text(proof) -> str:
    """The proof's table (upper, lower, gap per envelope), the worst found, the verdict."""
    p = proof.problem
    rows = []
    for e in proof.envelopes:
        gap = "-" if math.isinf(e.gap) else f"{e.gap:.2e}"
        rows.append((e.index, e.envelope.label, e.status, f"{e.upper:.6f}", f"{e.lower:.6f}",
                     gap, f"{e.boxes:,}", f"{e.seconds:.1f} s"))
    lines = [f"{p.title}: proved bounds over {proof.domain} x the joint-error box "
             f"(through fk(q + dq); budget {proof.budget:g} s, gap {proof.gap:g})",
             _tolerance_line(p, proof.tolerances),
             table(("#", "envelope", "status", "upper", "lower", "gap", "boxes", "time"), rows)]
    names = p.robot.joint_names
    for e in proof.envelopes:
        if e.reduction is not None:
            lines += [f"  [{e.index}] {note}" for note in e.reduction.notes(names)]
    worst = max(proof.envelopes, key=lambda e: e.lower)
    lines.append(f"worst found: envelope [{worst.index}] at {worst.lower:.9f}, q = "
                 + _values(worst.configuration, p.robot, 1.0) + ", dq = "
                 + _values(worst.dq, p.robot, 1e3) + ", error = ("
                 + ", ".join(f"{v:.6g}" for v in worst.error) + ") m, rad")
    lines.append(VERDICTS[proof.status])
    return "\n".join(lines)


def _values(values, robot, scale: float) -> str:
    """Joint values: rad as deg (scale 1) or mrad (scale 1e3), m as m or mm."""
    out = []
    for v, joint in zip(values, robot.joints, strict=True):
        if joint.prismatic:
            out.append(f"{v * scale:.6g}" + (" mm" if scale != 1 else " m"))
        else:
            out.append(f"{v * 180 / math.pi:.6g} deg" if scale == 1 else f"{v * scale:.6g} mrad")
    return "(" + ", ".join(out) + ")"


def progress_line(state: dict) -> str:
    return (f"envelope {state['envelope']}: {state['boxes']:,} boxes, upper "
            f"{state['upper']:.6f}, lower {state['lower']:.6f} ({state['seconds']:.0f} s)")


def check_text(check) -> str:
    rows = [(e["index"], e["label"], f"{e['leaves']:,}", f"{e['codac']:,}", f"{e['iv']:,}",
             f"{e['upper']:.6f}") for e in check.envelopes]
    lines = [table(("#", "envelope", "leaves", "Codac", "iv", "upper"), rows),
             f"Codac {check.codac_seconds:.1f} s, mpmath iv {check.iv_seconds:.1f} s "
             "(processor time)"]
    if check.passed:
        lines.append("CONFIRMED: every leaf's bound recomputed at or below its stored one, "
                     "and the leaves tile the box")
    else:
        f = check.failure
        where = f" leaf {f['leaf']}" if "leaf" in f else ""
        lines.append(f"NOT CONFIRMED: envelope {f.get('envelope', '?')}{where}: {f['why']}")
    return "\n".join(lines)
