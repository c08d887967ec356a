"""A serial chain evaluated over boxes of configurations in interval arithmetic: per
variable its axis omega_k and position Jacobian column J_k in a frame, and the Hessian.

For a variable transform k (axis a_k, its frame's rotation W_k into the frame asked for,
d_k the vector from its origin to the tool point in its own frame): u_k = W_k a_k,
omega_k = u_k for a revolute joint (0 for a prismatic one), J_k = W_k (a_k x d_k)
(revolute) or u_k (prismatic), and H_jk = d2 p / dq_j dq_k = omega_j x J_k for j at or
before k in the chain (0 for a prismatic j; H symmetric). Base-frame rotations W_k are
products of the transforms before k (a forward pass), tool-frame ones and every d_k of the
transforms after k (a backward pass): each depends only on the joints it must, which keeps
the natural interval extension tight. Rotations about a coordinate axis keep their exact
structure (c, s, 0, 1); others take Rodrigues' form with the products a_i a_j enclosed.
"""

from functools import cached_property

import numpy as np

from ..kinematics.robot import Robot
from . import intervals as iv
from .intervals import Iv, point

__all__ = ["Chain", "cross", "stack"]


class Chain:
    """A robot's elementary transforms, evaluated over boxes of configurations in interval
    arithmetic: per variable, its axis and position Jacobian column in a frame, and the
    Hessian (module docstring)."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.dof = robot.dof
        self.transforms = robot.chain
        position = {e.joint: k for k, e in enumerate(robot.chain) if e.joint is not None}
        self.position = np.array([position[j] for j in range(self.dof)])
        self.revolute = np.array([robot.chain[position[j]].kind == "r"
                                  for j in range(self.dof)])
        self.axes = np.array([robot.chain[position[j]].axis for j in range(self.dof)])
        # first[j, k]: the variable of j and k that comes first in the chain
        first = np.where(self.position[:, None] <= self.position[None, :],
                         np.arange(self.dof)[:, None], np.arange(self.dof)[None, :])
        self.first = first
        self.second = np.where(first == np.arange(self.dof)[:, None],
                               np.arange(self.dof)[None, :], np.arange(self.dof)[:, None])

    @cached_property
    def _constant_rotations(self) -> dict[int, Iv]:
        """The rotation matrix of each transform without a variable, once (1, 3, 3)."""
        out = {}
        for k, e in enumerate(self.transforms):
            if e.kind == "r" and e.joint is None:
                angle = point(np.array([e.offset]))
                out[k] = _rotation(e.axis, iv.cos(angle), iv.sin(angle))
        return out

    def evaluate(self, Q: Iv, frames: set[str]) -> dict[str, tuple[Iv, Iv]]:
        """Per frame: (omega (n, N, 3), J (n, N, 3)) over the boxes Q (n, N)."""
        n = Q.shape[0]
        rotations = dict(self._constant_rotations)
        for k, e in enumerate(self.transforms):
            if e.kind == "r" and e.joint is not None:
                angle = Q[:, e.joint] + e.offset if e.offset else Q[:, e.joint]
                rotations[k] = _rotation(e.axis, iv.cos(angle), iv.sin(angle))
        lever = point(np.zeros((n, 3)))  # d: origin of the current frame -> tool point
        turn = point(np.broadcast_to(np.eye(3), (n, 3, 3)))  # current frame -> tool frame
        levers, tool_turns = [None] * self.dof, [None] * self.dof
        for k in range(len(self.transforms) - 1, -1, -1):
            e = self.transforms[k]
            if e.kind == "t":
                value = Q[:, e.joint] + e.offset if e.joint is not None else (
                    point(np.full(n, e.offset)))
                lever = lever + value[:, None] * np.asarray(e.axis)
            else:
                lever = _matvec(rotations[k], lever)
                if "tool" in frames:
                    turn = _matmul(turn, _transpose(rotations[k]))
            if e.joint is not None:
                levers[e.joint], tool_turns[e.joint] = lever, turn
        out = {}
        if "tool" in frames:
            out["tool"] = self._columns(tool_turns, levers)
        if "base" in frames:
            turn = point(np.broadcast_to(np.eye(3), (n, 3, 3)))  # current frame -> base
            base_turns = [None] * self.dof
            for k, e in enumerate(self.transforms):
                if e.joint is not None:
                    base_turns[e.joint] = turn
                if e.kind == "r":
                    turn = _matmul(turn, rotations[k])
            out["base"] = self._columns(base_turns, levers)
        return out

    def _columns(self, turns: list[Iv], levers: list[Iv]) -> tuple[Iv, Iv]:
        """omega and J (n, N, 3) from each variable's frame rotation and lever."""
        omega, J = [], []
        for j in range(self.dof):
            axis = self.axes[j]
            u = _matvec(turns[j], point(axis))
            if self.revolute[j]:
                omega.append(u)
                J.append(_matvec(turns[j], _cross_constant(axis, levers[j])))
            else:
                omega.append(point(np.zeros(u.shape)))
                J.append(u)
        return stack(omega, axis=1), stack(J, axis=1)

    def hessian(self, omega: Iv, J: Iv) -> Iv:
        """H (n, N, N, 3): d2p / dq_j dq_k = omega_first x J_second (0 if the first is
        prismatic), first the one of j, k that comes first in the chain."""
        H = cross(omega[:, self.first], J[:, self.second])
        keep = self.revolute[self.first][None, :, :, None]
        return Iv(np.where(keep, H.lo, 0.0), np.where(keep, H.hi, 0.0))


def _rotation(axis, c: Iv, s: Iv) -> Iv:
    """The rotation by an angle of cosine c and sine s about a unit axis, (n, 3, 3):
    exact structure (c, s, 0, 1) about a coordinate axis, else Rodrigues' c I + s K +
    (1 - c) a a^T with the products a_i a_j enclosed."""
    a = np.asarray(axis, dtype=float)
    n = c.shape[0]
    if np.count_nonzero(a) == 1:  # about +-e_i: the turn by +-angle about e_i
        i = int(np.flatnonzero(a)[0])
        s = s if a[i] > 0 else -s
        j, k = (i + 1) % 3, (i + 2) % 3
        one, zero = point(np.ones(n)), point(np.zeros(n))
        entries = {(i, i): one, (j, j): c, (k, k): c, (j, k): -s, (k, j): s,
                   (i, j): zero, (i, k): zero, (j, i): zero, (k, i): zero}
    else:
        K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        entries = {}
        for i in range(3):
            for j in range(3):
                outer = point(np.full(n, a[i])) * a[j]
                entries[i, j] = outer + ((1.0 if i == j else 0.0) - outer) * c + s * K[i, j]
    return stack([stack([entries[i, j] for j in range(3)], axis=-1) for i in range(3)],
                  axis=-2)


def _matmul(A: Iv, B: Iv) -> Iv:
    return (A[..., :, :, None] * B[..., None, :, :]).sum(axis=-2)


def _matvec(A: Iv, v: Iv) -> Iv:
    return (A * v[..., None, :]).sum(axis=-1)


def _transpose(A: Iv) -> Iv:
    return Iv(np.swapaxes(A.lo, -1, -2), np.swapaxes(A.hi, -1, -2))


def cross(u: Iv, v: Iv) -> Iv:
    """u x v over the last axis (broadcasting)."""
    return stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
                   u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                   u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], axis=-1)


def _cross_constant(a: np.ndarray, v: Iv) -> Iv:
    """a x v for an exact constant a."""
    return cross(point(np.broadcast_to(a, v.shape)), v)


def stack(items: list[Iv], axis: int) -> Iv:
    return Iv(np.stack([x.lo for x in items], axis=axis), np.stack([x.hi for x in items],
                                                                      axis=axis))
