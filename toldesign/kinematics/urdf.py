"""A serial chain read from a URDF: the joints and elementary transforms from one link to another.

URDF (the ROS Unified Robot Description Format) describes a tree of links joined by joints;
each joint has an origin (xyz, then roll-pitch-yaw about the fixed axes: R = Rz(yaw) Ry(pitch)
Rx(roll)) in its parent link's frame, and moves about or along its unit `axis` in the frame
after the origin. The chain from `base_link` down to `tip_link` becomes, joint by joint,
``tx ty tz rz ry rx`` constants of the origin and one rotation (revolute, continuous) or
translation (prismatic) about the axis carrying the joint variable; fixed joints contribute
their origin only. Limits come from each joint's <limit>; a continuous joint gets
[-pi, pi].

Geometric tolerance contributors: any origin component of a joint on the chain (x, y, z,
roll, pitch, yaw) gets a variable added to it (a transform of the same kind and axis right
after the component's own), and a moving joint's axis u two tilt angles: the joint's
transform J becomes R1 R2 J R2^T R1^T, R1 = Rot(p1, tilt1), R2 = Rot(p2, tilt2), which moves
the axis to R1 R2 u (to first order u + tilt1 p1 x u + tilt2 p2 x u) and leaves the frame
before the joint, and the one after it at q = 0, where they were. p1 is the coordinate
axis least aligned with u (the first on a tie) made perpendicular to u, p2 = u x p1: for
u = z, p1 = x and p2 = y.

The XML is parsed by urdfdom-py (`urdf_parser_py`), from an lxml tree built with external
entities, DTD loading and the network off, and a document with any <!DOCTYPE> is
refused: a URDF can name no file to read and expand no entity.

The file is read one way only, or refused naming the joint or link: the whole file's joints
must make one tree (every joint's links declared, each link the child of one joint at most,
no loop, one root: a link that is nobody's child), checked over every joint, not only the
chain's; no two links or two joints share a name; an axis is scaled by its largest component
before it is normalised (so that "1e160 0 0" is x, not an overflow), and one that is zero or
not finite is no direction; an origin's lengths are at most `ets.MAX_LENGTH`.
"""

import math
import re
import sys
import threading
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from . import ets
from .ets import Elementary

__all__ = ["MAX_BYTES", "PARAMETERS", "UrdfChain", "read_urdf", "tilt_axes"]

MAX_BYTES = 4 * 2**20  # a URDF larger than this is refused (meshes are not read)
MAX_JOINTS = 64  # joints along the chain, fixed ones included
PARAMETERS = (*ets.POSE_PARAMETERS, "tilt1", "tilt2")  # a joint's geometric contributors
_QUIET = threading.Lock()  # the parser's error hook is one global

@dataclass(frozen=True)
class UrdfChain:
    """What a URDF's chain gives a Robot: its name, the moving joints (name, type, limits in
    SI or None where the file gives none) in order from the base, the elementary transforms,
    and the joints' names in order (fixed ones too)."""

    name: str
    joints: list[tuple[str, str, tuple[float, float] | None]]
    chain: list[Elementary]
    path: list[str]


def read_urdf(text: str | bytes, base_link: str, tip_link: str,
              field: str = "robot.urdf",
              geometric: tuple[tuple[str, str], ...] = ()) -> UrdfChain:
    """The serial chain from `base_link` to `tip_link` of the URDF document `text`.

    `geometric` lists contributors (joint name, parameter of PARAMETERS); the k-th becomes
    variable (moving joints) + k of the chain.

    Raises `InputError` naming `field` (or the joint or link at fault) for XML that does not
    parse, joints that make no tree anywhere in the file (a link with two parents, a loop, two
    roots, an undeclared link), a name given twice, a missing link, a tip that is not below
    the base, a mimic joint, a floating or planar joint, an axis that is no direction, an
    origin beyond `ets.MAX_LENGTH`; a chain of more than MAX_JOINTS joints; a contributor
    of no joint on the chain, of an unknown parameter, given twice, or tilting a fixed
    joint. Limits are as the file gives them,
    None where it gives none: the caller checks them, after its own overrides.
    """
    robot, node = _parse(text, field)
    links = {link.name for link in robot.links}
    for which, name in (("base_link", base_link), ("tip_link", tip_link)):
        if name not in links:
            raise InputError(f"robot.{which}", f"no link {name!r} in the URDF; its links are "
                                               f"{', '.join(sorted(links))}")
    parent_joint = _tree(robot, field)
    path, link = [], tip_link
    while link != base_link:
        if link not in parent_joint:
            raise InputError("robot.tip_link", f"link {tip_link!r} is not below link "
                                               f"{base_link!r} in the URDF's tree")
        joint = parent_joint[link]
        path.append(joint)
        link = joint.parent
    if len(path) > MAX_JOINTS:
        raise InputError(field, f"the chain from {base_link!r} to {tip_link!r} has "
                                f"{len(path)} joints; at most {MAX_JOINTS}")
    path.reverse()
    varied = _contributors(path, geometric)
    joints, chain = [], []
    for joint in path:
        where = f"{field}: joint {joint.name}"
        mine = varied.get(joint.name, {})
        if getattr(joint, "mimic", None) is not None:
            raise InputError(where, f"mimics joint {joint.mimic.joint!r}: a coupled joint is "
                                    "not an independent tolerance contributor; not supported")
        if joint.type not in ("fixed", "revolute", "continuous", "prismatic"):
            raise InputError(where, f"type {joint.type!r} is not supported: use fixed, "
                                    "revolute, continuous or prismatic")
        origin = joint.origin
        xyz = tuple(float(v) for v in (origin.xyz if origin is not None else (0, 0, 0)))
        rpy = tuple(float(v) for v in (origin.rpy if origin is not None else (0, 0, 0)))
        if not all(math.isfinite(v) for v in xyz + rpy):
            raise InputError(where, f"its origin is not finite: xyz {xyz}, rpy {rpy}")
        for name, v in zip("xyz", xyz, strict=True):
            try:
                ets.in_scale(v, f"its origin's {name}")
            except InputError as exc:
                raise InputError(where, exc.message) from None
        chain += ets.pose(xyz, rpy, mine)
        if joint.type == "fixed":
            continue
        axis = _direction(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), where)
        prismatic = joint.type == "prismatic"
        chain += _tilted(Elementary("t" if prismatic else "r", axis, 0.0, len(joints)), mine)
        joints.append((joint.name, "prismatic" if prismatic else "revolute",
                       _limits(joint, node)))
    if not joints:
        raise InputError("robot.tip_link", f"no moving joint between {base_link!r} and "
                                           f"{tip_link!r}")
    return UrdfChain(robot.name or "robot", joints, chain, [j.name for j in path])


def _tree(robot, field: str) -> dict:
    """child link -> its joint, once the whole file's joints are found to make one tree:
    names unique, every joint's links declared, one parent per link, no loop, one root."""
    for kind, items in (("link", robot.links), ("joint", robot.joints)):
        seen: dict[str, int] = {}
        for k, item in enumerate(items):
            if item.name in seen:
                first = seen[item.name]
                ends = (f" ({items[first].parent} -> {items[first].child} and {item.parent} "
                        f"-> {item.child})" if kind == "joint" else "")
                raise InputError(f"{field}: {kind} {item.name}",
                                 f"two {kind}s have this name: the {_ordinal(first)} and the "
                                 f"{_ordinal(k)} <{kind}>{ends}; names must be unique")
            seen[item.name] = k
    declared = [link.name for link in robot.links]
    known = set(declared)
    parent_joint: dict = {}
    for joint in robot.joints:
        for end, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in known:
                raise InputError(f"{field}: joint {joint.name}",
                                 f"its {end} link {link!r} is no <link> of the file")
        if joint.child in parent_joint:
            raise InputError(f"{field}: joint {joint.name}",
                             f"link {joint.child!r} already has parent joint "
                             f"{parent_joint[joint.child].name!r}: a closed chain, which a "
                             "serial robot cannot have")
        parent_joint[joint.child] = joint
    order = {joint.name: k for k, joint in enumerate(robot.joints)}
    rooted = {link for link in declared if link not in parent_joint}
    for start in declared:  # up from each link until a root or a link seen on the way
        trail, link = [], start
        while link not in rooted:
            if link in trail:
                loop = sorted((parent_joint[x] for x in trail[trail.index(link):]),
                              key=lambda j: order[j.name])
                last = loop[-1]
                why = (f"its parent and child are both link {last.child!r}"
                       if last.child == last.parent else
                       f"its child {last.child!r} is an ancestor of its parent "
                       f"{last.parent!r}: joints {', '.join(j.name for j in loop)} make a loop")
                raise InputError(f"{field}: joint {last.name}", f"{why}, and a URDF is a tree")
            trail.append(link)
            link = parent_joint[link].parent
        rooted.update(trail)
    roots = [link for link in declared if link not in parent_joint]
    if len(roots) > 1:
        raise InputError(field, f"links {roots[0]!r} and {roots[1]!r} are both roots (nobody's "
                                "child): a URDF is one tree; join them by a joint or drop one")
    return parent_joint


def _ordinal(k: int) -> str:
    """0 -> "1st", 1 -> "2nd", 10 -> "11th"."""
    n = k + 1
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def _direction(axis, where: str) -> tuple[float, float, float]:
    """The unit vector along `axis`, scaled by its largest component first so that no square
    overflows or underflows; refused if zero or not finite."""
    vector = np.array(axis, dtype=float)
    largest = float(np.abs(vector).max()) if vector.size == 3 else 0.0
    if not (np.all(np.isfinite(vector)) and largest > 0):
        raise InputError(where, f"its axis {vector.tolist()} is not a direction")
    if np.any((vector != 0) & (np.abs(vector) < sys.float_info.min)):
        raise InputError(where, f"its axis {vector.tolist()} has a component below "
                                f"{sys.float_info.min:.3g}, where doubles keep too few digits "
                                "to give its direction")
    vector = vector / largest
    return tuple(float(v) for v in _snap(vector / np.linalg.norm(vector)))


def _contributors(path: list, geometric) -> dict[str, dict[str, int]]:
    """joint name -> {parameter: index of its contributor's variable}."""
    moving = sum(joint.type != "fixed" for joint in path)
    by_name = {joint.name: joint for joint in path}
    varied: dict[str, dict[str, int]] = {}
    for k, (name, parameter) in enumerate(geometric):
        where = f"geometric[{k}]"
        if name not in by_name:
            raise InputError(f"{where}.joint", f"no joint {name!r} on the chain; its joints "
                                               f"are {', '.join(by_name)}")
        if parameter not in PARAMETERS:
            raise InputError(f"{where}.parameter", f"a URDF joint's parameter is one of "
                                                   f"{', '.join(PARAMETERS)}, not {parameter!r}")
        if parameter.startswith("tilt") and by_name[name].type == "fixed":
            raise InputError(f"{where}.parameter", f"joint {name!r} is fixed: it has no axis "
                                                   "to tilt")
        if parameter in varied.get(name, {}):
            raise InputError(where, f"{name}.{parameter} is given twice")
        varied.setdefault(name, {})[parameter] = moving + k
    return varied


def tilt_axes(axis) -> tuple[np.ndarray, np.ndarray]:
    """(p1, p2): the directions about which tilt1 and tilt2 turn the unit `axis` u; p1 the
    coordinate axis least aligned with u made perpendicular to u, p2 = u x p1.

    >>> [v.tolist() for v in tilt_axes((0.0, 0.0, 1.0))]
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    """
    u = np.asarray(axis, dtype=float)
    e = np.eye(3)[int(np.argmin(np.abs(u)))]
    p1 = e - (e @ u) * u
    p1 = _snap(p1 / np.linalg.norm(p1))
    return p1, _snap(np.cross(u, p1))


def _tilted(element: Elementary, varied: dict[str, int]) -> list[Elementary]:
    """The joint's transform J, as R1 R2 J R2^T R1^T where its axis is tilted (module
    docstring); R^T about p by an angle is R about -p by it."""
    tilts = [(p, varied[name]) for p, name in zip(tilt_axes(element.axis), ("tilt1", "tilt2"),
                                                  strict=True) if name in varied]
    before = [Elementary("r", _axis(p), 0.0, v) for p, v in tilts]
    after = [Elementary("r", _axis(-p), 0.0, v) for p, v in reversed(tilts)]
    return before + [element] + after


def _axis(vector: np.ndarray) -> tuple[float, float, float]:
    return tuple(float(c) + 0.0 for c in vector)  # + 0.0: no -0.0 in an axis


def _parse(text: str | bytes, field: str):
    from lxml import etree
    from urdf_parser_py import urdf as urdf_module

    try:
        data = text.encode() if isinstance(text, str) else bytes(text)
    except UnicodeEncodeError as exc:  # a lone surrogate, from JSON
        raise InputError(field, f"is not text: {exc.reason} at character {exc.start}") from None
    if len(data) > MAX_BYTES:
        raise InputError(field, f"the URDF has {len(data):,} bytes; at most {MAX_BYTES:,}")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                             huge_tree=False, remove_comments=True)
    try:
        node = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        raise InputError(field, f"not XML: {exc}") from None
    if node.getroottree().docinfo.doctype:  # entities are not for a robot description
        raise InputError(field, "has a <!DOCTYPE>: a URDF needs none, and its entities are "
                                "not expanded here")
    if node.tag != "robot":
        raise InputError(field, f"the root element is <{node.tag}>, not <robot>")
    from urdf_parser_py import xml_reflection
    from urdf_parser_py.xml_reflection import core

    with _QUIET:  # it prints unknown tags (<gazebo>, ...) to stderr: ours are not read
        printing = core.on_error, xml_reflection.on_error
        core.on_error = xml_reflection.on_error = lambda message: None
        try:
            return urdf_module.URDF.from_xml(node, urdf_module.xmlr.Path("robot")), node
        except core.ParseError as exc:  # where, and why, in one line
            raise InputError(f"{field}: {_element_named(exc.path)}",
                             _one_line(exc.e)) from None
        except Exception as exc:  # urdf_parser_py raises bare exceptions too
            raise InputError(field, f"not a URDF this parser reads: {_one_line(exc)}") from None
        finally:
            core.on_error, xml_reflection.on_error = printing


def _element_named(path) -> str:
    """urdf_parser_py's path "/robot[@name='r']/joint[@name='j1']/limit[@lower]" as
    "joint j1 <limit lower>"."""
    parts = []
    for tag, suffix in re.findall(r"/([^/\[]+)((?:\[[^\]]*\])*)", str(path))[1:]:
        name = re.search(r"@name=['\"]([^'\"]*)", suffix)
        attribute = re.search(r"\[@(?!name=)([^\]=]+)\]", suffix)
        parts.append(f"{tag} {name.group(1)}" if name else
                     f"<{tag} {attribute.group(1)}>" if attribute else f"<{tag}>")
    return " ".join(parts) or "<robot>"


def _one_line(exc) -> str:
    """An exception's text on one line; float()'s complaint as "... is not a number"."""
    text = " ".join(str(exc).split())
    found = re.fullmatch(r"could not convert string to float: (.*)", text)
    return f"{found.group(1)} is not a number" if found else text


def _limits(joint, node) -> tuple[float, float] | None:
    """The joint's (lower, upper) from its <limit>; None where the file gives neither (the
    parser reads an absent bound as 0, so the XML itself is asked)."""
    if joint.type == "continuous":
        return -math.pi, math.pi
    limit = joint.limit
    given = [element for element in node.findall("joint") if element.get("name") == joint.name]
    element = given[0].find("limit") if given else None
    if limit is None or element is None or None in (element.get("lower"), element.get("upper")):
        return None
    return float(limit.lower), float(limit.upper)  # checked once overrides are in


def _snap(axis: np.ndarray) -> np.ndarray:
    """A unit axis within 1e-15 of a coordinate axis made exactly that axis (x, y, z), so
    that the Jacobians keep their structural zeros; any other direction as it is."""
    for unit in np.eye(3):
        for sign in (1.0, -1.0):
            if np.abs(axis - sign * unit).max() < 1e-15:
                return sign * unit
    return axis
