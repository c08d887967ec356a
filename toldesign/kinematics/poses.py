"""Rotations and poses in numpy, vectorised over leading axes: the task space's algebra.

Conventions, the same as the rest of toldesign (`Robot.from_ets`' ``base`` and ``tool``):
roll-pitch-yaw angles give R = Rz(yaw) Ry(pitch) Rx(roll); a quaternion is (w, x, y, z);
a rotation vector is axis x angle (the matrix logarithm); a pose is a 4 x 4 homogeneous
matrix [[R, p], [0, 1]], p in m.
"""

import numpy as np

__all__ = ["align_z", "axis_angle", "homogeneous", "matrix_rpy", "quaternion_matrix",
           "rotation_log", "rpy_matrix", "slerp"]


def rpy_matrix(rpy) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) from (..., 3) angles (roll, pitch, yaw), rad.

    >>> import math
    >>> rpy_matrix([0.0, 0.0, math.pi / 2]).round(12).tolist()[0]  # yaw 90 deg: x -> y
    [0.0, -1.0, 0.0]
    """
    a = np.asarray(rpy, dtype=float)
    cr, sr = np.cos(a[..., 0]), np.sin(a[..., 0])
    cp, sp = np.cos(a[..., 1]), np.sin(a[..., 1])
    cy, sy = np.cos(a[..., 2]), np.sin(a[..., 2])
    R = np.empty(a.shape[:-1] + (3, 3))
    R[..., 0, :] = np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1)
    R[..., 1, :] = np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1)
    R[..., 2, :] = np.stack([-sp, cp * sr, cp * cr], -1)
    return R


def matrix_rpy(R) -> np.ndarray:
    """(roll, pitch, yaw) of R = Rz(yaw) Ry(pitch) Rx(roll), pitch in [-pi/2, pi/2]; at
    pitch = +-pi/2 (gimbal lock) roll is 0 and yaw takes the rest.

    >>> import math
    >>> rpy = [0.3, -0.2, 2.5]
    >>> matrix_rpy(rpy_matrix(rpy)).round(12).tolist()
    [0.3, -0.2, 2.5]
    """
    R = np.asarray(R, dtype=float)
    pitch = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    locked = np.abs(R[..., 2, 0]) > 1 - 1e-12
    roll = np.where(locked, 0.0, np.arctan2(R[..., 2, 1], R[..., 2, 2]))
    yaw = np.where(locked, np.arctan2(-R[..., 0, 1], R[..., 1, 1]),
                   np.arctan2(R[..., 1, 0], R[..., 0, 0]))
    return np.stack([roll, pitch, yaw], axis=-1)


def quaternion_matrix(quaternion) -> np.ndarray:
    """R of unit quaternions (..., 4) = (w, x, y, z); each is normalised first (a zero one
    gives NaN: the caller refuses it).

    >>> import math
    >>> h = math.sqrt(0.5)  # 90 deg about z
    >>> (quaternion_matrix([h, 0, 0, h]).round(12) + 0.0).tolist()[0]
    [0.0, -1.0, 0.0]
    """
    q = np.asarray(quaternion, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = (q[..., k] for k in range(4))
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, :] = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1)
    R[..., 1, :] = np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1)
    R[..., 2, :] = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)
    return R


def axis_angle(axis, angle) -> np.ndarray:
    """Rodrigues: the rotation by `angle` (...,) about the unit `axis` (..., 3)."""
    k = np.asarray(axis, dtype=float)
    theta = np.asarray(angle, dtype=float)[..., None, None]
    K = np.zeros(k.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = k[..., 2], -k[..., 1], k[..., 0]
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * (K @ K)


def rotation_log(R) -> np.ndarray:
    """The rotation vector w (axis x angle, |w| <= pi) with R = exp([w]x), (..., 3).

    Accurate at every angle: from the skew part where sin is large, from the symmetric
    part near pi.

    >>> import math
    >>> rotation_log(axis_angle([0.0, 0.0, 1.0], 3.0)).round(12).tolist()
    [0.0, 0.0, 3.0]
    """
    R = np.asarray(R, dtype=float)
    skew = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                     R[..., 1, 0] - R[..., 0, 1]], axis=-1) / 2  # sin(theta) * axis
    s = np.linalg.norm(skew, axis=-1)
    c = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)
    theta = np.arctan2(s, c)
    with np.errstate(invalid="ignore", divide="ignore"):
        factor = np.where(s > 1e-12, theta / np.where(s > 0, s, 1.0), 1.0)
    w = skew * factor[..., None]
    near_pi = c < -0.5  # sin small relative to the angle: the axis from R + R^T
    if np.any(near_pi):
        B = (R[near_pi] + np.swapaxes(R[near_pi], -1, -2)) / 2 - c[near_pi, None, None] * np.eye(3)
        # B = (1 - c) a a^T: its largest column is a multiple of the axis
        column = np.argmax(np.einsum("...ii->...i", B), axis=-1)
        a = np.take_along_axis(B, column[:, None, None], axis=-1)[..., 0]
        a /= np.linalg.norm(a, axis=-1, keepdims=True)
        sign = np.where(np.einsum("...i,...i->...", a, skew[near_pi]) < 0, -1.0, 1.0)
        w[near_pi] = a * (sign * theta[near_pi])[:, None]
    return w


def align_z(axis) -> np.ndarray:
    """The rotation taking z to the unit vector `axis` (3,) along the shortest arc (about
    x by pi for -z): the reference of a tool axis's roll.

    >>> align_z([0.0, 0.0, -1.0]).round(12).tolist()  # tool axis down: Rx(pi)
    [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]
    """
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    z = np.array([0.0, 0.0, 1.0])
    c = float(a @ z)
    if c < -1 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross(z, a)
    s = np.linalg.norm(v)
    if s < 1e-15:
        return np.eye(3)
    return axis_angle(v / s, np.arctan2(s, c))


def homogeneous(R, p) -> np.ndarray:
    """Poses (..., 4, 4) from rotations (..., 3, 3) and positions (..., 3)."""
    R, p = np.asarray(R, dtype=float), np.asarray(p, dtype=float)
    shape = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def slerp(Ra, Rb, s) -> np.ndarray:
    """Rotations from Ra (3, 3) to Rb at fractions s (K,): Ra exp(s log(Ra^T Rb))."""
    w = rotation_log(np.asarray(Ra).T @ np.asarray(Rb))
    angle = np.linalg.norm(w)
    s = np.asarray(s, dtype=float)
    if angle < 1e-15:
        return np.broadcast_to(np.asarray(Ra, dtype=float), s.shape + (3, 3)).copy()
    return np.asarray(Ra) @ axis_angle(np.broadcast_to(w / angle, s.shape + (3,)), s * angle)
