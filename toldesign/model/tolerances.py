"""Joint-tolerance vectors from names and quantities ("q1=0.5mm", {"q4": "20 arcsec"})."""

import numpy as np

from ..errors import InputError
from ..kinematics.robot import Robot
from ..units import read

__all__ = ["MAX_TOLERANCE", "parse_assignment", "parse_assignments", "tolerance_vector"]


MAX_TOLERANCE = 1e100  # m or rad: beyond, J t overflows to inf (and inf is no JSON number)


def parse_assignments(texts, field: str = "tolerances") -> dict[str, str]:
    """{"q1": "0.5mm", ...} from ["q1=0.5mm", ...]; a joint given twice is an error."""
    values: dict[str, str] = {}
    for text in texts:
        name, value = parse_assignment(text, field)
        if name in values:
            raise InputError(f"{field} {name}", f"given twice ({values[name]!r} and {value!r})")
        values[name] = value
    return values


def parse_assignment(text: str, field: str = "tolerances") -> tuple[str, str]:
    """Split "q1=0.5mm" into ("q1", "0.5mm")."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip() or not value.strip():
        raise InputError(field, f"expected JOINT=VALUE such as q1=0.5mm, got {text!r}")
    return name.strip(), value.strip()


def tolerance_vector(robot: Robot, values: dict[str, object], field: str = "tolerances"):
    """(N,) tolerances in SI for the named joints; joints not named get 0 (exact)."""
    t = np.zeros(robot.dof)
    for name, value in values.items():
        if name not in robot.joint_names:
            raise InputError(_where(field, name), f"the robot has no joint {name!r}; its joints "
                                                f"are {', '.join(robot.joint_names)}")
        index = robot.joint_names.index(name)
        try:
            written = read(value, robot.joints[index].quantity)
        except InputError as exc:
            raise InputError(_where(field, name), exc.message) from None
        t[index] = written.si
        if t[index] < 0:
            raise InputError(_where(field, name), "a tolerance cannot be negative")
        if not t[index] <= MAX_TOLERANCE:
            raise InputError(_where(field, name), f"{written.show()} is no tolerance: at most "
                                                  f"{MAX_TOLERANCE:g} {robot.joints[index].unit}"
                                                  ", or errors overflow double precision")
    return t


def _where(field: str, name: str) -> str:
    """"tolerances q1" for an argument, "allocation.fixed.q1" for a file's table."""
    return f"{field}.{name}" if "." in field else f"{field} {name}"
