"""The hostile user's URDFs (issue 20): generated arms, mutated, for the fuzz run.

`urdf_cases()` draws a serial arm of 1..4 joints (revolute, continuous, prismatic; origins
and axes from small sets, a fixed flange) written as a URDF beside a problem file that reads
it, then applies one or two mutations of five kinds:

- axes: zero, not finite, overflowing ("1e160 0 0"), subnormal, too short, not numbers;
- loops: a child that is an ancestor or its own parent, a second parent, a loop off the chain;
- names: a joint's or a link's name given twice, a link no <link> declares, a second root;
- limits: not numbers, reversed, missing, infinite, absurd, bare degrees, underflowing;
- magnitudes: an origin times 1e-300 .. 1e300, an rpy times 1e10.

Some mutations must not change the answer: an axis times a positive factor, or one whose
norm overflows or underflows (the same direction), the <joint> and <link> elements in another
order, a branch added off the base. A case made only of those carries the files it must
answer as (the arm before them, an axis made a unit one); one with a mutation that must be
refused (a graph that is no tree, an axis that is no direction, an origin beyond 1e6 m)
carries 2. `fuzzing.run` holds each case to it: a silently wrong answer is a finding, as a
traceback is.
"""

import copy
import math
from xml.sax.saxutils import quoteattr

import tomli_w
from hypothesis import strategies as st

AXES = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.6, 0.8), (1.0, 1.0, 0.0),
        (-1.0, 0.0, 0.0)]
NO_AXES = ["0 0 0", "nan 0 0", "inf 0 0", "1 0", "1e400 0 0", "0 1e-320 0", "a b c", "",
           "1 0 0 0"]  # no direction: refused
LONG_AXES = {"1e160 0 0": "1 0 0", "1e-300 0 0": "1 0 0", "-1e308 1e308 0": "-1 1 0"}
SCALES = [1e-300, 1e-12, 3.0, 1e12, 1e160, 1e300]  # times a unit axis: still normal doubles
LIMITS = [("abc", "1"), ("1", "-1"), (None, "1"), ("-inf", "inf"), ("nan", "1"),
          ("-1e300", "1e300"), ("-170", "170"), ("1e-400", "1"), ("-6.28318530718",
                                                                  "6.28318530718"), ("", "")]
FACTORS = [1e-300, 1e-12, 1e-3, 1e3, 1e6, 1e12, 1e300]
MUTATIONS = ("axis", "axis-scaled", "loop-ancestor", "loop-self", "second-parent",
             "loop-off-chain", "duplicate-joint", "duplicate-link", "missing-link",
             "second-root", "limit", "no-limit", "magnitude", "rpy", "shuffle", "branch")
SAME, REFUSED, ANY = "same", "refused", "any"  # what a mutation leaves the answer


def _arm(draw) -> dict:
    count = draw(st.integers(1, 4))
    links = ["base"] + [f"l{i}" for i in range(1, count + 1)] + ["tip"]
    joints = []
    for i in range(count):
        kind = draw(st.sampled_from(["revolute", "revolute", "continuous", "prismatic"]))
        joints.append({
            "name": f"j{i + 1}", "type": kind, "parent": links[i], "child": links[i + 1],
            "xyz": [draw(st.sampled_from([0.0, 0.1, 0.3, -0.2])) for _ in range(3)],
            "rpy": [draw(st.sampled_from([0.0, 0.0, math.pi / 2, -0.3])) for _ in range(3)],
            "axis": " ".join(repr(c) for c in draw(st.sampled_from(AXES))),
            "limit": None if kind == "continuous" else
            ("-2", "2") if kind == "revolute" else ("0", "0.5")})
    joints.append({"name": "flange", "type": "fixed", "parent": links[count], "child": "tip",
                   "xyz": [0.1, 0.0, 0.05], "rpy": [0.0, 0.0, 0.0], "axis": None,
                   "limit": None})
    return {"links": links, "joints": joints}


def urdf_text(arm: dict) -> str:
    """The arm as URDF XML, its names and numbers quoted as attributes."""
    parts = [f"<link name={quoteattr(name)}/>" for name in arm["links"]]
    for j in arm["joints"]:
        body = (f"<parent link={quoteattr(j['parent'])}/><child link={quoteattr(j['child'])}/>"
                f"<origin xyz={quoteattr(' '.join(map(repr, j['xyz'])))} "
                f"rpy={quoteattr(' '.join(map(repr, j['rpy'])))}/>")
        if j["axis"] is not None:
            body += f"<axis xyz={quoteattr(j['axis'])}/>"
        if j["limit"] is not None:
            lower, upper = j["limit"]
            bounds = "".join(f" {key}={quoteattr(value)}" for key, value
                             in (("lower", lower), ("upper", upper)) if value is not None)
            body += f'<limit{bounds} effort="1" velocity="1"/>'
        parts.append(f"<joint name={quoteattr(j['name'])} type={quoteattr(j['type'])}>"
                     f"{body}</joint>")
    return '<?xml version="1.0"?>\n<robot name="fuzzed">' + "\n".join(parts) + "</robot>\n"


def _mutate(draw, arm: dict, reference: dict, kind: str) -> str:
    """Apply mutation `kind` to `arm` in place (and to `reference`, the arm it must answer
    as, what keeps it so): SAME, REFUSED (no tree, no direction, no robot's size) or ANY.
    Two mutations of a case are of different kinds, and change different attributes: a
    later one never undoes what an earlier one decided."""
    chain = [j for j in arm["joints"] if j["type"] != "fixed"]
    joint = draw(st.sampled_from(chain))
    if kind == "axis":
        axis = draw(st.sampled_from(NO_AXES + list(LONG_AXES)))
        joint["axis"] = axis
        if axis not in LONG_AXES:
            return REFUSED
        _named(reference, joint["name"])["axis"] = LONG_AXES[axis]  # the same direction
    elif kind == "axis-scaled":
        factor = draw(st.sampled_from(SCALES))
        joint["axis"] = " ".join(repr(float(c) * factor) for c in joint["axis"].split())
    elif kind == "loop-ancestor":  # a second parent for the ancestor, or a loop
        joint["child"] = draw(st.sampled_from(_ancestors(arm, joint)))
        return REFUSED
    elif kind == "loop-self":
        joint["child"] = joint["parent"]
        return REFUSED
    elif kind == "second-parent":  # for a link that has one
        arm["joints"].append({**copy.deepcopy(arm["joints"][-1]), "name": "extra",
                              "parent": "base",
                              "child": draw(st.sampled_from([j["child"] for j in chain]))})
        return REFUSED
    elif kind == "loop-off-chain":
        arm["links"] += ["x", "y"]
        arm["joints"] += [{**copy.deepcopy(arm["joints"][-1]), "name": n, "parent": a,
                           "child": b} for n, a, b in (("xy", "x", "y"), ("yx", "y", "x"))]
        return REFUSED
    elif kind == "duplicate-joint":
        joint["name"] = draw(st.sampled_from([j["name"] for j in arm["joints"]
                                              if j is not joint]))
        return REFUSED
    elif kind == "duplicate-link":
        arm["links"].append(draw(st.sampled_from(arm["links"])))
        return REFUSED
    elif kind == "missing-link":
        joint[draw(st.sampled_from(["parent", "child"]))] = "nowhere"
        return REFUSED
    elif kind == "second-root":
        arm["links"].append("world")
        return REFUSED
    elif kind in ("limit", "no-limit"):
        joint["limit"] = draw(st.sampled_from(LIMITS)) if kind == "limit" else None
        return ANY
    elif kind == "magnitude":
        factor = draw(st.sampled_from(FACTORS))
        joint["xyz"] = [v * factor for v in joint["xyz"]]
        return REFUSED if max(map(abs, joint["xyz"])) > 1e6 else ANY
    elif kind == "rpy":
        joint["rpy"] = [v * 1e10 for v in joint["rpy"]]
        return ANY
    elif kind == "shuffle":
        arm["joints"] = draw(st.permutations(arm["joints"]))
        arm["links"] = draw(st.permutations(arm["links"]))
    elif kind == "branch":
        side = f"side{len(arm['links'])}"  # a new name each time
        arm["links"].append(side)
        arm["joints"].append({**copy.deepcopy(arm["joints"][-1]), "name": f"{side}_joint",
                              "parent": "base", "child": side})
    return SAME


def _ancestors(arm: dict, joint: dict) -> list[str]:
    """The links above `joint`'s child: its parent, the parent's parent, ... (at most as
    many as there are joints, should a mutation before have made a loop)."""
    parents = {j["child"]: j["parent"] for j in arm["joints"]}
    found = [joint["parent"]]
    while found[-1] in parents and len(found) <= len(arm["joints"]):
        found.append(parents[found[-1]])
    return found


def _named(arm: dict, name: str) -> dict:
    return next(j for j in arm["joints"] if j["name"] == name)


def _problem(draw, arm: dict) -> str:
    table = {"robot": {"urdf": "arm.urdf", "base_link": "base", "tip_link": "tip"},
             "workspace": {"samples": draw(st.sampled_from([10, 30, 60])),
                           "seed": draw(st.integers(0, 3))},
             "envelopes": draw(st.sampled_from([
                 [{"type": "sphere", "radius": "1 mm"}],
                 [{"type": "prism", "frame": "base", "half_widths": ["0.5 mm"] * 3},
                  {"type": "cone", "axis": "z", "angle": "5 mrad"}],
                 [{"type": "sphere", "radius": 0.1}]]))}
    names = [j["name"] for j in arm["joints"] if j["type"] != "fixed"]
    if draw(st.integers(0, 3)) == 0:  # limits from the problem file, in a unit or bare
        table["robot"]["joints"] = [{"name": draw(st.sampled_from(names)),
                                     "limits": draw(st.sampled_from([["-90 deg", "90 deg"],
                                                                     [-170, 170], [0, 0.2]]))}]
    return tomli_w.dumps(table)


@st.composite
def urdf_cases(draw):
    """(arguments, {file name: text}, expected): one command on a problem file reading a
    mutated URDF arm; expected is the files whose answer it must give (mutations that keep
    the answer), 2 (one that must be refused), or None (anything but a failure)."""
    arm = _arm(draw)
    problem = _problem(draw, arm)
    reference = copy.deepcopy(arm)
    kinds = draw(st.lists(st.sampled_from(MUTATIONS), min_size=1, max_size=2, unique=True)
                 .filter(lambda k: not {"axis", "axis-scaled"} <= set(k)))  # one per attribute
    outcomes = {_mutate(draw, arm, reference, kind) for kind in kinds}
    command = draw(st.sampled_from(["solve", "solve", "show", "analyze"]))
    args = [command, "problem.toml", "--json"]
    if command == "analyze":
        args += ["-t", f"{draw(st.sampled_from(['j1', 'j2']))}=1mrad"]
    files = {"problem.toml": problem, "arm.urdf": urdf_text(arm)}
    expected = (2 if REFUSED in outcomes else None if ANY in outcomes else
                {"problem.toml": problem, "arm.urdf": urdf_text(reference)})
    return args, files, expected
