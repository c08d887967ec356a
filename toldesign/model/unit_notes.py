"""Bare numbers very likely meant in another unit than the SI they are read in.

A bare number (one written without a unit) is SI: m, rad. Where one is very likely meant in
another unit, the tool says so, naming the field and what it read (`errors.doubt`: a
`toldesign: note:` line, or a refusal under strict); a value written with a unit is taken as
meant. Two kinds are noted here:

- an angle of the robot (a DH alpha or theta, an ETS rotation's constant, a base or tool
  rpy) or a revolute joint's limit with |value| > 2 pi (by 1e-9: a URDF's 6.28318530718 is
  one turn): degrees, most likely (`angle_notes`, when the problem is loaded);
- an envelope's length (a prism's half-width, a sphere's radius) larger than a tenth of the
  robot's reach, the largest distance of the tool point from the base origin over the
  workspace's samples: millimetres, most likely (`envelope_notes`, when the problem is first
  analysed or solved: it needs the kinematics).

The synthesis layer notes the symptoms such a slip leaves in an optimum (no envelope limits
it; a group that moves no envelope sits on its bound: `synthesis.objectives`).
"""

import math

import numpy as np

from ..kinematics import ets
from ..kinematics.robot import Robot
from ..units import Written, read
from .schema import LIMIT_KEYS, ProblemFile

__all__ = ["REACH_SHARE", "TURN", "angle_notes", "envelope_notes", "reach"]

TURN = 2 * math.pi * (1 + 1e-9)
REACH_SHARE = 0.1  # an envelope's length above this share of the reach is noted


def angle_notes(data: dict, spec: ProblemFile, robot: Robot,
                urdf_label: str = "robot.urdf") -> list[tuple[str, str]]:
    """(field, message) for each bare angle of the robot over a turn: the file's tables
    `data` as validated into `spec`, and the `robot` built from them (its joints' limits as
    written, a URDF's included, named `urdf_label`)."""
    notes = []
    raw = data["robot"]
    listed = {j.name: k for k, j in enumerate(spec.robot.joints)}
    for k in range(len(spec.robot.joints)):
        for key in ("alpha", "theta"):
            value = raw["joints"][k].get(key)
            if value is not None and _over_a_turn(read(value, "angle")):
                notes.append((f"robot.joints[{k}].{key}", _degrees_likely(value)))
    if spec.robot.ets is not None:
        for transform, written in ets.written_constants(spec.robot.ets):
            if transform[0] == "r" and _over_a_turn(written):
                notes.append(("robot.ets", f"{transform}: {_degrees_likely(written.si)}"))
    for pose in ("base", "tool"):
        rpy = raw.get(pose, {}).get("rpy", ())
        for name, value in zip(("roll", "pitch", "yaw"), rpy, strict=False):
            if _over_a_turn(read(value, "angle")):
                notes.append((f"robot.{pose}.rpy ({name})", _degrees_likely(value)))
    for joint in robot.moving:
        if joint.prismatic or joint.written is None or not any(
                _over_a_turn(w) for w in joint.written):
            continue
        where = (f"robot.joints[{listed[joint.name]}].limits"
                 if spec.robot.joints and joint.name in listed and
                 spec.robot.joints[listed[joint.name]].limits is not None
                 else f"{urdf_label}: joint {joint.name} <limit>")
        low, high = (w.si for w in joint.written)
        notes.append((where, f"[{low:g}, {high:g}] is read as radians "
                             f"([{math.degrees(low):.4g}, {math.degrees(high):.4g}] deg), as "
                             f"a bare number is SI: more than a turn, so degrees are likely "
                             f"meant; write [\"{low:g} deg\", \"{high:g} deg\"] if they are, "
                             f"[\"{low:g} rad\", \"{high:g} rad\"] if radians are"))
    return notes


def _over_a_turn(written: Written) -> bool:
    return written.bare and abs(written.si) > TURN


def _degrees_likely(value) -> str:
    return (f"{value:g} is read as {value:g} rad ({math.degrees(value):.4g} deg), as a bare "
            f"number is SI: more than a turn, so degrees are likely meant; write "
            f"\"{value:g} deg\" if they are, \"{value:g} rad\" if radians are")


def reach(robot: Robot, Q: np.ndarray) -> float:
    """The largest distance of the tool point from the base origin over configurations Q."""
    return float(np.linalg.norm(robot.fk(Q)[:, :3, 3], axis=1).max()) if len(Q) else 0.0


def envelope_notes(envelopes, reach_m: float) -> list[tuple[str, str]]:
    """(field, message) for each bare length of an envelope above REACH_SHARE of the robot's
    reach `reach_m` (m); none for a robot whose tool point stays at the base origin."""
    notes = []
    if not reach_m > 0:
        return notes
    for i, envelope in enumerate(envelopes):
        key = LIMIT_KEYS.get(envelope.kind)
        if envelope.written is None or key not in ("half_widths", "radius"):
            continue
        for k, written in enumerate(envelope.written):
            if written.bare and written.si > REACH_SHARE * reach_m:
                where = f"envelopes[{i}].{key}" + (f"[{k}]" if key == "half_widths" else "")
                notes.append((where, f"{written.si:g} is read as {written.si:g} m, as a bare "
                                     f"number is SI: more than a tenth of the robot's reach "
                                     f"({reach_m:.4g} m, the farthest its tool point gets "
                                     f"from the base over the samples), so millimetres are "
                                     f"likely meant; write \"{written.si:g} mm\" if they are, "
                                     f"\"{written.si:g} m\" if metres are"))
    return notes
