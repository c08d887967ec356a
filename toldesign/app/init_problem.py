"""`toldesign init`: a commented problem file to start from, written from a robot's
kinematics (a DH table as CSV, an ETS string, or a URDF's chain), that solves as it is.

What the input does not give is filled in, and said so in a comment beside it: joint limits
+-180 deg (revolute) and +-0.5 m (prismatic) (`DEFAULT_LIMITS`); the tool point at the
flange; a 0.1 mm sphere about it; a Sobol workspace of 2000 samples; a worst-case ray
allocation with one tolerance per joint type. Every quantity is written with its unit.

A DH table's CSV has a header row naming the columns ``name, type, a, alpha, d, theta`` and,
optionally, ``lower, upper`` (the joint's limits), each with its unit in brackets or
parentheses (``a [mm]``, ``alpha (deg)``); a cell may carry its own unit instead ("25 mm"),
and a bare 0 needs none. A limit column's unit applies to the joints whose variable it
measures (deg to revolute joints, mm to prismatic ones); the others give theirs in the cell.
"""

import csv
import io
import json
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from ..kinematics import urdf
from ..kinematics.ets import ets_joints
from ..model.files import read_text_file
from ..model.loader import load_problem
from ..units import read

__all__ = ["DEFAULT_LIMITS", "SAMPLES", "SPHERE", "Joint", "from_dh", "from_ets", "from_urdf",
           "render", "write"]

DEFAULT_LIMITS = {"revolute": ("-180 deg", "180 deg"), "prismatic": ("-0.5 m", "0.5 m")}
SPHERE = "0.1 mm"  # the tool point's allowed error, a start to edit
SAMPLES = 2000
DH_COLUMNS = ("name", "type", "a", "alpha", "d", "theta")
LIMIT_COLUMNS = ("lower", "upper")
KIND = {"a": "length", "alpha": "angle", "d": "length", "theta": "angle"}
TYPES = {"revolute": "revolute", "r": "revolute", "prismatic": "prismatic", "p": "prismatic"}
MAX_CSV_BYTES = 1 << 20
_HEADER = re.compile(r"\s*([A-Za-z_]+)\s*(?:[\[(]\s*([^\])]*?)\s*[\])])?\s*")
_NAME = re.compile(r"^[A-Za-z_]\w*$")


@dataclass
class Joint:
    """A joint as the file will write it: its name, type, DH parameters as written (with
    units; none for an ETS or URDF robot), its limits as written, and where they came from
    ('' when the input gave them)."""

    name: str
    type: str
    dh: dict[str, str]
    limits: tuple[str, str]
    limits_from: str = ""


def from_dh(path: Path) -> list[Joint]:
    """The joints of the DH table at `path` (CSV, see the module); InputError naming the
    file, its row and column, for anything it cannot read."""
    text = read_text_file(path, MAX_CSV_BYTES, "DH table")
    rows = list(csv.reader(io.StringIO(text)))
    rows = [r for r in rows if any(c.strip() for c in r)]
    field = str(path)
    if len(rows) < 2:
        raise InputError(field, "needs a header row (name, type, a, alpha, d, theta, and "
                                "optionally lower, upper) and a row per joint")
    columns = [_column(h, field) for h in rows[0]]
    names = [c for c, _ in columns]
    missing = [c for c in DH_COLUMNS if c not in names]
    if missing:
        raise InputError(field, f"the header has no column {', '.join(missing)}; it has "
                                f"{', '.join(names)}")
    joints = []
    for k, row in enumerate(rows[1:], start=2):
        if len(row) != len(columns):
            raise InputError(f"{field}: row {k}", f"has {len(row)} cells; the header has "
                                                  f"{len(columns)}")
        cells = {c: (cell.strip(), unit) for (c, unit), cell in zip(columns, row, strict=True)}
        joints.append(_dh_joint(cells, f"{field}: row {k}"))
    _unique(joints, field)
    return joints


def _column(header: str, field: str) -> tuple[str, str | None]:
    match = _HEADER.fullmatch(header)
    known = DH_COLUMNS + LIMIT_COLUMNS
    if not match or match[1].lower() not in known:
        raise InputError(field, f"header {header.strip()!r} is none of the columns "
                                f"{', '.join(known)} (a unit in brackets: a [mm])")
    return match[1].lower(), (match[2] or None)


def _dh_joint(cells: dict, where: str) -> Joint:
    name = cells["name"][0]
    if not _NAME.match(name):
        raise InputError(f"{where}, name", f"{name!r} is no joint name: letters, digits and _, "
                                           "not starting with a digit")
    kind = TYPES.get(cells["type"][0].lower())
    if kind is None:
        raise InputError(f"{where} ({name}), type", f"{cells['type'][0]!r} is neither "
                                                    "revolute (R) nor prismatic (P)")
    dh = {p: _quantity(*cells[p], KIND[p], f"{where} ({name}), {p}") for p in KIND}
    variable = "length" if kind == "prismatic" else "angle"
    given = [cells.get(c, ("", None)) for c in LIMIT_COLUMNS]
    if not any(v for v, _ in given):
        return Joint(name, kind, dh, DEFAULT_LIMITS[kind], "none in the table")
    limits = tuple(_quantity(v, unit, variable, f"{where} ({name}), {c}", of_kind=True)
                   for (v, unit), c in zip(given, LIMIT_COLUMNS, strict=True))
    lower, upper = (read(v, variable) for v in limits)
    if not lower.si < upper.si:
        raise InputError(f"{where} ({name}), lower", f"lower limit {lower.show()} must be below "
                                                     f"upper limit {upper.show()}")
    return Joint(name, kind, dh, limits)


def _quantity(cell: str, unit: str | None, kind: str, where: str, of_kind=False) -> str:
    """A cell as the file writes it: with the header's unit when the cell has none (for a
    limit column, only a unit of this joint's `kind`), checked to read as a `kind`."""
    if not cell:
        raise InputError(where, "is empty: write 0 if none is meant"
                         if not of_kind else "is empty, but the other limit is given")
    try:
        float(cell)
        bare = True
    except ValueError:
        bare = False
    if bare and unit is not None and of_kind and not _is(unit, kind):
        raise InputError(where, f"the column's unit {unit!r} is no {kind} unit, as this "
                                f"joint's limit needs: write the unit in the cell")
    if bare and unit is not None:
        cell = f"{cell} {unit}"
    elif bare and float(cell) != 0:
        raise InputError(where, f"{cell} has no unit: give the column's unit in the header "
                                f"(e.g. {'a [mm]' if kind == 'length' else 'alpha [deg]'}) "
                                "or write it in the cell")
    elif bare:
        cell = "0 m" if kind == "length" else "0 deg"
    try:
        read(cell, kind)
    except InputError as exc:
        raise InputError(where, exc.message) from None
    return cell


def _is(unit: str, kind: str) -> bool:
    try:
        read(f"1 {unit}", kind)
        return True
    except InputError:
        return False


def _unique(joints: list[Joint], field: str) -> None:
    names = [j.name for j in joints]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise InputError(field, f"joint names must be unique, repeated: {', '.join(repeated)}")


def from_ets(text: str) -> list[Joint]:
    """The joints of an ETS string, their limits the defaults."""
    joints = [Joint(name, kind, {}, DEFAULT_LIMITS[kind], "an ETS string gives none")
              for name, kind in ets_joints(text, "--ets")]
    _unique(joints, "--ets")
    return joints


def from_urdf(path: Path, base: str, tip: str) -> tuple[str, list[Joint]]:
    """The URDF's robot name and the moving joints of its chain from `base` to `tip`, each
    with the file's limits (in deg or mm), or the defaults where it gives none."""
    try:
        chain = urdf.read_urdf(read_text_file(path, urdf.MAX_BYTES, "URDF file"), base, tip,
                               field=str(path))
    except InputError as exc:
        field = exc.field.replace("robot.base_link", "--base").replace("robot.tip_link",
                                                                       "--tip")
        raise InputError(field, exc.message) from None
    joints = []
    for name, kind, limits in chain.joints:
        if limits is None:
            joints.append(Joint(name, kind, {}, DEFAULT_LIMITS[kind], "none in the URDF"))
            continue
        unit, per = ("mm", 1e-3) if kind == "prismatic" else ("deg", 3.141592653589793 / 180)
        joints.append(Joint(name, kind, {}, tuple(f"{v / per:.12g} {unit}" for v in limits),
                            ""))
    return chain.name, joints


def render(name: str, joints: list[Joint], robot: dict[str, str], made_from: str,
           command: str) -> str:
    """The problem file's text (TOML, commented). `robot` holds the [robot] table's keys
    that say where the kinematics come from (convention, ets, or urdf with base_link and
    tip_link), already as TOML values."""
    kinds = [k for k in ("prismatic", "revolute") if any(j.type == k for j in joints)]
    source = (f"Kinematics from {made_from}; envelope, workspace and allocation: the "
              "defaults of toldesign init.")
    lines = [
        f"# Written by `{' '.join(command.split())}`:",
        "# a problem to start from. Every quantity has its unit; edit what is yours (the",
        "# tool point, the envelope, the limits), then",
        "#   toldesign show FILE --strict && toldesign solve FILE --strict",
        f"title = {_string(f'{name}: joint tolerances for a {SPHERE} sphere at the tool')}",
        f"source = {_string(source)}",
        "",
        "[robot]",
        f"name = {_string(name)}",
        f"source = {_string(made_from)}",
        *(f"{key} = {value}" for key, value in robot.items()),
        "# the tool point in the last joint's frame: at the flange until you give its offset",
        'tool = { xyz = ["0 mm", "0 mm", "0 mm"] }',
    ]
    for j in joints:
        lines += ["", "[[robot.joints]]", f"name = {_string(j.name)}"]
        if "urdf" not in robot:
            lines.append(f"type = {_string(j.type)}")
        lines += [f"{p} = {_string(v)}" for p, v in j.dh.items()]
        note = (f"  # {j.limits_from}: the default +-{j.limits[1]}" if j.limits_from else "")
        lines.append(f"limits = [{_string(j.limits[0])}, {_string(j.limits[1])}]{note}")
    groups = ", ".join(
        f"{kind} = [{', '.join(_string(j.name) for j in joints if j.type == kind)}]"
        for kind in kinds)
    lines += [
        "",
        "[workspace]  # configurations of the joint box the envelope must hold at",
        f"samples = {SAMPLES}",
        'method = "sobol"  # quasi-random: the box covered evenly',
        "seed = 0",
        "",
        "[[envelopes]]  # the tool point's position error within a sphere about it",
        'type = "sphere"',
        f"radius = {_string(SPHERE)}",
        "",
        "[allocation]",
        'semantics = "worst-case"  # the error bounded over every combination of joint errors',
        'objective = "ray"  # the largest tolerances along a fixed direction',
        f"groups = {{ {groups} }}  # one tolerance per joint type",
    ]
    if len(kinds) == 2:
        lines += ["# k = t_prismatic / t_revolute in m per rad (1: 0.01 mm beside 0.01 mrad)",
                  "ratios = [1.0]"]
    return "\n".join(lines) + "\n"


def _string(text: str) -> str:
    """A TOML basic string (JSON's escapes are TOML's)."""
    return json.dumps(text, ensure_ascii=False)


def relative(path: Path, folder: Path) -> str:
    """`path` as the problem file in `folder` names it: relative where it can be."""
    try:
        return os.path.relpath(path.resolve(), folder.resolve())
    except ValueError:  # another drive
        return str(path.resolve())


def write(out: Path, *, dh: Path | None = None, convention: str = "standard",
          ets: str | None = None, urdf_file: Path | None = None, base: str | None = None,
          tip: str | None = None, name: str | None = None, force: bool = False,
          command: str = "toldesign init") -> Path:
    """Write the problem file `out` from exactly one of `dh` (a CSV file), `ets` or
    `urdf_file` (with `base` and `tip` links), after loading it (its notes shown as any
    problem's): a file that does not load is not written. InputError naming the option."""
    given = [flag for flag, v in (("--dh", dh), ("--ets", ets), ("--urdf", urdf_file))
             if v is not None]
    if len(given) != 1:
        raise InputError("--dh", "give the kinematics as exactly one of --dh FILE.csv, "
                                 "--ets TEXT or --urdf FILE"
                         + (f", not {' and '.join(given)}" if given else ""))
    if (base is None or tip is None) and urdf_file is not None:
        raise InputError("--base" if base is None else "--tip",
                         "a URDF's chain runs from --base LINK to --tip LINK: give both")
    if (base is not None or tip is not None) and urdf_file is None:
        raise InputError("--base", "names a URDF's link: only with --urdf")
    if out.suffix != ".toml":
        raise InputError("--out", f"write a .toml problem file, not {out.name!r}")
    if not out.parent.is_dir():
        raise InputError("--out", f"no folder {str(out.parent)!r} to write {out.name!r} into")
    if out.exists() and not force:
        raise InputError("--out", f"{str(out)!r} exists; --force replaces it")
    if dh is not None:
        joints = from_dh(dh)
        robot = {"convention": _string(convention)}
        made_from = f"the {convention} DH table {dh.name}"
        name = name or dh.stem
    elif ets is not None:
        joints = from_ets(ets)
        robot = {"ets": _string(ets)}
        made_from = "an ETS string"
        name = name or "robot"
    else:
        urdf_name, joints = from_urdf(urdf_file, base, tip)
        robot = {"urdf": _string(relative(urdf_file, out.parent)),
                 "base_link": _string(base), "tip_link": _string(tip)}
        made_from = f"the URDF {urdf_file.name}, {base} to {tip}"
        name = name or urdf_name
    text = render(name, joints, robot, made_from, command)
    with tempfile.NamedTemporaryFile("w", suffix=".toml", dir=out.parent, delete=False,
                                     encoding="utf-8") as f:
        f.write(text)
    made = Path(f.name)
    try:
        load_problem(made)
        os.replace(made, out)
    except InputError as exc:
        _, _, field = exc.field.partition(": ")
        raise InputError(given[0], f"the file it would write does not load ({field or 'file'}:"
                                   f" {exc.message})") from None
    finally:
        made.unlink(missing_ok=True)
    return out
