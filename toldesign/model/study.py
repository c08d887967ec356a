"""Design studies: a STUDY.toml file -> the problem of every point (as JSON-ready tables).

A study is a base problem (a bundled name or a path from the study file's folder) and sweep
axes over its fields, each named by its path in the problem file (`robot.tool.xyz[2]`,
`robot.joints[q2].a` by joint name, `envelopes[0].half_widths`,
`allocation.costs.prismatic.b`, `allocation.ratios`, `allocation.semantics`):

```toml
title = "..."
problem = "benhabib1987"           # or "../problems/arm.toml", from this file's folder
mode = "product"                   # every combination of the axes; "list": [[points]]
certify = false                    # certified solves (the continuous joint box)

[prove]                            # optional: every answer proved (columns prove.*)
budget = 10                        # seconds per answer; gap = 1e-3: the proofs' gap

[set]                              # optional: fields set at every point
"allocation.ratios" = [0.1]

[[axes]]
path = "robot.tool.xyz[2]"
values = ["0.05 m", "0.1 m"]       # quantities as in problem files
# or: start = 0.05, stop = 0.30, num = 6, unit = "m", spacing = "linear" | "log"
```

With ``mode = "list"``, ``[[points]]`` tables give each point's fields instead
(``{ "robot.tool.xyz[2]" = "0.1 m", "allocation.semantics" = "paper" }``).

With ``[prove]``, each answer of each point (each ray of a ratio sweep) is also proved over
the whole joint box x its whole joint-error box through fk(q + dq) (`Problem.prove`, the
worst case whatever semantics allocated it): columns ``prove.status``, ``prove.upper`` and
``prove.lower`` (the largest upper and lower bounds over the envelopes) and ``prove.gap``.

Every point's problem is validated through the problem-file schema when the study is read,
so a bad path or value is refused with the point and the field named. Read within
`errors.strict()` (`toldesign study --strict`), every point's problem says `[options] strict =
true`, so the worker that solves it refuses what would be a note. No Dask here: the
runner (`toldesign.app.study`) sends each point's tables, as JSON, to a worker.
"""

import copy
import hashlib
import itertools
import json
import math
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..errors import InputError, is_strict
from ..units import Written, read
from . import bundled
from .loader import _first_error, read_text_file, self_contained
from .schema import ProblemFile, quantity_at
from .semantics import SEMANTICS

__all__ = ["MAX_POINTS", "Point", "Study", "StudyFile", "build_study", "get_path", "load_study",
           "parse_path", "point_hash", "set_path"]

MAX_POINTS = 100_000  # the most points one study may have
HASH_VERSION = 1  # bumped when what a point's hash covers changes


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class AxisSpec(_Strict):
    """One sweep axis: a field's path, and its values (listed, or a linear/log range)."""

    path: str = Field(min_length=1)
    values: list[Any] | None = Field(default=None, min_length=1)
    start: float | None = None
    stop: float | None = None
    num: int | None = Field(default=None, ge=1, le=MAX_POINTS)
    unit: str = ""
    spacing: Literal["linear", "log"] = "linear"

    @model_validator(mode="after")
    def _values_or_range(self):
        ranged = [k for k in ("start", "stop", "num") if getattr(self, k) is not None]
        if self.values is not None and ranged:
            raise ValueError("give either `values` or `start`, `stop` and `num`, not both")
        if self.values is None and len(ranged) != 3:
            raise ValueError("give `values`, or all of `start`, `stop` and `num`")
        if self.values is None and self.spacing == "log" and not (
                self.start > 0 and self.stop > 0):
            raise ValueError("a log range needs `start` and `stop` above 0")
        if self.values is not None and (self.unit or self.spacing != "linear"):
            raise ValueError("`unit` and `spacing` go with a range (`start`, `stop`, `num`)")
        parse_path(self.path)  # a malformed path is refused here
        return self

    def points(self) -> list[Any]:
        """The axis's values: as given, or the range's numbers (with its unit, as text)."""
        if self.values is not None:
            return list(self.values)
        if self.num == 1:
            numbers = [self.start]
        elif self.spacing == "log":
            a, b = math.log(self.start), math.log(self.stop)
            numbers = [math.exp(a + (b - a) * k / (self.num - 1)) for k in range(self.num)]
        else:
            numbers = [self.start + (self.stop - self.start) * k / (self.num - 1)
                       for k in range(self.num)]
        numbers = [float(f"{x:.12g}") for x in numbers]  # 0.15000000000000002 -> 0.15
        return [f"{x!r} {self.unit}" if self.unit else x for x in numbers]


class ProveSpec(_Strict):
    """`[prove]`: prove every answer, each within `budget` seconds and to `gap`."""

    budget: float = Field(default=10.0, gt=0, le=86400)
    gap: float = Field(default=1e-3, gt=0, le=1)


class StudyFile(_Strict):
    """STUDY.toml, as read (see the module's docstring)."""

    title: str = ""
    problem: str | dict[str, Any] = Field(min_length=1)  # a file, a bundled name, or tables
    mode: Literal["product", "list"] = "product"
    certify: bool = False
    semantics: Literal[SEMANTICS] | None = None  # default: each point's allocation's
    prove: ProveSpec | None = None  # every answer proved too
    set: dict[str, Any] = {}
    axes: list[AxisSpec] = []
    points: list[dict[str, Any]] = []

    @model_validator(mode="after")
    def _axes_or_points(self):
        if self.mode == "product":
            if not self.axes:
                raise ValueError('a "product" study needs [[axes]] to sweep')
            if self.points:
                raise ValueError('[[points]] belong to mode = "list"; a "product" study '
                                 "sweeps [[axes]]")
            paths = [a.path for a in self.axes]
            repeated = sorted({p for p in paths if paths.count(p) > 1})
            if repeated:
                raise ValueError(f"each axis sweeps its own field, repeated: "
                                 f"{', '.join(repeated)}")
        else:
            if not self.points:
                raise ValueError('a "list" study needs [[points]]')
            if self.axes:
                raise ValueError('[[axes]] belong to mode = "product"; a "list" study gives '
                                 "[[points]]")
            for k, point in enumerate(self.points):
                if not point:
                    raise ValueError(f"points[{k}] sets no field")
                for path in point:
                    parse_path(path)
        for path in self.set:
            parse_path(path)
        return self

    @property
    def counted(self) -> str:
        """The field that makes the points: `axes` (product) or `points` (list)."""
        return "axes" if self.mode == "product" else "points"

    def count(self) -> int:
        """How many points the study makes (before any is built)."""
        if self.mode == "product":
            return math.prod(len(a.points()) if a.values is not None else a.num
                             for a in self.axes)
        return len(self.points)


# --- paths ---------------------------------------------------------------------------------

_TOKEN = re.compile(r"\.?([A-Za-z_]\w*)|\[(\d+|[A-Za-z_]\w*)\]")


def parse_path(path: str) -> list[str | int]:
    """`robot.joints[q2].a` -> ["robot", "joints", "q2", "a"] as keys, indices and names;
    an integer in brackets is an index, a name in brackets the list item of that `name`.

    >>> parse_path("robot.tool.xyz[2]")
    ['robot', 'tool', 'xyz', 2]
    >>> parse_path("robot.joints[q2].a")
    ['robot', 'joints', '[q2]', 'a']
    """
    tokens, at = [], 0
    if not isinstance(path, str) or not path or path[0] in ".[":
        raise ValueError(f"path {path!r} must start with a field name, e.g. robot.tool.xyz[2]")
    while at < len(path):
        match = _TOKEN.match(path, at)
        if match is None or (match.group(1) and at > 0 and path[at] != "."):
            raise ValueError(f"path {path!r}: cannot read {path[at:]!r} (write fields as "
                             "a.b, list items as [0] or by name as [q2])")
        key, item = match.groups()
        if key is not None:
            tokens.append(key)
        else:
            tokens.append(int(item) if item.isdigit() else f"[{item}]")
        at = match.end()
    return tokens


def set_path(data: dict, path: str, value) -> None:
    """Set the field at `path` in the problem tables `data` (in place). Tables on the way
    that the base problem leaves out are made; list items must be there already.

    Raises `InputError` naming the path."""
    tokens = parse_path(path)
    node: Any = data
    for k, token in enumerate(tokens):
        last = k == len(tokens) - 1
        here = _shown(tokens[:k + 1])
        if isinstance(token, str) and not token.startswith("["):
            if not isinstance(node, dict):
                raise InputError(here, f"{_shown(tokens[:k]) or 'the problem'} is not a table")
            if last:
                node[token] = copy.deepcopy(value)
                return
            if token not in node or node[token] is None:
                if isinstance(tokens[k + 1], int) or str(tokens[k + 1]).startswith("["):
                    raise InputError(here, "the base problem gives no such list: set the "
                                           "whole of it instead")
                node[token] = {}
            node = node[token]
            continue
        if not isinstance(node, list):
            raise InputError(here, f"{_shown(tokens[:k])} is not a list")
        if isinstance(token, int):
            if token >= len(node):
                raise InputError(here, f"{_shown(tokens[:k])} has {len(node)} items "
                                       f"(0 to {len(node) - 1})")
            index = token
        else:
            name = token[1:-1]
            names = [item.get("name") for item in node if isinstance(item, dict)]
            if name not in names:
                raise InputError(here, f"no item named {name!r} in {_shown(tokens[:k])}"
                                       + (f" (named: {', '.join(map(str, names))})"
                                          if any(names) else ""))
            index = names.index(name)
        if last:
            node[index] = copy.deepcopy(value)
            return
        node = node[index]


def get_path(data, path: str):
    """The value at `path` in tables (e.g. a validated problem's `model_dump()`: SI).

    Raises `LookupError` where the tables have no such field (e.g. a list item by a name
    that the point itself changed)."""
    node = data
    for token in parse_path(path):
        if isinstance(token, str) and token.startswith("["):
            found = [item for item in node if isinstance(item, dict)
                     and item.get("name") == token[1:-1]]
            if not found:
                raise LookupError(path)
            node = found[0]
        else:
            node = node[token]
    return node


def _shown(tokens) -> str:
    return "".join(f"[{t}]" if isinstance(t, int) else t if t.startswith("[") else f".{t}"
                   for t in tokens).lstrip(".")


# --- points --------------------------------------------------------------------------------

@dataclass(frozen=True)
class Point:
    """One point of a study: the swept fields' values, and the whole problem there."""

    index: int
    inputs: dict[str, Any]  # path -> value, as the study gives it
    problem: dict  # the problem's tables (JSON-ready), `extends` resolved
    hash: str  # of the problem and the solve options: where its result is stored
    si: dict[str, Any]  # path -> value as the schema reads it (SI; a list, a name)

    def to_json(self) -> str:
        return json.dumps(self.problem, sort_keys=True)


@dataclass(frozen=True)
class Study:
    path: Path | None  # the study file's (None: sent over HTTP)
    spec: StudyFile
    name: str  # the base problem's name
    points: list[Point]

    @property
    def swept(self) -> list[str]:
        """The swept paths, in order: the axes' (product) or every path points set (list)."""
        if self.spec.mode == "product":
            return [a.path for a in self.spec.axes]
        return list(dict.fromkeys(p for point in self.spec.points for p in point))

    @property
    def options(self) -> dict:
        return _options(self.spec)

    @property
    def prove(self) -> dict | None:
        """The proofs' budget and gap, or None: the answers are not proved."""
        return None if self.spec.prove is None else self.spec.prove.model_dump()

    def written(self, path: str) -> Written | None:
        """How the swept `path`'s values are written (`units.Written` of the first point's,
        or its list's first entry: SI value and unit, a bare number SI), for tables and
        figures; None for a field that holds no length or angle."""
        kind = quantity_at(parse_path(path))
        if kind is None or not self.points:
            return None
        value = self.points[0].inputs.get(path)
        while isinstance(value, list) and value:
            value = value[0]
        try:
            return read(value, kind)
        except InputError:
            return None


def _options(spec: StudyFile) -> dict:
    """What the points are solved with (their hashes cover it; `prove` only when set, so
    that the points of a study without it keep their stored results)."""
    options = {"certify": spec.certify, "semantics": spec.semantics}
    if spec.prove is not None:
        options["prove"] = spec.prove.model_dump()
    return options


def point_hash(problem: dict, options: dict) -> str:
    """The hash a point's result is stored under: its whole problem and the solve options
    (a changed base problem is a new point, never an old result)."""
    text = json.dumps({"version": HASH_VERSION, "problem": problem, "options": options},
                      sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def load_study(path: Path | str) -> Study:
    """Read STUDY.toml and every point's problem, validated (an `InputError` names the
    study file's field, or the point and the problem field)."""
    path = Path(path)
    try:
        data = tomllib.loads(read_text_file(path, what="study file"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(str(path), f"invalid TOML: {exc}") from None
    return build_study(data, path)


def build_study(data: dict, path: Path | None = None,
                check: Callable[[int, ProblemFile], None] | None = None) -> Study:
    """A study from its tables: `path` is the study file's (its folder is where a `problem`
    file is looked for); without one (a study sent over HTTP) no file is read, and `problem`
    must be the problem's tables or a bundled problem's name, and no point may name a file
    (`extends`, `robot.urdf`). Every point's problem is validated; `check(k, spec)`, if
    given, sees each point's validated problem (the service holds it to its limits)."""
    where = f"{path}: " if path is not None else ""
    try:
        spec = StudyFile.model_validate(data)
    except ValidationError as exc:
        raise _first_error(exc, where) from None
    if isinstance(spec.problem, dict):
        base, name = copy.deepcopy(spec.problem), "problem"
    elif path is None:
        if spec.problem not in bundled.bundled_problems():
            raise InputError("problem", f"a study sent to the service names no file: give the "
                             f"problem's tables, or a bundled problem "
                             f"({', '.join(bundled.bundled_problems())})")
        base, name = self_contained(bundled.bundled_problems()[spec.problem]), spec.problem
    else:
        base_path = _base_path(spec.problem, path)
        base, name = self_contained(base_path), base_path.stem
    base.pop("expect", None)  # a study solves; it holds no expectations
    if is_strict():  # `study --strict`: every point's problem strict where it is solved
        set_path(base, "options.strict", True)
    try:
        for key, value in spec.set.items():
            set_path(base, key, value)
    except InputError as exc:
        raise InputError(f"{where}set.{exc.field}", exc.message) from None
    count = spec.count()
    if count > MAX_POINTS:
        raise InputError(f"{where}{spec.counted}", f"make {count:,} points, more than "
                                                   f"{MAX_POINTS:,}")
    if spec.mode == "product":
        axes = [a.points() for a in spec.axes]
        combos = [dict(zip([a.path for a in spec.axes], values, strict=True))
                  for values in itertools.product(*axes)]
    else:
        combos = [dict(p) for p in spec.points]
    options = _options(spec)
    points, seen = [], {}
    for k, inputs in enumerate(combos):
        problem = copy.deepcopy(base)
        label = f"{where}point {k} ({_label(inputs)})"
        try:
            for key, value in inputs.items():
                set_path(problem, key, value)
            if path is None:
                _names_no_file(problem)
        except InputError as exc:
            raise InputError(f"{label}: {exc.field}", exc.message) from None
        try:
            validated = ProblemFile.model_validate(problem)
        except ValidationError as exc:
            raise _first_error(exc, f"{label}: ") from None
        if spec.prove is not None and validated.workspace.task is not None:
            raise InputError(f"{label}: workspace", "[prove] bounds a joint box or listed "
                                                    "configurations; a task-space workspace "
                                                    "(poses solved by IK) is not proved")
        if check is not None:
            check(k, validated)
        resolved = validated.model_dump()
        digest = point_hash(problem, options)
        if digest in seen:
            raise InputError(label, f"is the same problem as point {seen[digest]}")
        seen[digest] = k
        si = {key: _si(resolved, key, value) for key, value in inputs.items()}
        points.append(Point(k, inputs, problem, digest, si))
    return Study(path, spec, name, points)


def _names_no_file(problem: dict) -> None:
    if "extends" in problem:
        raise InputError("extends", "a study sent to the service can name no file")
    robot = problem.get("robot")
    if isinstance(robot, dict) and "urdf" in robot:
        raise InputError("robot.urdf", "a study sent to the service can name no file: give "
                                       "the URDF's XML as robot.urdf_text")
    workspace = problem.get("workspace")
    for kind in ("poses", "trajectory"):
        table = workspace.get(kind) if isinstance(workspace, dict) else None
        if isinstance(table, dict) and "file" in table:
            raise InputError(f"workspace.{kind}.file", "a study sent to the service can name "
                                                       "no file: give the table as csv text, "
                                                       "or columns and rows")


def _si(resolved: dict, path: str, given):
    """The swept value as the schema reads it (SI), or as given where the validated
    problem has no such path any more (an axis that renames the item it names)."""
    try:
        return _plain(get_path(resolved, path))
    except (LookupError, TypeError):
        return _plain(given)


def _plain(value):
    """Tuples as lists, models' dumps as they are: JSON-ready."""
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _label(inputs: dict) -> str:
    return ", ".join(f"{k} = {json.dumps(v)}" for k, v in inputs.items())


def _base_path(problem: str, study: Path) -> Path:
    """A problem file, from the study file's folder, or else a bundled problem's name."""
    candidate = study.parent / problem
    if candidate.is_file():
        return candidate
    if problem in bundled.bundled_problems():
        return bundled.bundled_problems()[problem]
    raise InputError(f"{study}: problem", f"{problem!r} is neither a file (from "
                     f"{str(study.parent)!r}) nor a bundled problem "
                     f"({', '.join(bundled.bundled_problems())})")
