"""The problem-file schema: TOML tables -> pydantic models (validation, units in SI).

Pydantic lives here, at the edge; `loader` turns a validated file into a `Problem`, and asks
`closest_key` which key an unknown one most likely misspells.
"""

import difflib
import types
from inspect import isclass
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    ValidationInfo,
    field_validator,
    model_validator,
)

from ..kinematics import workspace
from ..units import read, to_si
from . import envelopes as env
from .semantics import SEMANTICS, Z_RANGE, Statistical, z_out_of_range

__all__ = ["CHECKS", "ENVELOPE_TYPES", "LIMIT_KEYS", "AllocationSpec", "ConeSpec",
           "EnvelopeSpec", "ExpectationSpec", "GeometricSpec", "JointSpec", "OptionsSpec",
           "PrismSpec", "ProblemFile", "PyramidSpec", "RobotSpec", "SphereSpec",
           "TolerancesSpec", "TriangleSpec", "WorkspaceSpec", "closest_key", "quantity_at"]


def _si(kind):
    def convert(value):
        return to_si(value, kind)
    convert.kind = kind  # what `quantity_at` reads back
    return convert


Length = Annotated[float, BeforeValidator(_si("length"))]
Angle = Annotated[float, BeforeValidator(_si("angle"))]
PositiveLength = Annotated[Length, Field(gt=0)]
PositiveAngle = Annotated[Angle, Field(gt=0)]
Axis = Literal["x", "y", "z"]


PLAIN_TABLES = ("weights", "fixed", "tolerances")  # tables of values, not of models


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _no_booleans(cls, data):
        """No field is a boolean, and pydantic's lax mode would read `true` as 1."""
        if not isinstance(data, dict):
            return data
        for key, value in data.items():  # tables of plain values; nested models check theirs
            inner = (list(value.items()) if isinstance(value, dict) and key in PLAIN_TABLES
                     else list(enumerate(value)) if isinstance(value, list | tuple) else [])
            for where, item in [("", value)] + [(f"[{k!r}]" if isinstance(k, str) else
                                                 f"[{k}]", v) for k, v in inner]:
                if isinstance(item, bool):
                    raise ValueError(f"{key}{where} is a boolean ({str(item).lower()}); "
                                     "write a number or a string")
        return data


class PoseSpec(Strict):
    xyz: tuple[Length, Length, Length] = (0.0, 0.0, 0.0)
    rpy: tuple[Angle, Angle, Angle] = (0.0, 0.0, 0.0)


class JointSpec(Strict):
    name: str = Field(pattern=r"^[A-Za-z_]\w*$")
    type: Literal["revolute", "prismatic"] | None = None  # required but for a URDF's joints
    limits: tuple[Any, Any] | None = None  # required but for a URDF's joints
    a: Length | None = None
    alpha: Angle | None = None
    d: Length | None = None
    theta: Angle | None = None

    @field_validator("limits")
    @classmethod
    def _limits_in_si(cls, value, info: ValidationInfo):
        if value is None or info.data.get("type") is None:
            return value  # a URDF joint's: converted once its type is known
        kind = "length" if info.data.get("type") == "prismatic" else "angle"
        lower, upper = (read(v, kind) for v in value)
        if not lower.si < upper.si:
            raise ValueError(f"lower limit {lower.show()} must be below upper limit "
                             f"{upper.show()}")
        return (lower.si, upper.si)

    @property
    def dh_given(self) -> bool:
        return any(v is not None for v in (self.a, self.alpha, self.d, self.theta))


class RobotSpec(Strict):
    name: str | None = None  # required but for a URDF (its robot's name)
    source: str = ""
    convention: Literal["standard", "modified"] | None = None
    ets: str | None = None
    urdf: str | None = Field(default=None, min_length=1)  # a path, from the file's folder
    urdf_text: str | None = Field(default=None, min_length=1)  # or the XML itself
    base_link: str | None = None
    tip_link: str | None = None
    base: PoseSpec = PoseSpec()
    tool: PoseSpec = PoseSpec()
    joints: list[JointSpec] = []

    @model_validator(mode="after")
    def _one_kinematic_description(self):
        given = [key for key in ("convention", "ets", "urdf", "urdf_text")
                 if getattr(self, key) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of `convention` (a DH table), `ets`, `urdf` "
                             "(a file) or `urdf_text` (its XML)"
                             + (f", not {' and '.join(given)}" if given else ""))
        names = [j.name for j in self.joints]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"joint names must be unique, repeated: {', '.join(duplicates)}")
        links = self.base_link is not None, self.tip_link is not None
        if self.urdf is None and self.urdf_text is None:
            if any(links):
                raise ValueError("`base_link` and `tip_link` belong to a `urdf` robot")
            if self.name is None:
                raise ValueError("a robot needs a `name`")
            if not self.joints:
                raise ValueError("give the robot's joints as [[robot.joints]] tables")
        elif not all(links):
            raise ValueError(f"a `{given[0]}` robot needs `base_link` and `tip_link`: the "
                             "chain runs from one to the other")
        if self.convention is None:
            for j in self.joints:
                if j.dh_given:
                    raise ValueError(f"joint {j.name!r} has DH parameters but the robot is "
                                     f"given by `{given[0]}`; drop a, alpha, d, theta")
        return self


class OrientationSpec(Strict):
    """A cell's tool orientations (`model.task_cell`): "fixed" R = Rz(yaw) Ry(pitch) Rx(roll)
    of `rpy`; "axis": the tool's z along `axis`, R = A Rz(roll), A the shortest rotation from
    z to it, roll over `roll` (default a full turn); "cone": the tool's z within `angle` of
    `axis`, R = A Rz(phi) Ry(tilt) Rz(-phi) Rz(roll); "rpy": roll, pitch and yaw each over
    its range (default [0, 0])."""

    kind: Literal["fixed", "axis", "cone", "rpy"] = "fixed"
    rpy: tuple[Angle, Angle, Angle] | None = None
    axis: tuple[float, float, float] | None = None
    angle: PositiveAngle | None = None
    roll: tuple[Any, Any] | None = None
    pitch: tuple[Any, Any] | None = None
    yaw: tuple[Any, Any] | None = None

    @model_validator(mode="after")
    def _keys_of_kind(self):
        allowed = {"fixed": {"rpy"}, "axis": {"axis", "roll"},
                   "cone": {"axis", "angle", "roll"}, "rpy": {"roll", "pitch", "yaw"}}
        given = {k for k in ("rpy", "axis", "angle", "roll", "pitch", "yaw")
                 if getattr(self, k) is not None}
        extra = given - allowed[self.kind]
        if extra:
            raise ValueError(f"{', '.join(sorted(extra))} do not go with kind = "
                             f"{self.kind!r} (it takes {', '.join(sorted(allowed[self.kind]))})")
        needed = {"axis": {"axis"}, "cone": {"axis", "angle"}}.get(self.kind, set()) - given
        if needed:
            raise ValueError(f"kind = {self.kind!r} needs {', '.join(sorted(needed))}")
        return self


class CellSpec(Strict):
    """`[workspace.cell]`: tool positions in a box (`size`: edges along the frame's x, y,
    z), a cylinder (`radius`, `height`, about the frame's z) or a sphere (`radius`), centred
    on `frame` (a pose relative to the base), times `orientation`."""

    shape: Literal["box", "cylinder", "sphere"]
    size: tuple[Length, Length, Length] | None = None
    radius: PositiveLength | None = None
    height: Length | None = None
    frame: PoseSpec = PoseSpec()
    orientation: OrientationSpec = OrientationSpec()

    @model_validator(mode="after")
    def _dimensions_of_shape(self):
        needs = {"box": {"size"}, "cylinder": {"radius", "height"}, "sphere": {"radius"}}
        given = {k for k in ("size", "radius", "height") if getattr(self, k) is not None}
        if given != needs[self.shape]:
            raise ValueError(f"a {self.shape} is given by {' and '.join(sorted(needs[self.shape]))}"
                             + (f", not {', '.join(sorted(given - needs[self.shape]))}"
                                if given - needs[self.shape] else ""))
        return self


class WaypointSpec(Strict):
    xyz: tuple[Length, Length, Length]
    rpy: tuple[Angle, Angle, Angle] = (0.0, 0.0, 0.0)
    via: tuple[Length, Length, Length] | None = None  # the arc into this waypoint passes here


class PathSpec(Strict):
    """`[workspace.path]`: waypoints joined by lines (and arcs, where one has `via`), poses
    every `step` of length and `angle_step` of turn at most, in `frame`."""

    waypoints: list[WaypointSpec] = Field(min_length=2)
    step: PositiveLength
    angle_step: PositiveAngle = 0.0349065850398866  # 2 deg
    frame: PoseSpec = PoseSpec()


class TableSpec(Strict):
    """`[workspace.poses]` or `[workspace.trajectory]`: a CSV `file` (from the problem
    file's folder), its `csv` text, or `columns` and `rows` inline; units in the column
    names (`x [mm]`)."""

    file: str | None = Field(default=None, min_length=1)
    csv: str | None = Field(default=None, min_length=1)
    columns: list[str] | None = None
    rows: list[list[Any]] | None = None
    frame: PoseSpec | None = None  # poses only: the frame their values are in

    @model_validator(mode="after")
    def _one_form(self):
        forms = [k for k in ("file", "csv") if getattr(self, k) is not None]
        if (self.columns is None) != (self.rows is None):
            raise ValueError("`columns` and `rows` go together")
        if self.columns is not None:
            forms.append("columns and rows")
        if len(forms) != 1:
            raise ValueError("give the table as one of `file`, `csv`, or `columns` and `rows`"
                             + (f", not {' and '.join(forms)}" if forms else ""))
        return self


class SelfMotionSpec(Strict):
    joint: str
    range: tuple[Any, Any] | None = None  # default the joint's limits
    count: int = Field(default=9, ge=1, le=1000)  # values per pose of a path or pose list


TASK_SOURCES = ("cell", "path", "poses", "trajectory")


class WorkspaceSpec(Strict):
    samples: int | None = Field(default=None, ge=1, le=workspace.MAX_SAMPLES)
    method: workspace.Method = "random"
    seed: int = Field(default=0, ge=0)
    configurations: list[list[Any]] | None = None
    cell: CellSpec | None = None
    path: PathSpec | None = None
    poses: TableSpec | None = None
    trajectory: TableSpec | None = None
    branches: Literal["all", "nearest"] | None = None  # task space: default "all"
    near: list[Any] | None = None
    unreachable: Literal["refuse", "skip"] | None = None  # default "refuse"
    self_motion: SelfMotionSpec | None = None

    @model_validator(mode="after")
    def _one_source(self):
        if self.samples is not None and self.configurations is not None:
            raise ValueError("give either `samples` or `configurations`, not both")
        tasks = [k for k in TASK_SOURCES if getattr(self, k) is not None]
        given = (["configurations"] if self.configurations is not None else []) + tasks
        if len(given) > 1:
            raise ValueError("give one of `samples` (the joint box), `configurations`, "
                             f"`cell`, `path`, `poses` or `trajectory`, not "
                             f"{' and '.join(given)}")
        sampled = not tasks or tasks == ["cell"]
        for key in ("samples", "method", "seed"):
            if not sampled and key in self.model_fields_set:
                raise ValueError(f"`{key}` samples a joint box or a cell, not a {tasks[0]}")
        ik = [k for k in ("branches", "near", "unreachable", "self_motion")
              if getattr(self, k) is not None]
        if ik and (not tasks or tasks == ["trajectory"]):
            raise ValueError(f"{', '.join(ik)}: inverse kinematics options, for a cell, a "
                             "path or poses")
        if self.trajectory is not None and self.trajectory.frame is not None:
            raise ValueError("a trajectory lists joint values: it has no frame")
        return self

    @property
    def task(self) -> str | None:
        """Which task-space source is given, if one is."""
        return next((k for k in TASK_SOURCES if getattr(self, k) is not None), None)


class EnvelopeBase(Strict):
    """What every envelope table has; `build(written)` makes the envelope from the values as
    the file wrote them (`written`, the table's own, so that the envelope keeps their units),
    or from the validated SI values."""

    def build(self, written=None) -> env.Envelope:
        values = getattr(self, LIMIT_KEYS[self.type]) if written is None else written
        return self._make(values).named(self.name)


class PrismSpec(EnvelopeBase):
    type: Literal["prism"]
    name: str = ""
    frame: Literal["tool", "base"] = "tool"
    half_widths: tuple[PositiveLength, PositiveLength, PositiveLength]

    def _make(self, values) -> env.Envelope:
        return env.prism(values, self.frame)


class SphereSpec(EnvelopeBase):
    type: Literal["sphere"]
    name: str = ""
    frame: Literal["tool", "base"] = "tool"
    radius: PositiveLength

    def _make(self, values) -> env.Envelope:
        return env.sphere(values, self.frame)


class ConeSpec(EnvelopeBase):
    type: Literal["cone"]
    name: str = ""
    axis: Axis = "z"
    angle: PositiveAngle

    def _make(self, values) -> env.Envelope:
        return env.cone(self.axis, values)


class PyramidSpec(EnvelopeBase):
    type: Literal["pyramid"]
    name: str = ""
    axis: Axis = "z"
    angles: tuple[PositiveAngle, PositiveAngle]

    def _make(self, values) -> env.Envelope:
        return env.pyramid(self.axis, values)


class TriangleSpec(EnvelopeBase):
    type: Literal["triangle"]
    name: str = ""
    axis: Axis = "y"
    angle: PositiveAngle

    def _make(self, values) -> env.Envelope:
        return env.triangle(self.axis, values)


EnvelopeSpec = Annotated[PrismSpec | SphereSpec | ConeSpec | PyramidSpec | TriangleSpec,
                         Field(discriminator="type")]
ENVELOPE_TYPES = ("prism", "sphere", "cone", "pyramid", "triangle")
LIMIT_KEYS = {"prism": "half_widths", "sphere": "radius", "cone": "angle", "pyramid": "angles",
              "triangle": "angle"}  # each envelope type's key of its limits


class CostSpec(Strict):
    model: str
    a: float = 0.0
    b: float = 0.0
    c: float = 0.0


class OptionSpec(Strict):
    """One catalogue option: `bits` (an encoder: one count, 2 pi / 2^bits rad) or
    `tolerance` (a quantity; wins over bits), and its price per joint."""

    name: str | None = Field(default=None, min_length=1)
    bits: Annotated[int, Field(ge=1, le=64)] | None = None
    tolerance: Any = None
    price: Annotated[float, Field(gt=0, lt=1e12)]


class CatalogueSpec(Strict):
    """`[allocation.catalogues.GROUP]`: the discrete options a min-cost group chooses from."""

    options: list[OptionSpec] = Field(min_length=1, max_length=64)


class BoundSpec(Strict):
    min: Any = None
    max: Any = None


class StatisticalSpec(Strict):
    distribution: Literal["normal", "uniform"] = "normal"
    z_t: float = Field(default=3.0, gt=0)
    z_e: float = Field(default=3.0, gt=0)

    @field_validator("z_t", "z_e")
    @classmethod
    def _z_in_range(cls, value: float) -> float:
        if not Z_RANGE[0] <= value <= Z_RANGE[1]:
            raise ValueError(z_out_of_range(value))
        return value
    sigma: dict[str, Any] = {}  # joint -> quantity; checked by model.joint_errors
    mean_shift: Any = 0.0  # a fraction of the tolerance, or a table joint -> fraction

    def build(self) -> Statistical:
        return Statistical(self.distribution, self.z_t, self.z_e)


class AllocationSpec(Strict):
    semantics: Literal[SEMANTICS] = "worst-case"
    statistical: StatisticalSpec = StatisticalSpec()
    objective: Literal["ray", "min-cost", "max-volume"] = "ray"
    groups: dict[str, list[str]] | None = None
    ratios: list[Annotated[float, Field(gt=1e-12, lt=1e12)]] | None = Field(default=None,
                                                                           min_length=1)
    weights: dict[str, Annotated[float, Field(gt=1e-12, lt=1e12)]] = {}
    fixed: dict[str, Any] = {}
    costs: dict[str, CostSpec] = {}
    catalogues: dict[str, CatalogueSpec] = {}
    bounds: dict[str, BoundSpec] = {}
    cost_unit: str = "cost units"  # what the costs count: figures label a cost with it


class ExpectSpec(Strict):
    """Common to every expectation: a name for its line, and why its tolerance is what it is."""

    name: str = ""
    why: str = ""


class ToleratesSpec(ExpectSpec):
    """Given tolerances must pass (check = "pass") or fail ("fail") under a semantics."""

    check: Literal["pass", "fail"]
    tolerances: dict[str, Any] = Field(min_length=1)
    semantics: Literal[SEMANTICS] = "worst-case"


class ToleranceSpec(ExpectSpec):
    """A group's allocated tolerance: at least a value, or within rtol/atol of it."""

    check: Literal["tolerance"]
    group: str
    semantics: Literal[SEMANTICS] | None = None  # default: the allocation's
    ratio: Annotated[float, Field(gt=0)] | None = None  # which ray of a ratio sweep
    at_least: Any = None
    within: Any = None
    rtol: Annotated[float, Field(ge=0)] = 0.0
    atol: Any = 0.0

    @model_validator(mode="after")
    def _one_bound(self):
        if (self.at_least is None) == (self.within is None):
            raise ValueError("give exactly one of `at_least` or `within`")
        if self.at_least is not None and (self.rtol or self.atol):
            raise ValueError("`rtol` and `atol` go with `within`, not `at_least`")
        return self


class BudgetSpec(ExpectSpec):
    """The min-cost allocation's total cost stays at or under `max_cost`."""

    check: Literal["budget"]
    max_cost: Annotated[float, Field(gt=0)]
    semantics: Literal[SEMANTICS] | None = None


class CertifiedSpec(ExpectSpec):
    """The certified answer stays within `factor` (>= 1) of the sampled one: each group's
    tolerance at least sampled / factor, a total cost at most sampled x factor."""

    check: Literal["certified"]
    factor: Annotated[float, Field(ge=1)]
    semantics: Literal[SEMANTICS] | None = None


class ProvedSpec(ExpectSpec):
    """Given tolerances proved to hold every envelope over the whole joint box x the whole
    joint-error box through fk(q + dq) (`Problem.prove`), within `budget` seconds."""

    check: Literal["proved"]
    tolerances: dict[str, Any] = Field(min_length=1)
    budget: Annotated[float, Field(gt=0, le=86400)] = 10.0
    gap: Annotated[float, Field(gt=0, le=1)] = 1e-3


ExpectationSpec = Annotated[ToleratesSpec | ToleranceSpec | BudgetSpec | CertifiedSpec
                            | ProvedSpec, Field(discriminator="check")]
CHECKS = ("pass", "fail", "tolerance", "budget", "certified", "proved")


class GeometricSpec(Strict):
    """`[[tolerances.geometric]]`: a constant of the chain as a tolerance contributor: a DH
    parameter of a joint's link, a URDF joint's origin component or axis tilt (`joint`,
    `parameter`), or the transform at `position` (1-based) of an ETS string."""

    joint: str | None = None
    parameter: Literal["a", "alpha", "d", "theta", "x", "y", "z", "roll", "pitch", "yaw",
                       "tilt1", "tilt2"] | None = None
    position: Annotated[int, Field(ge=1)] | None = None
    name: str | None = Field(default=None, pattern=r"^[A-Za-z_][\w.]*$")


class TolerancesSpec(Strict):
    geometric: list[GeometricSpec] = []


class OptionsSpec(BaseModel):
    """`[options]`: how strictly the file is read. `strict = true` refuses what would be a
    note (a bare number very likely meant in another unit), as `--strict` does."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    strict: StrictBool = False


class ProblemFile(Strict):
    title: str = ""
    source: str = ""
    robot: RobotSpec
    tolerances: TolerancesSpec = TolerancesSpec()
    workspace: WorkspaceSpec = WorkspaceSpec()
    envelopes: list[EnvelopeSpec] = Field(min_length=1)
    allocation: AllocationSpec = AllocationSpec()
    expect: list[ExpectationSpec] = []
    options: OptionsSpec = OptionsSpec()


# --- the key a misspelt one most likely means -----------------------------------------

def closest_key(model: type[BaseModel], loc: tuple, key: str) -> str | None:
    """The key of the table at `loc` (a pydantic error location, union tags included) of
    `model` that `key` most likely misspells, or None: a misspelt key (`radious`) also leaves
    a required one missing (`radius`), and the unknown key is the likelier cause, so the
    loader reports it, with the key meant.

    >>> closest_key(ProblemFile, ("envelopes", 0, "sphere"), "radious")
    'radius'
    >>> closest_key(ProblemFile, ("workspace",), "colour") is None
    True
    """
    annotation: object = model
    for part in loc:
        annotation = _step(annotation, part)
        if annotation is None:
            return None
    known = [m for m in _members(annotation) if isclass(m) and issubclass(m, BaseModel)]
    keys = [k for m in known for k in m.model_fields]
    found = difflib.get_close_matches(key, keys, n=1, cutoff=0.75)
    return found[0] if found else None


def quantity_at(loc: list) -> str | None:
    """What the field at `loc` (a path's tokens, `study.parse_path`; "[name]" an item of a
    list by name) holds: "length" or "angle" (each entry, for a list of them), else None.

    >>> quantity_at(["robot", "tool", "xyz", 2]), quantity_at(["envelopes", 0, "angle"])
    ('length', 'angle')
    >>> quantity_at(["allocation", "semantics"]) is None
    True
    """
    annotations: list = [ProblemFile]
    for part in loc:
        part = 0 if isinstance(part, str) and part.startswith("[") else part
        annotations = [a for a in (_field(m, part) for m in annotations
                                   for m in _members(m)) if a is not None]
    kinds = set()
    while annotations:
        annotation = annotations.pop()
        origin = get_origin(annotation)
        if origin is Annotated:
            kinds |= {getattr(m.func, "kind", None) for m in get_args(annotation)[1:]
                      if isinstance(m, BeforeValidator)}
        elif origin in (list, tuple, Union, types.UnionType):
            annotations += [a for a in get_args(annotation) if a is not Ellipsis]
    kinds.discard(None)
    return kinds.pop() if len(kinds) == 1 else None


def _field(annotation, part):
    """`_step`, with a model field's own validators (pydantic keeps them apart from its
    annotation) put back on it."""
    if isinstance(part, str) and isclass(annotation) and issubclass(annotation, BaseModel):
        info = annotation.model_fields.get(part)
        if info is not None:
            return (Annotated[(info.annotation, *info.metadata)] if info.metadata
                    else info.annotation)
    return _step(annotation, part)


def _members(annotation) -> list:
    """The types an annotation allows: Annotated and Optional unwrapped, unions split."""
    origin = get_origin(annotation)
    if origin is Annotated:
        return _members(get_args(annotation)[0])
    if origin in (Union, types.UnionType):
        return [m for a in get_args(annotation) for m in _members(a)]
    return [annotation]


def _step(annotation, part):
    """The annotation one location part further in: a field of a model, an item of a list
    or tuple, a value of a table, or the union member a tag names."""
    members = _members(annotation)
    for m in members:
        origin = get_origin(m)
        if isinstance(part, int) and origin in (list, tuple):
            return get_args(m)[0]
        if isinstance(part, str):
            if isclass(m) and issubclass(m, BaseModel) and part in m.model_fields:
                return m.model_fields[part].annotation
            if origin is dict:
                return get_args(m)[1]
    for m in members:  # a discriminated union's tag: the member whose Literal it is
        if isclass(m) and issubclass(m, BaseModel) and any(
                get_origin(f.annotation) is Literal and part in get_args(f.annotation)
                for f in m.model_fields.values()):
            return m
    return None
