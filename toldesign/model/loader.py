"""Problem files: TOML -> `schema.ProblemFile` (validation, units) -> `Problem`.

One loading pipeline for files, bundled names and plain dictionaries (e.g. an HTTP body);
every error is an `InputError` that names the field, prefixed by the file it is in.
"""

import tomllib
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from ..errors import InputError
from ..kinematics.robot import Joint, Robot
from ..kinematics.workspace import Workspace
from ..units import to_si
from . import bundled
from .allocation import build_allocation
from .expectations import build_expectations
from .problem import Problem
from .schema import CHECKS, ENVELOPE_TYPES, ProblemFile, RobotSpec, WorkspaceSpec

__all__ = ["load_problem", "problem_from_dict", "read_problem_file"]


def load_problem(path_or_name) -> Problem:
    """Read, validate and build a problem file, or a bundled problem by name.

    Raises `InputError` naming the field on bad input.

    >>> load_problem("benhabib1987").robot.dof
    6
    """
    path = bundled.resolve(str(path_or_name))
    return problem_from_dict(read_problem_file(path), name=path.stem, path=path)


def read_problem_file(path: Path, depth: int = 0) -> dict:
    """The file's tables; `extends = "other.toml"` starts from that file's, and every
    top-level key or table this file gives replaces the parent's whole. The parent's
    `[[expect]]` tables are never inherited: they check the parent's answers."""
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
    inherited = read_problem_file(path.parent / parent, depth + 1)
    inherited.pop("expect", None)
    return {**inherited, **data}


def problem_from_dict(data: dict, name: str = "problem", path: Path | None = None) -> Problem:
    """A problem from a file's tables (as `read_problem_file` gives them, or as JSON)."""
    prefix = f"{path}: " if path else ""
    try:
        spec = ProblemFile.model_validate(data)
    except ValidationError as exc:
        raise _first_error(exc, prefix) from None
    try:
        robot = _robot(spec.robot)
        workspace = _workspace(spec.workspace, robot)
        a = spec.allocation
        allocation = build_allocation(
            robot, semantics=a.semantics, statistical=a.statistical.build(),
            objective=a.objective, groups=a.groups, ratios=a.ratios, weights=a.weights,
            fixed=a.fixed, costs={g: c.model_dump() for g, c in a.costs.items()},
            bounds={g: b.model_dump() for g, b in a.bounds.items()})
        expectations = build_expectations(spec.expect, robot, allocation)
    except InputError as exc:
        raise InputError(prefix + exc.field, exc.message) from None
    return Problem(robot, workspace, [e.build() for e in spec.envelopes], allocation,
                   name=name, title=spec.title, source=spec.source, path=path,
                   expectations=expectations)


def _robot(spec: RobotSpec) -> Robot:
    joints = [Joint(j.name, j.type, *j.limits) for j in spec.joints]
    poses = {"base": (spec.base.xyz, spec.base.rpy), "tool": (spec.tool.xyz, spec.tool.rpy)}
    try:
        if spec.ets is not None:
            return Robot.from_ets(spec.ets, joints, name=spec.name, source=spec.source,
                                  **poses)
        rows = [(j.a or 0.0, j.alpha or 0.0, j.d or 0.0, j.theta or 0.0) for j in spec.joints]
        return Robot.from_dh(joints, rows, convention=spec.convention, name=spec.name,
                             source=spec.source, **poses)
    except InputError as exc:
        raise InputError(f"robot.{exc.field}", exc.message) from None


def _workspace(spec: WorkspaceSpec, robot: Robot) -> Workspace:
    if spec.configurations is None:
        return Workspace(spec.samples or 500, spec.method, spec.seed)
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
            except InputError as exc:
                raise InputError(f"{where} ({joint.name})", exc.message) from None
            if not joint.lower <= values[-1] <= joint.upper:
                raise InputError(f"{where} ({joint.name})", f"{values[-1]:g} {joint.unit} is "
                                 f"outside the joint limits [{joint.lower:g}, {joint.upper:g}]")
        rows.append(values)
    return Workspace.listed(np.array(rows))


def _first_error(exc: ValidationError, prefix: str) -> InputError:
    error = exc.errors()[0]
    tags = ENVELOPE_TYPES + CHECKS  # pydantic's union tags, not fields of the file
    loc = [p for i, p in enumerate(error["loc"])
           if not (p in tags and i > 0 and isinstance(error["loc"][i - 1], int))]
    where = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in loc).lstrip(".")
    message = error["msg"].removeprefix("Value error, ")
    if error["type"] == "missing":
        message = "required field is missing"
    elif error["type"] == "extra_forbidden":
        message = "unknown key (check its spelling against the problem-file format in the README)"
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
