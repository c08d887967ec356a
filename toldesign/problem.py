"""Problem files: TOML -> pydantic (validation, units) -> `Problem` (robot, workspace, envelopes).

Pydantic lives here, at the edge; everything after `load_problem` is plain Python and numpy.
"""

import tomllib
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from . import envelopes as env
from . import ets, workspace
from .allocation import Groups
from .costs import CostModel, cost_model
from .errors import InputError
from .objectives import Bounds
from .robot import Joint, Robot
from .tolerances import tolerance_vector
from .units import to_si


def _si(kind):
    def convert(value):
        return to_si(value, kind)
    return convert


Length = Annotated[float, BeforeValidator(_si("length"))]
Angle = Annotated[float, BeforeValidator(_si("angle"))]
PositiveLength = Annotated[Length, Field(gt=0)]
PositiveAngle = Annotated[Angle, Field(gt=0)]
Axis = Literal["x", "y", "z"]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class PoseSpec(Strict):
    xyz: tuple[Length, Length, Length] = (0.0, 0.0, 0.0)
    rpy: tuple[Angle, Angle, Angle] = (0.0, 0.0, 0.0)


class JointSpec(Strict):
    name: str = Field(pattern=r"^[A-Za-z_]\w*$")
    type: Literal["revolute", "prismatic"]
    limits: tuple[Any, Any]
    a: Length | None = None
    alpha: Angle | None = None
    d: Length | None = None
    theta: Angle | None = None

    @field_validator("limits")
    @classmethod
    def _limits_in_si(cls, value, info: ValidationInfo):
        kind = "length" if info.data.get("type") == "prismatic" else "angle"
        lower, upper = (to_si(v, kind) for v in value)
        if not lower < upper:
            raise ValueError(f"lower limit {lower:g} must be below upper limit {upper:g}")
        return (lower, upper)

    @property
    def dh_given(self) -> bool:
        return any(v is not None for v in (self.a, self.alpha, self.d, self.theta))


class RobotSpec(Strict):
    name: str
    source: str = ""
    convention: Literal["standard", "modified"] | None = None
    ets: str | None = None
    base: PoseSpec = PoseSpec()
    tool: PoseSpec = PoseSpec()
    joints: list[JointSpec] = Field(min_length=1)

    @model_validator(mode="after")
    def _one_kinematic_description(self):
        if (self.convention is None) == (self.ets is None):
            raise ValueError("give exactly one of `convention` (a DH table) or `ets`")
        names = [j.name for j in self.joints]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"joint names must be unique, repeated: {', '.join(duplicates)}")
        if self.ets is not None:
            for j in self.joints:
                if j.dh_given:
                    raise ValueError(f"joint {j.name!r} has DH parameters but the robot is "
                                     "given by `ets`; drop a, alpha, d, theta")
        return self


class WorkspaceSpec(Strict):
    samples: int | None = Field(default=None, ge=1, le=workspace.MAX_SAMPLES)
    method: workspace.Method = "random"
    seed: int = Field(default=0, ge=0)
    configurations: list[list[Any]] | None = None

    @model_validator(mode="after")
    def _one_source(self):
        if self.samples is not None and self.configurations is not None:
            raise ValueError("give either `samples` or `configurations`, not both")
        return self


class PrismSpec(Strict):
    type: Literal["prism"]
    name: str = ""
    frame: Literal["tool", "base"] = "tool"
    half_widths: tuple[PositiveLength, PositiveLength, PositiveLength]


class SphereSpec(Strict):
    type: Literal["sphere"]
    name: str = ""
    frame: Literal["tool", "base"] = "tool"
    radius: PositiveLength


class ConeSpec(Strict):
    type: Literal["cone"]
    name: str = ""
    axis: Axis = "z"
    angle: PositiveAngle


class PyramidSpec(Strict):
    type: Literal["pyramid"]
    name: str = ""
    axis: Axis = "z"
    angles: tuple[PositiveAngle, PositiveAngle]


class TriangleSpec(Strict):
    type: Literal["triangle"]
    name: str = ""
    axis: Axis = "y"
    angle: PositiveAngle


EnvelopeSpec = Annotated[PrismSpec | SphereSpec | ConeSpec | PyramidSpec | TriangleSpec,
                         Field(discriminator="type")]
ENVELOPE_TYPES = ("prism", "sphere", "cone", "pyramid", "triangle")


class CostSpec(Strict):
    model: str
    a: float = 0.0
    b: float = 0.0
    c: float = 0.0


class BoundSpec(Strict):
    min: Any = None
    max: Any = None


class StatisticalSpec(Strict):
    distribution: Literal["normal", "uniform"] = "normal"
    z_t: float = Field(default=3.0, gt=0)
    z_e: float = Field(default=3.0, gt=0)


class AllocationSpec(Strict):
    semantics: Literal["worst-case", "paper", "abs-bound", "statistical"] = "worst-case"
    statistical: StatisticalSpec = StatisticalSpec()
    objective: Literal["ray", "min-cost", "max-volume"] = "ray"
    groups: dict[str, list[str]] | None = None
    ratios: list[Annotated[float, Field(gt=1e-12, lt=1e12)]] | None = Field(default=None,
                                                                           min_length=1)
    weights: dict[str, Annotated[float, Field(gt=1e-12, lt=1e12)]] = {}
    fixed: dict[str, Any] = {}
    costs: dict[str, CostSpec] = {}
    bounds: dict[str, BoundSpec] = {}


class ProblemFile(Strict):
    title: str = ""
    source: str = ""
    robot: RobotSpec
    workspace: WorkspaceSpec = WorkspaceSpec()
    envelopes: list[EnvelopeSpec] = Field(min_length=1)
    allocation: AllocationSpec = AllocationSpec()


@dataclass(frozen=True)
class AllocationSetup:
    """The [allocation] table resolved against the robot, per group where it says so."""

    semantics: env.Semantics
    statistical: env.Statistical  # the parameters "statistical" stands for, here
    objective: str
    groups: Groups
    fixed: np.ndarray
    ratios: tuple[float, ...] | None
    weights: np.ndarray  # ray direction or max-volume weights, per group
    costs: tuple[CostModel, ...] | None  # per group, min-cost only
    bounds: Bounds


@dataclass
class Problem:
    """A loaded problem: the robot, how to sample its workspace, and the envelopes."""

    name: str
    spec: ProblemFile
    robot: Robot
    envelopes: list[env.Envelope]
    allocation: AllocationSetup
    explicit_configurations: np.ndarray | None = None
    path: Path | None = field(default=None, repr=False)

    @property
    def title(self) -> str:
        return self.spec.title or self.robot.name

    def semantics(self, name: str | None = None) -> env.Semantics:
        """The semantics called `name` (default: the allocation's), with this problem's
        statistical parameters for "statistical"."""
        if name is None:
            return self.allocation.semantics
        return self.allocation.statistical if name == "statistical" else name

    @property
    def sampler(self) -> workspace.Sampler:
        w = self.spec.workspace
        return workspace.Sampler(self.robot.limits, w.samples or 500, w.method, w.seed)

    @property
    def size(self) -> int:
        """How many configurations the workspace has."""
        if self.explicit_configurations is not None:
            return len(self.explicit_configurations)
        return self.sampler.size

    @property
    def streamed(self) -> bool:
        """Too many samples to hold at once: solved by screening and streaming verification."""
        return self.explicit_configurations is None and self.sampler.size > workspace.IN_MEMORY

    @cached_property
    def configurations(self) -> np.ndarray:
        """(M, N) sampled (or listed) configurations, SI; the same on every call."""
        if self.explicit_configurations is not None:
            return self.explicit_configurations
        if self.streamed:
            raise InputError("workspace.samples", f"{self.sampler.size:,} configurations are "
                             f"streamed, not held (at most {workspace.IN_MEMORY:,} are)")
        return self.sampler.sample()

    def with_samples(self, count: int) -> "Problem":
        """The same problem with `count` sampled configurations (e.g. from --samples)."""
        if self.explicit_configurations is not None:
            raise InputError("--samples", "the problem lists its configurations explicitly")
        if not 1 <= count <= workspace.MAX_SAMPLES:
            raise InputError("--samples", f"must be between 1 and {workspace.MAX_SAMPLES:,}")
        w = self.spec.workspace.model_copy(update={"samples": count})
        return replace(self, spec=self.spec.model_copy(update={"workspace": w}))


def load_problem(path) -> Problem:
    """Read, validate and build a problem file; `InputError` naming the field on bad input."""
    path = Path(path)
    return problem_from_dict(_read_toml(path), name=path.stem, path=path)


def _read_toml(path: Path, depth: int = 0) -> dict:
    """The file's tables; `extends = "other.toml"` starts from that file's, and every
    top-level key or table this file gives replaces the parent's whole."""
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(str(path), "no such problem file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(str(path), f"cannot read it as a text file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(str(path), f"invalid TOML: {exc}") from None
    parent = data.pop("extends", None)
    if parent is None:
        return data
    if not isinstance(parent, str) or depth > 8:
        raise InputError(f"{path}: extends", "must name one problem file (and not loop)")
    return {**_read_toml(path.parent / parent, depth + 1), **data}


def problem_from_dict(data: dict, name: str = "problem", path: Path | None = None) -> Problem:
    prefix = f"{path}: " if path else ""
    try:
        spec = ProblemFile.model_validate(data)
    except ValidationError as exc:
        raise _first_error(exc, prefix) from None
    try:
        robot = build_robot(spec.robot)
        configurations = _explicit_configurations(spec.workspace, robot)
        allocation = build_allocation(spec.allocation, robot)
    except InputError as exc:
        raise InputError(prefix + exc.field, exc.message) from None
    return Problem(name, spec, robot, [build_envelope(e) for e in spec.envelopes],
                   allocation, configurations, path)


def build_robot(spec: RobotSpec) -> Robot:
    joints = [Joint(j.name, j.type, *j.limits) for j in spec.joints]
    names = [j.name for j in joints]
    prismatic = [j.prismatic for j in joints]
    if spec.ets is not None:
        chain = ets.parse_ets(spec.ets, names, prismatic)
    else:
        link = ets.standard_dh if spec.convention == "standard" else ets.modified_dh
        chain = []
        for i, j in enumerate(spec.joints):
            chain += link(j.a or 0.0, j.alpha or 0.0, j.d or 0.0, j.theta or 0.0, i, prismatic[i])
    chain = ets.pose(spec.base.xyz, spec.base.rpy) + chain + ets.pose(spec.tool.xyz, spec.tool.rpy)
    return Robot(spec.name, joints, chain)


def build_envelope(spec) -> env.Envelope:
    """The envelope of a file's table; its `name`, if any, leads its label."""
    if spec.type == "prism":
        envelope = env.prism(spec.half_widths, spec.frame)
    elif spec.type == "sphere":
        envelope = env.sphere(spec.radius, spec.frame)
    elif spec.type == "cone":
        envelope = env.cone(spec.axis, spec.angle)
    elif spec.type == "pyramid":
        envelope = env.pyramid(spec.axis, spec.angles)
    else:
        envelope = env.triangle(spec.axis, spec.angle)
    return replace(envelope, label=f"{spec.name}: {envelope.label}") if spec.name else envelope


def build_allocation(spec: AllocationSpec, robot: Robot) -> AllocationSetup:
    names = robot.joint_names
    if spec.groups is None:
        groups = Groups.each_joint(robot)
    else:
        seen: dict[str, str] = {}
        members = []
        for group, joints in spec.groups.items():
            where = f"allocation.groups.{group}"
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
            raise InputError("allocation.groups", "give at least one group")
        groups = Groups(tuple(spec.groups), tuple(members))
    if spec.ratios is not None and len(groups.names) != 2:
        raise InputError("allocation.ratios", f"ratios k1/k2 need exactly two groups, "
                                              f"there are {len(groups.names)}")
    allocated = {j for joints in groups.members for j in joints}
    fixed = tolerance_vector(robot, spec.fixed, field="allocation.fixed")
    for name in spec.fixed:
        if names.index(name) in allocated:
            raise InputError(f"allocation.fixed.{name}", "this joint is also in a group; "
                                                         "fix it or allocate it, not both")
    if spec.objective == "ray" and spec.bounds:
        raise InputError("allocation.bounds", "process limits apply to objectives 'min-cost' "
                                              "and 'max-volume'; a ray scales all groups at once")
    ratios = None if spec.ratios is None else tuple(spec.ratios)
    if ratios is not None and (spec.weights or spec.objective != "ray"):
        raise InputError("allocation.ratios", "ratios sweep rays: use them with "
                                              "objective = 'ray' and without weights")
    weights = np.array([spec.weights.get(g, 1.0) for g in groups.names])
    _known_groups(spec.weights, groups, "allocation.weights")
    _known_groups(spec.costs, groups, "allocation.costs")
    _known_groups(spec.bounds, groups, "allocation.bounds")
    costs = None
    if spec.objective == "min-cost":
        missing = [g for g in groups.names if g not in spec.costs]
        if missing:
            raise InputError("allocation.costs", f"objective 'min-cost' needs a cost model for "
                                                 f"every group; missing: {', '.join(missing)}")
        costs = tuple(cost_model(c.model, c.a, c.b, c.c, f"allocation.costs.{g}")
                      for g, c in ((g, spec.costs[g]) for g in groups.names))
    elif spec.costs:
        raise InputError("allocation.costs", f"costs apply to objective 'min-cost', "
                                             f"not {spec.objective!r}")
    statistical = env.Statistical(spec.statistical.distribution, spec.statistical.z_t,
                                  spec.statistical.z_e)
    semantics = statistical if spec.semantics == "statistical" else spec.semantics
    return AllocationSetup(semantics, statistical, spec.objective, groups, fixed, ratios,
                           weights, costs, _bounds(spec.bounds, groups, robot))


def _known_groups(table: dict, groups: Groups, field: str) -> None:
    for name in table:
        if name not in groups.names:
            raise InputError(f"{field}.{name}", f"no group {name!r}; the groups are "
                                                f"{', '.join(groups.names)}")


def _bounds(table: dict[str, BoundSpec], groups: Groups, robot: Robot) -> Bounds:
    lower, upper = np.zeros(len(groups.names)), np.full(len(groups.names), np.inf)
    for g, (name, joints) in enumerate(zip(groups.names, groups.members, strict=True)):
        if name not in table:
            continue
        kind = robot.joints[joints[0]].quantity
        for key, target in (("min", lower), ("max", upper)):
            value = getattr(table[name], key)
            if value is None:
                continue
            try:
                target[g] = to_si(value, kind)
            except ValueError as exc:
                raise InputError(f"allocation.bounds.{name}.{key}", str(exc)) from None
            if target[g] <= 0:
                raise InputError(f"allocation.bounds.{name}.{key}", "must be positive")
        if lower[g] > upper[g]:
            raise InputError(f"allocation.bounds.{name}", f"min {lower[g]:g} is above "
                                                          f"max {upper[g]:g}")
    return Bounds(lower, upper)


def _explicit_configurations(spec: WorkspaceSpec, robot: Robot) -> np.ndarray | None:
    if spec.configurations is None:
        return None
    if not spec.configurations:
        raise InputError("workspace.configurations", "the list is empty")
    rows = []
    for m, row in enumerate(spec.configurations):
        where = f"workspace.configurations[{m}]"
        if len(row) != robot.dof:
            raise InputError(where, f"has {len(row)} values, the robot has {robot.dof} joints")
        values = []
        for joint, value in zip(robot.joints, row, strict=True):
            try:
                values.append(to_si(value, joint.quantity))
            except ValueError as exc:
                raise InputError(f"{where} ({joint.name})", str(exc)) from None
            if not joint.lower <= values[-1] <= joint.upper:
                raise InputError(f"{where} ({joint.name})", f"{values[-1]:g} {joint.unit} is "
                                 f"outside the joint limits [{joint.lower:g}, {joint.upper:g}]")
        rows.append(values)
    return np.array(rows)


def _first_error(exc: ValidationError, prefix: str) -> InputError:
    error = exc.errors()[0]
    loc = [p for i, p in enumerate(error["loc"])
           if not (p in ENVELOPE_TYPES and i > 0 and isinstance(error["loc"][i - 1], int))]
    where = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in loc).lstrip(".")
    message = error["msg"].removeprefix("Value error, ")
    if error["type"] == "missing":
        message = "required field is missing"
    elif error["type"] == "extra_forbidden":
        message = "unknown key (check its spelling against the problem-file format in the README)"
    elif error["type"] == "union_tag_invalid":
        message = f"unknown envelope type; use one of {', '.join(ENVELOPE_TYPES)}"
    elif error["type"] == "union_tag_not_found":
        message = f"each envelope needs a `type`: one of {', '.join(ENVELOPE_TYPES)}"
    elif error["type"] == "finite_number":
        message = "must be a finite number, not NaN or infinity"
    return InputError(prefix + (where or "(top level)"), message)
