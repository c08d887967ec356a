"""The joint errors' distribution for a yield analysis: each joint's mean and spread.

Given tolerances t, joint j's error is dq_j = mu_j + sigma_j X_j with X_j independent,
standard normal or uniform on [-sqrt 3, sqrt 3] (unit variance either way):

- sigma_j: the `[allocation.statistical] sigma` table's value for joint j, else the default
  of `Statistical`: t_j / z_t (normal) or t_j / sqrt 3 (uniform: dq_j on [-t_j, t_j]);
- mu_j = shift_j t_j, the mean shift a fraction of the tolerance (`mean_shift`: one number
  for every joint or a table joint -> number, default 0), between -1 and 1.

`statistical` solves keep sigma_j = t_j / z_t and no shift: these parameters describe a
process given tolerances, which only the yield analysis (`analysis.capability`) reads.
"""

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..kinematics.robot import Robot
from ..units import to_si
from .semantics import Statistical
from .tolerances import MAX_TOLERANCE

__all__ = ["JointErrors", "build_joint_errors"]


@dataclass(frozen=True)
class JointErrors:
    """A process's joint errors: distribution, given sigmas (nan: the default), mean shifts."""

    statistical: Statistical  # the distribution and z_t of the default sigmas
    sigma: np.ndarray  # (N,) SI; nan where sigma_j defaults to t_j / z_t (or t_j / sqrt 3)
    mean_shift: np.ndarray  # (N,) fractions of t_j
    field: str = "allocation.statistical"  # where sigma and mean_shift were given

    @classmethod
    def defaults(cls, statistical: Statistical, dof: int) -> "JointErrors":
        """No sigma given (each t_j / z_t, or t_j / sqrt 3 if uniform) and no mean shift: what
        an `Allocation` built without joint errors stands for."""
        return cls(statistical, np.full(dof, np.nan), np.zeros(dof))

    @property
    def distribution(self) -> str:
        return self.statistical.distribution

    def moments(self, t: np.ndarray, names) -> tuple[np.ndarray, np.ndarray]:
        """(mu, sigma), each (N,) SI, for tolerances t; `names` the joints, for errors.

        A sigma given for a joint whose tolerance is 0 is refused: t_j = 0 means exact, and
        the worst case beside the yield would not see that joint's spread."""
        t = np.asarray(t, dtype=float)
        given = ~np.isnan(self.sigma)
        for j in np.flatnonzero(given & (t == 0) & (self.sigma > 0)):
            raise InputError(f"{self.field}.sigma.{names[j]}",
                             f"joint {names[j]} has no tolerance (0, exact): give it one, or "
                             "drop its sigma")
        default = t * (1 / self.statistical.z_t if self.distribution == "normal"
                       else 1 / math.sqrt(3))
        return self.mean_shift * t, np.where(given, self.sigma, default)

    def draw(self, mu: np.ndarray, sigma: np.ndarray, count: int, rng) -> np.ndarray:
        """(count, N) joint errors mu + sigma X, X standard normal or uniform with unit
        variance, from numpy Generator `rng`."""
        if self.distribution == "normal":
            X = rng.standard_normal((count, len(mu)))
        else:
            X = rng.uniform(-math.sqrt(3), math.sqrt(3), (count, len(mu)))
        return mu + sigma * X

    def to_dict(self, names) -> dict:
        """The given sigmas (SI) and mean shifts, by joint name."""
        return {"distribution": self.distribution,
                "sigma": {n: float(s) for n, s in zip(names, self.sigma, strict=True)
                          if not np.isnan(s)},
                "mean_shift": dict(zip(names, self.mean_shift.tolist(), strict=True))}


def build_joint_errors(robot: Robot, statistical: Statistical | None = None,
                       sigma: Mapping[str, object] | None = None, mean_shift: object = 0.0,
                       field: str = "allocation.statistical") -> JointErrors:
    """Resolve `sigma` ({joint: quantity}) and `mean_shift` (a number, or {joint: number})
    against `robot`; `InputError` naming `field`.sigma.JOINT or `field`.mean_shift(.JOINT).
    """
    names = robot.joint_names
    if sigma is None:
        sigma = {}
    if not isinstance(sigma, Mapping):
        raise InputError(f"{field}.sigma", "give a table joint -> quantity, e.g. "
                                           "{ q1 = '0.1 mm' }")
    given = np.full(robot.dof, np.nan)
    for name, value in sigma.items():
        where = f"{field}.sigma.{name}"
        j = _joint(names, name, where)
        try:
            given[j] = to_si(value, robot.joints[j].quantity)
        except InputError as exc:
            raise InputError(where, exc.message) from None
        if not 0 <= given[j] <= MAX_TOLERANCE:
            raise InputError(where, f"a standard deviation must be between 0 and "
                                    f"{MAX_TOLERANCE:g} {robot.joints[j].unit}, got {value!r}")
    shift = np.zeros(robot.dof)
    if isinstance(mean_shift, Mapping):
        for name, value in mean_shift.items():
            where = f"{field}.mean_shift.{name}"
            shift[_joint(names, name, where)] = _fraction(value, where)
    else:
        shift[:] = _fraction(mean_shift, f"{field}.mean_shift")
    return JointErrors(statistical or Statistical(), given, shift, field)


def _joint(names, name: str, where: str) -> int:
    if name not in names:
        raise InputError(where, f"the robot has no joint {name!r}; its joints are "
                                f"{', '.join(names)}")
    return names.index(name)


def _fraction(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            -1 <= value <= 1):  # also refuses nan
        raise InputError(where, f"a mean shift is a fraction of the tolerance, a number "
                                f"between -1 and 1; got {value!r}")
    return float(value)
