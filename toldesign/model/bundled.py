"""The problems shipped with toldesign: found by name, e.g. `benhabib1987`, and listed.

`summaries()` (`toldesign list`) reads each one's tables, not the whole problem: no robot is
built and nothing validated (each bundled file is validated when it is used, and by the
tests), so listing them imports neither numpy nor pydantic."""

from pathlib import Path

from ..errors import InputError
from .files import file_kind, read_problem_file

__all__ = ["PROBLEMS_DIR", "STUDIES_DIR", "bundled_problems", "bundled_studies", "file_kind",
           "resolve", "resolve_study", "summaries"]

_HERE = Path(__file__).resolve().parent.parent


def _shipped(name: str) -> Path:
    """A folder of shipped files: copied into the package in a wheel (pyproject's
    force-include: `_problems`, `_studies`), beside it in a source checkout."""
    return next((d for d in (_HERE / f"_{name}", _HERE.parent / name) if d.is_dir()),
                _HERE.parent / name)


PROBLEMS_DIR = _shipped("problems")  # robots/ and data/ inside it, as the files name them
STUDIES_DIR = _shipped("studies")


def bundled_problems() -> dict[str, Path]:
    """Name -> path of every bundled problem file."""
    return {p.stem: p for p in sorted(PROBLEMS_DIR.glob("*.toml"), key=lambda p: p.stem)}


def bundled_studies() -> dict[str, Path]:
    """Name -> path of every bundled study file (`toldesign study tool-length`)."""
    return {p.stem: p for p in sorted(STUDIES_DIR.glob("*.toml"), key=lambda p: p.stem)}


def resolve_study(name_or_path: str | Path) -> tuple[Path, bool]:
    """A study file's path, and whether it is a bundled study named by its name (a path
    that is a file wins over a bundled name, as for problems)."""
    path = Path(name_or_path)
    if path.is_file() or str(name_or_path) not in bundled_studies():
        return path, False
    return bundled_studies()[str(name_or_path)], True


def resolve(name_or_path: str) -> Path:
    """A path to a problem file (a regular file), or the name of a bundled problem.

    A path that exists but is no regular file (a folder, a FIFO, a device) is refused with
    what it is, unless it is also a bundled problem's name.
    """
    if not str(name_or_path).strip():  # Path("") is the current folder: never meant
        raise InputError("problem", "is empty: give a problem file (TOML) or a bundled "
                                    "problem's name")
    path = Path(name_or_path)
    if path.is_file():
        return path
    bundled = bundled_problems()
    if name_or_path in bundled:
        return bundled[name_or_path]
    try:
        mode = path.stat().st_mode
    except (OSError, ValueError):
        mode = None
    if mode is not None:
        raise InputError("problem", f"{name_or_path!r} is {file_kind(mode)}, not a regular "
                                    "file: give a problem file (TOML) or a bundled problem's "
                                    "name")
    raise InputError("problem", f"{name_or_path!r} is neither a file nor a bundled problem "
                                f"({', '.join(bundled) or 'none found'})")


def summaries() -> dict:
    """`toldesign list --json`: each bundled problem's name, joints, geometric contributors,
    title, robot and its source, from its tables (a URDF robot's joints counted along its
    chain, a URDF's robot name where the file gives none)."""
    listed = []
    for name, path in bundled_problems().items():
        data = read_problem_file(path)
        robot = data.get("robot", {})
        tolerances = data.get("tolerances", {})
        joints, robot_name = len(robot.get("joints", [])), robot.get("name")
        if "urdf" in robot or "urdf_text" in robot:
            joints, urdf_name = _urdf_joints(robot)
            robot_name = robot_name or urdf_name
        listed.append({"name": name, "joints": joints,
                       "geometric": len(tolerances.get("geometric", [])),
                       "title": data.get("title", ""), "robot": robot_name,
                       "source": robot.get("source", "")})
    return {"problems": listed}


def _urdf_joints(robot: dict) -> tuple[int, str]:
    """The moving joints on a bundled URDF's chain from robot.base_link up to robot.tip_link,
    and the URDF's robot name (lxml alone: no robot is built)."""
    from lxml import etree

    text = robot.get("urdf_text") or Path(robot["urdf"]).read_bytes()
    root = etree.fromstring(text.encode() if isinstance(text, str) else text,
                            etree.XMLParser(resolve_entities=False, no_network=True))
    above = {j.find("child").get("link"): j for j in root.findall("joint")}  # child -> joint
    link, moving = robot["tip_link"], 0
    for _ in range(len(above)):  # each joint once at most (a test holds these to the robot)
        if link == robot["base_link"]:
            break
        joint = above[link]
        moving += joint.get("type") != "fixed"
        link = joint.find("parent").get("link")
    return moving, root.get("name", "")
