"""Problem files: TOML -> `schema.ProblemFile` (validation, units) -> `Problem`.

One loading pipeline for files, bundled names and plain dictionaries (e.g. an HTTP body);
every error is an `InputError` that names the field, prefixed by the file it is in. Reading a
file's tables (`extends` followed, sizes capped) is `files`' job; `bundled.summaries` lists
the bundled problems from their tables alone.
"""

import hashlib
import json
from collections.abc import MutableMapping
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from ..errors import InputError, doubt, strict
from ..kinematics import urdf
from ..kinematics.robot import MAX_JOINTS, Geometric, Robot, prismatic, revolute
from ..kinematics.workspace import Workspace
from ..units import read
from . import bundled, task_specs
from .allocation import build_allocation
from .bundled import summaries as bundled_summaries
from .expectations import build_expectations
from .files import MAX_EXTENDS, MAX_FILE_BYTES, csv_tables, read_problem_file, read_text_file
from .problem import Problem
from .schema import (
    CHECKS,
    ENVELOPE_TYPES,
    LIMIT_KEYS,
    ProblemFile,
    RobotSpec,
    WorkspaceSpec,
    closest_key,
)
from .unit_notes import angle_notes

__all__ = ["MAX_EXTENDS", "MAX_FILE_BYTES", "bundled_summaries", "load_problem",
           "problem_from_dict", "self_contained",
           "read_problem_file", "read_text_file"]

def load_problem(path_or_name) -> Problem:
    """Read, validate and build a problem file, or a bundled problem by name.

    Raises `InputError` naming the field on bad input.

    >>> load_problem("benhabib1987").robot.dof
    6
    """
    path = bundled.resolve(str(path_or_name))
    return problem_from_dict(read_problem_file(path), name=path.stem, path=path)


def problem_from_dict(data: dict, name: str = "problem", path: Path | None = None,
                      robots: MutableMapping | None = None) -> Problem:
    """A problem from a file's tables (as `read_problem_file` gives them, or as JSON).

    `robots`, if given, keeps built robots by a hash of their spec (the `[robot]` table and
    the geometric contributors): a problem on a robot built before reuses it, compiled
    kernels and all (the HTTP service's workers keep one per process).

    Joints and envelopes keep their values as the file wrote them (`units.Written`); a bare
    angle over a turn is noted (`unit_notes.angle_notes`), or refused under strict
    (`[options] strict = true`, or `errors.strict()` around the call)."""
    prefix = f"{path}: " if path else ""
    try:
        spec = ProblemFile.model_validate(data)
    except ValidationError as exc:
        raise _first_error(exc, prefix) from None
    try:
        robot = _kept(robots, spec, path is not None, data["robot"])
        workspace = (task_specs.task_workspace(spec.workspace, path is not None, read_text_file)
                     if spec.workspace.task else _workspace(spec.workspace, robot))
        a = spec.allocation
        allocation = build_allocation(
            robot, semantics=a.semantics, statistical=a.statistical.build(),
            objective=a.objective, groups=a.groups, ratios=a.ratios, weights=a.weights,
            fixed=a.fixed, costs={g: c.model_dump() for g, c in a.costs.items()},
            catalogues={g: c.model_dump(exclude_none=True) for g, c in a.catalogues.items()},
            bounds={g: b.model_dump() for g, b in a.bounds.items()},
            sigma=a.statistical.sigma, mean_shift=a.statistical.mean_shift,
            cost_unit=a.cost_unit)
        expectations = build_expectations(spec.expect, robot, allocation)
        envelopes = [e.build(given[LIMIT_KEYS[e.type]])  # as written: their units kept
                     for e, given in zip(spec.envelopes, data["envelopes"], strict=True)]
        problem = Problem(robot, workspace, envelopes, allocation, name=name,
                          title=spec.title, source=spec.source, path=path,
                          expectations=expectations, strict=spec.options.strict)
        notes = angle_notes(data, spec, robot, _urdf_label(spec.robot))
    except InputError as exc:
        raise InputError(prefix + exc.field, exc.message) from None
    with strict(problem.strict):
        for field, message in notes:
            doubt(prefix + field, message)
    return problem


def _kept(robots: MutableMapping | None, spec: ProblemFile, files: bool, raw: dict) -> Robot:
    """The problem's robot: from `robots` if one with the same tables is there (`raw`, the
    [robot] table as written: the units its joints keep), else built (and kept there)."""
    geometric = spec.tolerances.geometric
    if robots is None:
        return _robot(spec.robot, files, geometric, raw)
    key = hashlib.sha256(json.dumps([raw, [g.model_dump(mode="json") for g in geometric],
                                     files], sort_keys=True, default=str).encode()).hexdigest()
    if key in robots:
        return robots[key]
    robot = robots[key] = _robot(spec.robot, files, geometric, raw)
    return robot


def self_contained(path: Path) -> dict:
    """A problem file's tables with `extends` resolved and a URDF file's XML inline (as
    `robot.urdf_text`): data that names no file, for another process or machine."""
    data = read_problem_file(Path(path))
    robot = data.get("robot")
    if isinstance(robot, dict) and isinstance(robot.get("urdf"), str):
        robot["urdf_text"] = read_text_file(Path(robot.pop("urdf")), urdf.MAX_BYTES,
                                            "URDF file")
    for table in csv_tables(data):
        table["csv"] = read_text_file(Path(table.pop("file")), task_specs.MAX_CSV_BYTES,
                                      "CSV file")
    return data


def _robot(spec: RobotSpec, files: bool, geometric, raw: dict) -> Robot:
    poses = {"base": (spec.base.xyz, spec.base.rpy), "tool": (spec.tool.xyz, spec.tool.rpy)}
    contributors = _contributors(spec, geometric)
    if len(spec.joints) + len(contributors) > MAX_JOINTS:
        raise InputError("tolerances.geometric", f"{len(contributors)} contributors beside "
                         f"{len(spec.joints)} joints: at most {MAX_JOINTS} variables in all")
    if spec.urdf is not None or spec.urdf_text is not None:
        return _urdf_robot(spec, poses, files, contributors)
    for k, j in enumerate(spec.joints):  # optional in the schema only for a URDF's joints
        for key in ("type", "limits"):
            if getattr(j, key) is None:
                raise InputError(f"robot.joints[{k}].{key}", "required field is missing")
    joints = []
    for k, (j, written) in enumerate(zip(spec.joints, raw.get("joints", []), strict=True)):
        try:  # from the limits as written: the joint keeps their units
            joints.append((revolute if j.type == "revolute" else prismatic)(
                j.name, *written["limits"]))
        except InputError as exc:
            raise InputError(f"robot.joints[{k}].limits", exc.message) from None
    try:
        if spec.ets is not None:
            return Robot.from_ets(spec.ets, joints, name=spec.name, source=spec.source,
                                  geometric=contributors, **poses)
        rows = [(j.a or 0.0, j.alpha or 0.0, j.d or 0.0, j.theta or 0.0) for j in spec.joints]
        return Robot.from_dh(joints, rows, convention=spec.convention, name=spec.name,
                             source=spec.source, geometric=contributors, **poses)
    except InputError as exc:
        raise InputError(_robot_field(exc.field), exc.message) from None


def _robot_field(field: str) -> str:
    """A robot builder's error field as the problem file's: its contributors are
    tolerances.geometric[k], the rest robot.*."""
    if field.startswith("geometric"):
        return "tolerances." + field
    return "robot." + field.replace("parameters[", "joints[", 1)  # a DH row is its joint's


def _contributors(spec: RobotSpec, geometric) -> list[Geometric]:
    """[[tolerances.geometric]] as the robot's kind takes them: a joint and one of its
    parameters (DH, URDF), or a position in the string (ETS)."""
    by_position = spec.ets is not None
    kinds = ("a, alpha, d or theta (DH)" if spec.convention is not None else
             "x, y, z, roll, pitch, yaw, tilt1 or tilt2 (URDF)")
    for k, g in enumerate(geometric):
        where = f"tolerances.geometric[{k}]"
        if by_position and (g.joint is not None or g.parameter is not None
                            or g.position is None):
            raise InputError(where, "an ETS robot's contributor is the constant of a "
                                    "transform of robot.ets, given by its 1-based `position`, "
                                    "without joint or parameter")
        if not by_position and (g.joint is None or g.parameter is None
                                or g.position is not None):
            raise InputError(where, f"give the `joint` and its `parameter` ({kinds}); "
                                    "`position` is for ETS robots")
    return [Geometric(g.joint, g.parameter, g.name, g.position) for g in geometric]


def _urdf_robot(spec: RobotSpec, poses: dict, files: bool,
                contributors: list[Geometric]) -> Robot:
    """The URDF's chain (a file, if the problem came from one, or inline text);
    [[robot.joints]] entries replace limits by joint name."""
    if spec.urdf is not None:
        if not files:
            raise InputError("robot.urdf", "a problem given as data, not read from a file, "
                                           "can name no file: give the URDF's XML itself as "
                                           "robot.urdf_text")
        try:
            text = read_text_file(Path(spec.urdf), urdf.MAX_BYTES, "URDF file")
        except InputError as exc:
            raise InputError(f"robot.urdf ({exc.field})", exc.message) from None
    else:
        text = spec.urdf_text
    label = _urdf_label(spec)

    def named(exc: InputError) -> InputError:
        field = exc.field if exc.field.startswith("robot.") else _robot_field(exc.field)
        return InputError(field.replace("robot.urdf", label, 1), exc.message)

    try:
        chain = urdf.read_urdf(text, spec.base_link, spec.tip_link)
    except InputError as exc:
        raise named(exc) from None
    kinds = {name: kind for name, kind, _ in chain.joints}
    limits = {}
    for k, j in enumerate(spec.joints):
        where = f"robot.joints[{k}]"
        if j.name not in kinds:
            raise InputError(f"{where}.name", f"no joint {j.name!r} between "
                                              f"{spec.base_link!r} and {spec.tip_link!r}; "
                                              f"the chain's moving joints are "
                                              f"{', '.join(kinds)}")
        if j.type is not None and j.type != kinds[j.name]:
            raise InputError(f"{where}.type", f"joint {j.name!r} is {kinds[j.name]} in the "
                                              "URDF")
        if j.limits is not None:
            quantity = "length" if kinds[j.name] == "prismatic" else "angle"
            try:
                lower, upper = (read(v, quantity) for v in j.limits)
            except InputError as exc:
                raise InputError(f"{where}.limits", exc.message) from None
            if not lower.si < upper.si:
                raise InputError(f"{where}.limits", f"lower limit {lower.show()} must be "
                                                    f"below upper limit {upper.show()}")
            limits[j.name] = (lower, upper)
    try:
        return Robot.from_urdf(text, spec.base_link, spec.tip_link, limits=limits,
                               name=spec.name, source=spec.source, geometric=contributors,
                               **poses)
    except InputError as exc:
        raise named(exc) from None


def _urdf_label(spec: RobotSpec) -> str:
    """How errors and notes name a URDF robot's description."""
    return f"robot.urdf ({spec.urdf})" if spec.urdf is not None else "robot.urdf_text"


def _workspace(spec: WorkspaceSpec, robot: Robot) -> Workspace:
    if spec.configurations is None:
        return Workspace(spec.samples or 500, spec.method, spec.seed)
    if not spec.configurations:
        raise InputError("workspace.configurations", "the list is empty")
    rows = []
    for m, row in enumerate(spec.configurations):
        where = f"workspace.configurations[{m}]"
        moving = robot.moving  # geometric contributors are held at 0: not listed
        if len(row) != len(moving):
            raise InputError(where, f"has {len(row)} values, the robot has {len(moving)} "
                                    "joints")
        values = []
        for joint, value in zip(moving, row, strict=True):
            try:
                written = read(value, joint.quantity)
            except InputError as exc:
                raise InputError(f"{where} ({joint.name})", exc.message) from None
            values.append(written.si)
            if not joint.lower <= written.si <= joint.upper:
                raise InputError(f"{where} ({joint.name})", f"{written.show()} is outside "
                                 f"the joint limits {joint.limits_shown}")
        rows.append(values + [0.0] * (robot.dof - len(moving)))
    return Workspace.listed(np.array(rows))


def _first_error(exc: ValidationError, prefix: str) -> InputError:
    """The error to report: an unknown key if there is one (a misspelt key also leaves the
    right one missing, and is the likelier cause), with the key it most likely misspells;
    else pydantic's first."""
    errors = exc.errors()
    error = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
    tags = ENVELOPE_TYPES + CHECKS  # pydantic's union tags, not fields of the file
    loc = [p for i, p in enumerate(error["loc"])
           if not (p in tags and i > 0 and isinstance(error["loc"][i - 1], int))]
    where = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in loc).lstrip(".")
    message = error["msg"].removeprefix("Value error, ")
    if error["type"] == "missing":
        message = "required field is missing"
    elif error["type"] == "extra_forbidden":
        meant = (closest_key(ProblemFile, error["loc"][:-1], str(error["loc"][-1]))
                 if exc.title == ProblemFile.__name__ else None)
        message = (f"unknown key; did you mean {meant}?" if meant else "unknown key (check "
                   "its spelling against the problem-file schema, "
                   "docs/reference/problem-schema.md)")
    elif error["type"] in ("union_tag_invalid", "union_tag_not_found"):
        message = _tag_message(error["loc"][0], error["type"] == "union_tag_invalid")
    elif error["type"] == "finite_number":
        message = "must be a finite number, not NaN or infinity"
    return InputError(prefix + (where or "(top level)"), message)


def _tag_message(table: str, unknown: bool) -> str:
    """The message for a missing or unknown `type` of an envelope or `check` of an expect."""
    key, kinds, what = (("check", CHECKS, "expectation") if table == "expect"
                        else ("type", ENVELOPE_TYPES, "envelope"))
    if unknown:
        return f"unknown {what} {key}; use one of {', '.join(kinds)}"
    return f"each {what} needs a `{key}`: one of {', '.join(kinds)}"
