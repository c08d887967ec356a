"""Joint groups that share one tolerance, and process limits on the groups' tolerances."""

from dataclasses import dataclass

import numpy as np

__all__ = ["Bounds", "Groups"]


@dataclass(frozen=True)
class Groups:
    """Joints sharing one tolerance: `members[g]` are joint indices of group `names[g]`."""

    names: tuple[str, ...]
    members: tuple[tuple[int, ...], ...]

    def matrix(self, dof: int) -> np.ndarray:
        """P (N, G): t = P g spreads the group tolerances g over their joints."""
        P = np.zeros((dof, len(self.names)))
        for g, joints in enumerate(self.members):
            P[list(joints), g] = 1.0
        return P

    @classmethod
    def each_joint(cls, robot) -> "Groups":
        """Every joint of `robot` (a Robot, or its joint names) its own group."""
        names = tuple(getattr(robot, "joint_names", robot))
        return cls(names, tuple((j,) for j in range(len(names))))


@dataclass(frozen=True)
class Bounds:
    """Per group [lower, upper] process limits on the tolerance, SI; 0 and inf if none."""

    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def none(cls, count: int) -> "Bounds":
        return cls(np.zeros(count), np.full(count, np.inf))
