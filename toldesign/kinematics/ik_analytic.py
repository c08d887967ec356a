"""Closed-form inverse kinematics where a robot has one: the Universal Robots family.

A chain is a UR arm when, its fixed transforms multiplied together between the joints, it is

    B Rz(q1) Tz(d1) Rx(90 deg) Rz(q2) Tx(a2) Rz(q3) Tx(a3) Rz(q4) Tz(d4) Rx(90 deg)
      Rz(q5) Tz(d5) Rx(-90 deg) Rz(q6) F

for some lengths d1, a2, a3, d4, d5 (to 1e-12), any base B and any flange-to-tool F (standard
DH with alpha = 90, 0, 0, 90, -90, 0 deg; UR3 to UR16e and the Robotics Toolbox's UR models;
joint offsets are folded into the transforms before them). Its up to eight branches follow
in closed form (Hawkins, "Analytic inverse kinematics for the Universal Robots UR-5/UR-10
arms", 2013): q1 from the wrist point's distance to the base axis (two ways, the shoulder
offset d4), q5 from the tool axis's component across the arm (two), q6 from the flange's x
and y axes over sin q5, and the planar elbow of a2 and a3 (two), q4 closing the three
parallel axes.

`branches` returns them for many poses at once, vectorised; poses where the closed form is
degenerate (sin q5 near 0: the wrist singularity, q6 then free; an arccos argument within
1e-9 of +-1: two branches merging) are marked, for the numeric solver to take instead.
"""

from dataclasses import dataclass

import numpy as np

from .robot import Robot

__all__ = ["URArm", "ur_arm"]

DEGENERATE = 1e-9


@dataclass(frozen=True)
class URArm:
    """A UR arm's lengths and the fixed transforms before its first joint and after its
    last (`ur_arm` finds them)."""

    d1: float
    a2: float
    a3: float
    d4: float
    d5: float
    base: np.ndarray
    tool: np.ndarray

    def branches(self, targets: np.ndarray):
        """(M, 8, 6) every closed-form solution of tool poses `targets` (M, 4, 4), NaN where
        a branch does not exist, and (M,) whether a pose is degenerate."""
        # the wrist's frame after Rz(q6) and one unit along its z (any length serves: d6
        # cancels from the closed form), so that T06 = T Tool^-1 Tz(1)
        lift = np.eye(4)
        lift[2, 3] = 1.0
        T06 = np.linalg.inv(self.base) @ targets @ np.linalg.inv(self.tool) @ lift
        d6 = 1.0
        M = len(targets)
        out = np.full((M, 8, 6), np.nan)
        degenerate = np.zeros(M, dtype=bool)
        p05 = (T06 @ np.array([0.0, 0.0, -d6, 1.0]))[:, :3]
        with np.errstate(invalid="ignore", divide="ignore"):
            reach = self.d4 / np.hypot(p05[:, 0], p05[:, 1])
            degenerate |= np.abs(np.abs(reach) - 1) < DEGENERATE
            shoulder = np.arccos(reach)
            k = 0
            for s1 in (1, -1):
                q1 = np.arctan2(p05[:, 1], p05[:, 0]) + s1 * shoulder + np.pi / 2
                c1, n1 = np.cos(q1), np.sin(q1)
                R, p06 = T06[:, :3, :3], T06[:, :3, 3]
                across = (p06[:, 0] * n1 - p06[:, 1] * c1 - self.d4) / d6
                degenerate |= np.abs(np.abs(across) - 1) < DEGENERATE
                wrist = np.arccos(across)
                for s5 in (1, -1):
                    q5 = s5 * wrist
                    n5 = np.sin(q5)
                    q6 = np.arctan2((-R[:, 0, 1] * n1 + R[:, 1, 1] * c1) / n5,
                                    (R[:, 0, 0] * n1 - R[:, 1, 0] * c1) / n5)
                    T14 = (np.linalg.inv(_link(q1, self.d1, 0.0, np.pi / 2)) @ T06
                           @ np.linalg.inv(_link(q5, self.d5, 0.0, -np.pi / 2)
                                           @ _link(q6, d6, 0.0, 0.0)))
                    x, y = T14[:, 0, 3], T14[:, 1, 3]
                    cosine = (x * x + y * y - self.a2 ** 2 - self.a3 ** 2) / (
                        2 * self.a2 * self.a3)
                    degenerate |= np.abs(np.abs(cosine) - 1) < DEGENERATE
                    elbow = np.arccos(cosine)
                    q234 = np.arctan2(T14[:, 1, 0], T14[:, 0, 0])
                    for s3 in (1, -1):
                        q3 = s3 * elbow
                        q2 = np.arctan2(y, x) - np.arctan2(self.a3 * np.sin(q3),
                                                           self.a2 + self.a3 * np.cos(q3))
                        out[:, k] = np.stack([q1, q2, q3, q234 - q2 - q3, q5, q6], axis=1)
                        k += 1
        singular = np.abs(np.sin(out[..., 4])) < DEGENERATE
        degenerate |= np.any(singular & ~np.isnan(out[..., 4]), axis=1)
        return out, degenerate


def _link(theta, d, a, alpha):
    """(..., 4, 4) standard DH links rz(theta) tz(d) tx(a) rx(alpha)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    A = np.zeros(np.shape(theta) + (4, 4))
    A[..., 0, :] = np.stack([ct, -st * ca, st * sa, a * ct], axis=-1)
    A[..., 1, :] = np.stack([st, ct * ca, -ct * sa, a * st], axis=-1)
    A[..., 2, 1], A[..., 2, 2], A[..., 2, 3], A[..., 3, 3] = sa, ca, d, 1.0
    return A


def ur_arm(robot: Robot) -> URArm | None:
    """The robot as a UR arm, if its chain is one (see the module's docstring), else None."""
    if robot.dof != 6 or any(j.prismatic or j.geometric for j in robot.joints):
        return None
    fixed = [np.eye(4)]  # the fixed transform before joint 1, between joints, after joint 6
    order = []
    for e in robot.chain:
        step = _elementary(e.kind, e.axis, e.offset)
        if e.joint is None:
            fixed[-1] = fixed[-1] @ step
            continue
        if e.kind != "r" or e.axis != (0.0, 0.0, 1.0):
            return None
        fixed[-1] = fixed[-1] @ step  # a joint's offset: rz(q + theta) = rz(theta) rz(q)
        order.append(e.joint)
        fixed.append(np.eye(4))
    if order != list(range(6)):
        return None
    rx = {90: _elementary("r", (1.0, 0.0, 0.0), np.pi / 2),
          -90: _elementary("r", (1.0, 0.0, 0.0), -np.pi / 2)}
    lengths = []
    for F, turn, along in ((fixed[1], 90, 2), (fixed[2], None, 0), (fixed[3], None, 0),
                           (fixed[4], 90, 2), (fixed[5], -90, 2)):
        R = np.eye(3) if turn is None else rx[turn][:3, :3]
        expected = np.zeros(3)
        expected[along] = F[along, 3]
        if not (np.allclose(F[:3, :3], R, atol=1e-12) and np.allclose(F[:3, 3], expected,
                                                                      atol=1e-12)):
            return None
        lengths.append(float(F[along, 3]))
    d1, a2, a3, d4, d5 = lengths
    if abs(a2) < 1e-9 or abs(a3) < 1e-9:
        return None
    return URArm(d1, a2, a3, d4, d5, fixed[0], fixed[6])


def _elementary(kind: str, axis, value: float) -> np.ndarray:
    T = np.eye(4)
    a = np.asarray(axis, dtype=float)
    if kind == "t":
        T[:3, 3] = a * value
        return T
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    T[:3, :3] = np.eye(3) + np.sin(value) * K + (1 - np.cos(value)) * K @ K
    return T
