"""Expectations: what a problem file says its answers must be, so that a design is a test.

Each `[[expect]]` table of a problem file becomes one of these, resolved against the robot
and the allocation (joint and group names to indices, quantities to SI). `toldesign check`
evaluates them. They belong to the file that states them: `extends` never inherits them (a
child that changes the envelopes would inherit checks that no longer apply).

- `Tolerates`: given tolerances pass (or fail) every envelope under a semantics.
- `GroupTolerance`: a group's allocated tolerance (on one ray of a ratio sweep) is at least a
  value, or within `atol + rtol |value|` of it.
- `Budget`: the min-cost total stays at or under a budget.
- `CertifiedWithin`: the certified answer (valid over the continuous joint box) stays within
  a factor of the sampled one.
- `Proved`: given tolerances are proved to hold every envelope over the whole joint box x
  the whole joint-error box through fk(q + dq) (`Problem.prove`) within a time budget.
"""

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..kinematics.robot import Robot
from ..units import to_si
from .allocation import Allocation
from .tolerances import tolerance_vector

__all__ = ["Budget", "CertifiedWithin", "Expectation", "GroupTolerance", "Proved", "Tolerates",
           "build_expectations"]


@dataclass(frozen=True)
class Expectation:
    name: str  # a short label for the expectation's line
    why: str  # where its value and tolerance come from


@dataclass(frozen=True)
class Tolerates(Expectation):
    tolerances: np.ndarray  # (N,) SI
    semantics: str
    passes: bool  # True: every envelope must pass; False: some envelope must fail


@dataclass(frozen=True)
class GroupTolerance(Expectation):
    group: int
    semantics: str | None  # None: the allocation's
    ratio: float | None
    value: float  # SI
    at_least: bool  # True: tolerance >= value; False: |tolerance - value| <= atol + rtol value
    rtol: float
    atol: float  # SI


@dataclass(frozen=True)
class Budget(Expectation):
    max_cost: float
    semantics: str | None


@dataclass(frozen=True)
class CertifiedWithin(Expectation):
    factor: float
    semantics: str | None


@dataclass(frozen=True)
class Proved(Expectation):
    tolerances: np.ndarray  # (N,) SI
    budget: float  # seconds
    gap: float  # the proof's relative gap


def build_expectations(specs, robot: Robot, allocation: Allocation) -> list[Expectation]:
    """The file's `[[expect]]` tables, resolved; `InputError` naming `expect[i]` otherwise."""
    out = []
    for i, spec in enumerate(specs):
        where = f"expect[{i}]"
        name = spec.name or _default_name(spec)
        if spec.check in ("pass", "fail"):
            t = tolerance_vector(robot, spec.tolerances, field=f"{where}.tolerances")
            out.append(Tolerates(name, spec.why, t, spec.semantics, spec.check == "pass"))
        elif spec.check == "tolerance":
            out.append(_group_tolerance(spec, name, where, robot, allocation))
        elif spec.check == "proved":
            t = tolerance_vector(robot, spec.tolerances, field=f"{where}.tolerances")
            out.append(Proved(name, spec.why, t, spec.budget, spec.gap))
        elif spec.check == "budget":
            if allocation.objective != "min-cost":
                raise InputError(f"{where}.check", "a budget needs objective 'min-cost', not "
                                                   f"{allocation.objective!r}")
            out.append(Budget(name, spec.why, spec.max_cost, spec.semantics))
        else:
            out.append(CertifiedWithin(name, spec.why, spec.factor, spec.semantics))
    return out


def _group_tolerance(spec, name: str, where: str, robot: Robot,
                     allocation: Allocation) -> GroupTolerance:
    groups = allocation.groups
    if spec.group not in groups.names:
        raise InputError(f"{where}.group", f"no group {spec.group!r}; the groups are "
                                           f"{', '.join(groups.names)}")
    g = groups.names.index(spec.group)
    if allocation.ratios is not None and spec.ratio not in allocation.ratios:
        raise InputError(f"{where}.ratio", f"name one of the allocation's ratios "
                                           f"{', '.join(f'{r:g}' for r in allocation.ratios)}")
    if allocation.ratios is None and spec.ratio is not None:
        raise InputError(f"{where}.ratio", "the allocation sweeps no ratios")
    kind = robot.joints[groups.members[g][0]].quantity
    key = "at_least" if spec.at_least is not None else "within"
    values = {}
    for field, raw in ((key, getattr(spec, key)), ("atol", spec.atol)):
        try:
            values[field] = to_si(raw, kind)
        except InputError as exc:
            raise InputError(f"{where}.{field}", exc.message) from None
        if values[field] < 0:
            raise InputError(f"{where}.{field}", "cannot be negative")
    return GroupTolerance(name, spec.why, g, spec.semantics, spec.ratio, values[key],
                          key == "at_least", spec.rtol, values["atol"])


def _default_name(spec) -> str:
    semantics = getattr(spec, "semantics", None)
    on = f" ({semantics})" if semantics else ""
    if spec.check in ("pass", "fail"):
        return f"given tolerances {spec.check}{on}"
    if spec.check == "proved":
        return "given tolerances proved"
    if spec.check == "tolerance":
        ray = f" at k = {spec.ratio:g}" if spec.ratio is not None else ""
        return f"{spec.group}{ray}{on}"
    if spec.check == "budget":
        return f"total cost <= {spec.max_cost:g}{on}"
    return f"certified within x{spec.factor:g} of sampled{on}"
