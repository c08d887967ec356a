"""What an inverse analysis allocates: groups, objective, ratios or costs, fixed joints, limits.

`build_allocation` resolves names against a robot (joint names -> indices, quantities -> SI,
cost tables -> cost models) and refuses what cannot be honoured, naming the field; problem
files and Python callers both go through it.
"""

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from ..errors import InputError
from ..kinematics.robot import Robot
from ..units import read
from .catalogues import Catalogue, build_catalogue
from .costs import CostModel, cost_model
from .groups import Bounds, Groups
from .joint_errors import JointErrors, build_joint_errors
from .semantics import Semantics, Statistical, as_semantics
from .tolerances import tolerance_vector

__all__ = ["COST_UNIT", "OBJECTIVES", "Allocation", "build_allocation"]

OBJECTIVES = ("ray", "min-cost", "max-volume")
COST_UNIT = "cost units"  # a cost's unit where the file names none
Objective = Literal["ray", "min-cost", "max-volume"]


@dataclass(frozen=True)
class Allocation:
    """The [allocation] table resolved against the robot, per group where it says so."""

    semantics: Semantics
    statistical: Statistical  # the parameters "statistical" stands for, here
    objective: Objective
    groups: Groups
    fixed: np.ndarray  # (N,) SI tolerances of the joints outside the groups
    ratios: tuple[float, ...] | None
    weights: np.ndarray  # ray direction or max-volume weights, per group
    costs: tuple[CostModel | None, ...] | None  # per group, min-cost only (None: a catalogue)
    bounds: Bounds
    # a process's joint errors for `Problem.capability` (sigma, mean shift); default: t / z_t
    joint_errors: JointErrors | None = None
    catalogues: tuple[Catalogue | None, ...] | None = None  # per group, min-cost only
    cost_unit: str = COST_UNIT  # what a cost is counted in, for figures and tables

    def with_ratios(self, ratios) -> "Allocation":
        """The same allocation swept along `ratios` k1/k2 (two groups, objective ray)."""
        return replace(self, ratios=_ratios(ratios, self, "ratios"))

    def to_dict(self, joint_names) -> dict:
        """The resolved allocation, SI, joints and groups by name."""
        names = list(joint_names)
        group_names = list(self.groups.names)
        return {
            "semantics": self.semantics.to_dict(), "objective": self.objective,
            "groups": {g: [names[j] for j in joints]
                       for g, joints in zip(group_names, self.groups.members, strict=True)},
            "fixed": {names[j]: float(self.fixed[j]) for j in np.flatnonzero(self.fixed)},
            "ratios": None if self.ratios is None else list(self.ratios),
            "weights": dict(zip(group_names, self.weights.tolist(), strict=True)),
            "costs": None if self.costs is None else {
                g: c.to_dict() for g, c in zip(group_names, self.costs, strict=True)
                if c is not None},
            "bounds": {g: {"min": float(lo), "max": None if np.isinf(hi) else float(hi)}
                       for g, lo, hi in zip(group_names, self.bounds.lower, self.bounds.upper,
                                            strict=True) if lo > 0 or np.isfinite(hi)},
        } | ({} if self.catalogues is None else {"catalogues": {
            g: c.to_dict() for g, c in zip(group_names, self.catalogues, strict=True)
            if c is not None}})


def build_allocation(robot: Robot, *, semantics: Semantics | str = "worst-case",
                     statistical: Statistical | None = None, objective: Objective = "ray",
                     groups: Mapping[str, list[str]] | None = None, ratios=None,
                     weights: Mapping[str, float] | None = None,
                     fixed: Mapping[str, object] | None = None,
                     costs: Mapping[str, object] | None = None,
                     bounds: Mapping[str, object] | None = None,
                     catalogues: Mapping[str, object] | None = None,
                     sigma: Mapping[str, object] | None = None, mean_shift: object = 0.0,
                     cost_unit: str = COST_UNIT, field: str = "allocation") -> Allocation:
    """Resolve an allocation against `robot`; `InputError` naming `field`'s key otherwise.

    A group's joints share its tolerance g: t = t0 + P g (P: membership, t0: fixed). "ray":
    g = k s with the largest s, k = (k1/k2, 1) from `ratios` or `weights`; "min-cost":
    min sum_j C_j(t_j); "max-volume": max sum_j w_j log t_j (C_j, w_j: the joint's group's).
    Quantities are SI (m, rad) or strings with units.

    Parameters
    ----------
    robot : Robot
    semantics : Semantics or str, default "worst-case"
    statistical : Statistical, optional
        What "statistical" stands for (default: normal, z_t = z_e = 3).
    objective : {"ray", "min-cost", "max-volume"}, default "ray"
    groups : mapping, optional
        Group -> joint names, one joint type each (default: each joint its own group).
    ratios : sequence of float, optional
        k1/k2 for two groups (objective "ray", no weights).
    weights, fixed, costs, bounds : mapping, optional
        Per group the ray direction or max-volume weight (default 1); per joint outside the
        groups its tolerance (default 0); per group (min-cost, all groups) a `CostModel` or
        {"model", "a", "b", "c"}; per group {"min", "max"} process limits (not for "ray").
    catalogues : mapping, optional
        Per group (min-cost only, instead of its cost model) a `Catalogue` or
        {"options": [{"name", "bits" | "tolerance", "price"}, ...]} (`build_catalogue`):
        the group takes one option's tolerance and pays its price per joint. Not under the
        "paper" semantics, which is not monotone (`synthesis.catalogue`).
    sigma, mean_shift : optional
        The joint errors' standard deviations {joint: quantity} and mean shifts (fractions
        of the tolerance, one number or {joint: number}) of a yield analysis
        (`model.joint_errors`); solves do not read them.
    cost_unit : str, default "cost units"
        What the costs are counted in ("EUR", "h"): figures label a cost with it.
    field : str, default "allocation"
        The prefix of the field an `InputError` names.

    Examples
    --------
    >>> from toldesign import load_problem
    >>> robot = load_problem("planar2r").robot
    >>> a = build_allocation(robot, groups={"q1": ["q1"]}, fixed={"q2": "20 arcsec"})
    >>> round(float(a.fixed[1]) * 1e6, 3)  # 20 pi / 648000 rad, in urad
    96.963
    >>> try:
    ...     build_allocation(robot, objective="min-cost")
    ... except InputError as exc:
    ...     print(exc)
    allocation.costs: objective 'min-cost' needs a cost model for every group; missing: q1, q2
    """
    weights, fixed, costs, bounds = weights or {}, fixed or {}, costs or {}, bounds or {}
    if objective not in OBJECTIVES:
        raise InputError(f"{field}.objective", f"unknown objective {objective!r}; use one of "
                                               f"{', '.join(OBJECTIVES)}")
    statistical = statistical or Statistical()
    group_set = _groups(robot, groups, field)
    names = robot.joint_names
    allocated = {j for joints in group_set.members for j in joints}
    fixed_t = tolerance_vector(robot, fixed, field=f"{field}.fixed")
    for name in fixed:
        if names.index(name) in allocated:
            raise InputError(f"{field}.fixed.{name}", "this joint is also in a group; "
                                                      "fix it or allocate it, not both")
    if objective == "ray" and bounds:
        raise InputError(f"{field}.bounds", "process limits apply to objectives 'min-cost' "
                                            "and 'max-volume'; a ray scales all groups at once")
    if ratios is not None and (weights or objective != "ray"):
        raise InputError(f"{field}.ratios", "ratios sweep rays: use them with "
                                            "objective = 'ray' and without weights")
    catalogues = catalogues or {}
    for table, key in ((weights, "weights"), (costs, "costs"), (bounds, "bounds"),
                       (catalogues, "catalogues")):
        _known_groups(table, group_set, f"{field}.{key}")
    weight = np.array([_weight(weights.get(g, 1.0), f"{field}.weights.{g}")
                       for g in group_set.names])
    models, options = None, None
    if catalogues:
        options = _catalogues(robot, catalogues, costs, bounds, group_set, objective,
                              as_semantics(semantics, statistical), field)
    if objective == "min-cost":
        missing = [g for g in group_set.names if g not in costs and g not in catalogues]
        if missing:
            raise InputError(f"{field}.costs", f"objective 'min-cost' needs a cost model for "
                                               f"every group; missing: {', '.join(missing)}"
                             + (" (or a catalogue in allocation.catalogues)" if catalogues
                                else ""))
        models = tuple(_cost(costs[g], f"{field}.costs.{g}") if g in costs else None
                       for g in group_set.names)
    elif costs:
        raise InputError(f"{field}.costs", f"costs apply to objective 'min-cost', "
                                           f"not {objective!r}")
    errors = build_joint_errors(robot, statistical, sigma, mean_shift, f"{field}.statistical")
    setup = Allocation(as_semantics(semantics, statistical), statistical, objective, group_set,
                       fixed_t, None, weight, models, _bounds(bounds, group_set, robot, field),
                       errors, cost_unit=_cost_unit(cost_unit, f"{field}.cost_unit"))
    setup = setup if options is None else replace(setup, catalogues=options)
    return setup if ratios is None else replace(setup, ratios=_ratios(ratios, setup,
                                                                       f"{field}.ratios"))


def _cost_unit(unit, field: str) -> str:
    """A cost's unit: a short name on one line ("EUR", "h", "cost units")."""
    if not isinstance(unit, str) or not unit.strip() or len(unit) > 40 or not unit.isprintable():
        raise InputError(field, f"a cost's unit is a name of 1 to 40 printable characters on "
                                f"one line (\"EUR\", \"h\"), got {unit!r}")
    return unit.strip()


def _groups(robot: Robot, groups, field: str) -> Groups:
    if groups is None:
        return Groups.each_joint(robot)
    names = robot.joint_names
    seen: dict[str, str] = {}
    members = []
    for group, joints in groups.items():
        where = f"{field}.groups.{group}"
        if not joints:
            raise InputError(where, "a group needs at least one joint")
        for joint in joints:
            if joint not in names:
                raise InputError(where, f"the robot has no joint {joint!r}; its joints are "
                                        f"{', '.join(names)}")
            if joint in seen:
                raise InputError(where, f"joint {joint!r} is already in group {seen[joint]!r}")
            seen[joint] = group
        if len({robot.joints[names.index(j)].type for j in joints}) > 1:
            raise InputError(where, "mixes prismatic and revolute joints; a group's "
                                    "tolerance has one unit")
        members.append(tuple(names.index(j) for j in joints))
    if not members:
        raise InputError(f"{field}.groups", "give at least one group")
    return Groups(tuple(groups), tuple(members))


def _ratios(ratios, setup: Allocation, field: str) -> tuple[float, ...]:
    if setup.objective != "ray":
        raise InputError(field, f"ratios sweep rays, not objective {setup.objective!r}")
    if len(setup.groups.names) != 2:
        raise InputError(field, f"ratios k1/k2 need exactly two groups, "
                                f"there are {len(setup.groups.names)}")
    values = tuple(float(r) for r in ratios)
    if not values:
        raise InputError(field, "give at least one ratio")
    for r in values:
        if not 1e-12 < r < 1e12:
            raise InputError(field, f"a ratio must be between 1e-12 and 1e12, got {r:g}")
    return values


def _catalogues(robot: Robot, catalogues: Mapping, costs: Mapping, bounds: Mapping,
                groups: Groups, objective: str, semantics: Semantics,
                field: str) -> tuple[Catalogue | None, ...]:
    """Per group its validated catalogue, None for a group with a cost model."""
    where = f"{field}.catalogues"
    if objective != "min-cost":
        raise InputError(where, f"catalogues apply to objective 'min-cost', not {objective!r}")
    if semantics.name == "paper":
        raise InputError(where, "the paper's reading is not monotone (tightening a joint can "
                                "break an envelope, as signed errors cancel), so no catalogue "
                                "choice is exact under it; use worst-case, abs-bound or "
                                "statistical")
    for name in catalogues:
        if name in costs:
            raise InputError(f"{where}.{name}", f"group {name!r} also has a cost model "
                                                f"(allocation.costs.{name}); give one or the other")
        if name in bounds:
            raise InputError(f"{field}.bounds.{name}", "a catalogue group takes one of its "
                                                      "options' tolerances: drop its bounds")
    return tuple(build_catalogue(catalogues[g], robot.joints[joints[0]].quantity,
                                 f"{where}.{g}") if g in catalogues else None
                 for g, joints in zip(groups.names, groups.members, strict=True))


def _weight(value, field: str) -> float:
    if not isinstance(value, int | float) or not 1e-12 < value < 1e12:
        raise InputError(field, f"a weight must be between 1e-12 and 1e12, got {value!r}")
    return float(value)


def _cost(spec, field: str) -> CostModel:
    if isinstance(spec, CostModel):
        return cost_model(spec.name, spec.a, spec.b, spec.c, field)
    if not isinstance(spec, Mapping) or "model" not in spec:
        raise InputError(field, "give a cost model, e.g. {model = 'reciprocal', b = 0.01}")
    return cost_model(spec["model"], float(spec.get("a", 0.0)), float(spec.get("b", 0.0)),
                      float(spec.get("c", 0.0)), field)


def _known_groups(table: Mapping, groups: Groups, field: str) -> None:
    for name in table:
        if name not in groups.names:
            raise InputError(f"{field}.{name}", f"no group {name!r}; the groups are "
                                                f"{', '.join(groups.names)}")


def _bounds(table: Mapping, groups: Groups, robot: Robot, field: str) -> Bounds:
    bounds = Bounds.none(len(groups.names))
    lower, upper = bounds.lower, bounds.upper
    for g, (name, joints) in enumerate(zip(groups.names, groups.members, strict=True)):
        if name not in table:
            continue
        kind = robot.joints[joints[0]].quantity
        limits = table[name]
        written = {}
        for key, target in (("min", lower), ("max", upper)):
            value = limits.get(key) if isinstance(limits, Mapping) else None
            if value is None:
                continue
            where = f"{field}.bounds.{name}.{key}"
            try:
                written[key] = read(value, kind)
            except InputError as exc:
                raise InputError(where, exc.message) from None
            target[g] = written[key].si
            if target[g] <= 0:
                raise InputError(where, "must be positive")
        if lower[g] > upper[g]:
            raise InputError(f"{field}.bounds.{name}", f"min {written['min'].show()} is above "
                                                       f"max {written['max'].show()}")
    return bounds
