"""What a proof over the joint box may leave out: joints that do not change an envelope's
error, and revolute ranges beyond one turn.

Each rule is read off the chain's structure, exactly (no tolerance):

- A prismatic joint with no moving rotation before it in the chain translates everything
  after it rigidly: p(q + dq) - p(q) and every rotation are the same whatever its value, so
  it is held at the middle of its range (its error still counts).
- A leading rotation (every moving transform before it a prismatic joint without
  tolerance) turns the whole error vector with it: a tool-frame envelope does not see it,
  nor does a sphere's norm; held. A base-frame prism whose two half-widths across the
  rotation's axis are equal, the axis a base axis (no fixed rotation before it), and the
  joint's range at least pi/2, sees the error turned about that axis: over the range the
  largest of |e_a|, |e_b| across it is the norm of (e_a, e_b) (some turn puts the vector
  on an axis), so the prism is proved as that norm and the component along the axis
  (`pivot`, the base axis), the joint held.
- The last moving rotation, when only translations follow it and it turns about the tool
  axis of a cone or a triangle, leaves that axis's tilt and the rotation about it unchanged
  (R = G Rot(q), and conjugating by a rotation about the axis keeps both): held.
- A revolute joint whose range spans 2 pi or more repeats itself: proved over
  [lower, lower + 2 pi] (2 pi rounded up).
"""

import math
from dataclasses import dataclass

import numpy as np

from ..kinematics.robot import Robot
from ..model.envelopes import AXIS_INDEX, PERPENDICULAR, Envelope
from .intervals import up

__all__ = ["TURN", "Reduction", "reduce"]

TURN = float(up(2 * math.pi))  # the double just above 2 pi


@dataclass(frozen=True)
class Reduction:
    """The box a proof of one envelope covers (N, 2), and why it is smaller than the joint
    box: the variables held (their error counts, their value does not) and the revolute
    joints proved over one turn."""

    box: np.ndarray
    held: tuple[int, ...]
    periodic: tuple[int, ...]
    pivot: tuple[int, int] | None = None  # (joint, base axis) of a prism's turn (docstring)

    def notes(self, names: list[str]) -> list[str]:
        out = [f"{names[j]} does not change this envelope's error: held at "
               f"{self.box[j, 0]:.6g}" for j in self.held]
        out += [f"{names[j]} spans a full turn: proved over one" for j in self.periodic]
        if self.pivot is not None:
            axis = "xyz"[self.pivot[1]]
            out.append(f"{names[self.pivot[0]]} turns the error about the base {axis} axis: "
                       f"proved as the norm across {axis} and the component along it")
        return out

    def to_dict(self, names: list[str]) -> dict:
        return {"box": self.box.tolist(), "held": [names[j] for j in self.held],
                "periodic": [names[j] for j in self.periodic],
                "pivot": None if self.pivot is None else {"joint": names[self.pivot[0]],
                                                         "axis": "xyz"[self.pivot[1]]}}


def reduce(robot: Robot, envelope: Envelope, t: np.ndarray) -> Reduction:
    """The box to prove `envelope` over for tolerances t (module docstring)."""
    box = robot.limits.copy()
    held = set()
    moving = [(k, e) for k, e in enumerate(robot.chain) if e.joint is not None]
    rotated = False
    for _, e in moving:
        if e.kind == "r":
            rotated = True
        elif not rotated:
            held.add(e.joint)
    leading = _leading_rotation(moving, t)
    pivot = None
    if leading is not None and (envelope.frame == "tool" or envelope.kind == "sphere"):
        held.add(leading)
    elif leading is not None and envelope.kind == "prism":
        pivot = _pivot(robot, envelope, leading)
        if pivot is not None:
            held.add(leading)
    last = _last_rotation(robot, envelope)
    if last is not None:
        held.add(last)
    held = sorted(j for j in held if box[j, 1] > box[j, 0])
    for j in held:
        box[j] = 0.5 * (box[j, 0] + box[j, 1])
    periodic = []
    for j, joint in enumerate(robot.joints):
        if joint.type == "revolute" and j not in held and box[j, 1] - box[j, 0] >= TURN:
            box[j, 1] = min(float(up(box[j, 0] + TURN)), box[j, 1])
            periodic.append(j)
    return Reduction(box, tuple(held), tuple(periodic), pivot)


def _pivot(robot: Robot, envelope: Envelope, joint: int) -> tuple[int, int] | None:
    """(joint, base axis) if the leading rotation `joint` turns a base-frame prism's error
    about a base axis across which its half-widths are equal, over pi/2 or more."""
    for e in robot.chain:
        if e.joint == joint:
            axis = np.abs(np.asarray(e.axis))
            break
        if e.kind == "r":  # a fixed rotation before it: the axis is not a base axis as given
            return None
    if np.count_nonzero(axis) != 1 or axis.max() != 1.0:
        return None
    a = int(np.argmax(axis))
    across = [envelope.limits[(a + 1) % 3], envelope.limits[(a + 2) % 3]]
    lower, upper = robot.limits[joint]
    if across[0] != across[1] or not upper - lower >= np.pi / 2:
        return None
    return joint, a


def _leading_rotation(moving, t) -> int | None:
    """The first moving rotation, if every moving transform before it is a prismatic joint
    without tolerance."""
    for _, e in moving:
        if e.kind == "r":
            return e.joint
        if t[e.joint] > 0:
            return None
    return None


def _last_rotation(robot: Robot, envelope: Envelope) -> int | None:
    """The last moving rotation, if only translations follow it and it turns about the
    axis of a cone or triangle (exactly +-that axis)."""
    if envelope.kind == "cone":
        rows = tuple(r - 3 for r in envelope.rows)
        axis = next(a for a, r in PERPENDICULAR.items() if tuple(r) == rows)
    elif envelope.kind == "triangle":
        axis = "xyz"[envelope.rows[0] - 3]
    else:
        return None
    for e in reversed(robot.chain):
        if e.kind == "r" and e.joint is None:
            return None
        if e.kind == "r":
            unit = np.zeros(3)
            unit[AXIS_INDEX[axis]] = 1.0
            return e.joint if np.all(np.abs(e.axis) == unit) else None
    return None
