"""A task workspace's continuous coordinates: what `--certify` searches between the samples.

The unit cube [0, 1]^d of the workspace's task coordinates (its held ones fixed): a cell's
own (`task_cell`), a path's length s (over its whole length) and self-motion value, a
trajectory's time between its first and last sample. At a unit point it gives the poses and
the self-motion joint's value, for IK to turn into configurations on the branch followed,
or, for a trajectory, the configuration itself: linear in each joint between samples.
"""

import numpy as np

__all__ = ["Continuous"]


class Continuous:
    """The unit cube of a task workspace (`task_space.Bound`; see the module's docstring)."""

    def __init__(self, bound):
        self.bound = bound
        kind = bound.spec.kind
        if kind == "cell":
            self.limits = bound.unit_limits
        elif kind == "path":
            self.limits = np.array([[0.0, 1.0]] + ([[0.0, 1.0]] if bound.held is not None
                                                   else []))
        else:
            self.limits = np.array([[0.0, 1.0]])
        self.kind = kind

    @property
    def dim(self) -> int:
        return len(self.limits)

    def poses(self, u: np.ndarray):
        """(T (K, 4, 4), held values (K,) or None) at unit points u (K, d)."""
        b = self.bound
        if self.kind == "cell":
            T, held, _, _ = b.of_unit(u)
            return T, held
        T = b.spec.source.pose_at(u[:, 0] * b.spec.source.length)
        held = None
        if b.held is not None:
            lo, hi = b.held_range
            held = lo + (hi - lo) * u[:, 1]
        return T, held

    def configurations(self, u: np.ndarray) -> np.ndarray:
        """A trajectory's configurations at unit points u (K, 1): linear between samples."""
        Q = self.bound.resolved.configurations
        x = np.clip(u[:, 0], 0, 1) * (len(Q) - 1)
        i = np.minimum(np.floor(x).astype(int), max(len(Q) - 2, 0))
        f = (x - i)[:, None]
        return Q[i] * (1 - f) + Q[np.minimum(i + 1, len(Q) - 1)] * f

    def units_of(self, resolved) -> np.ndarray:
        """The unit points (K, d) of the resolved configurations."""
        if self.kind in ("cell", "trajectory"):
            return resolved.unit
        s = resolved.coordinates[:, 0] / self.bound.spec.source.length
        if self.bound.held is None:
            return s[:, None]
        lo, hi = self.bound.held_range
        return np.column_stack([s, (resolved.coordinates[:, 1] - lo) / (hi - lo)
                                if hi > lo else np.zeros(len(s))])
