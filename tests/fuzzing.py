"""The hostile user, generated: problem files and command lines for the fuzz test.

`cases()` is a hypothesis strategy of (arguments, files, expected): problem files generated
from the schema (random robots, envelopes and allocations, with extreme magnitudes) or
mutated from the bundled ones (values swapped for extremes, wrong types, unknown keys, keys
removed), with command lines mangled around them; `fuzzing_urdf.urdf_cases()` one of
problems reading a mutated URDF (axes, loops, names, limits, magnitudes), each saying what
the answer must be (the files it must answer as, or a refusal) where the mutation decides
it. `run(case)` runs one through the command line in-process and says what went wrong, if
anything: every case must end with an exit code of the table (0, 1, or 2 with one line on
stderr), never an internal error, a traceback, a Python warning, a `nan` in an answer, a
hang (`LIMIT` seconds), or another answer than the one it must give. Used by
tests/test_fuzz.py (a bounded run in CI) and scripts/fuzz.py (the large run by hand).
"""

import copy
import json
import math
import re
import signal
import tempfile
import time
import tomllib
import warnings
from pathlib import Path

import tomli_w
from hypothesis import strategies as st

from toldesign.model.bundled import bundled_problems

LIMIT = 30.0  # seconds per case; a case still running then is a hang
MAX_JOINTS = 5
MAX_SAMPLES = 300

NUMBERS = [0, -1, 1, 2, 1e-300, 1e-200, 1e-15, 1e-9, 1e9, 1e200, 1e308, -1e-9, 3, 7, 50,
           10**9, 2**63, math.nan, math.inf, -math.inf]
STRINGS = ["", "abc", "1 Mm", "1 mm", '20"', "3'", "20 arcsec", "1e400 mm", "nan mm",
           "-1 mm", "0.5 deg", "1 parsec", "9**9**9 mm", "1 mm/m", "1 percent", "\ufeff1 mm",
           "rz(q1)", "q1", "1 rad", "0 m", "inf rad", "1e-320 m", "5 mrad", "180 deg"]
# mostly valid, sometimes not: the interesting cases are the valid extremes
UNITS_LENGTH = ["mm", "um", "m", "inch", "nm", "mm", "um", "m", "", "", "Mm", "parsec", "deg"]
UNITS_ANGLE = ["mrad", "urad", "deg", "arcsec", '"', "'", "rad", "mrad", "", "", "mm", "Mrad"]
AXES = ["x", "y", "z"]
SEMANTICS = ["worst-case", "paper", "abs-bound", "statistical", "exact", ""]
MODELS = ["reciprocal", "reciprocal-square", "exponential", "power", "michael-siddall", "cubic"]


class Hang(BaseException):
    """Raised by the alarm: not an Exception, so the CLI's own handlers let it through."""


def _bundled_tables() -> dict[str, dict]:
    from toldesign.model.loader import read_problem_file

    return {name: read_problem_file(path) for name, path in bundled_problems().items()}


BUNDLED = _bundled_tables()


def _capped(table: dict) -> dict:
    """The generator's caps: at most MAX_SAMPLES sampled configurations."""
    workspace = table.get("workspace")
    if isinstance(workspace, dict):
        samples = workspace.get("samples")
        if isinstance(samples, int) and not isinstance(samples, bool) and \
                MAX_SAMPLES < samples <= 100_000_000:
            workspace["samples"] = MAX_SAMPLES
        if "samples" not in workspace and "configurations" not in workspace:
            workspace["samples"] = 100
    return table


def _paths(value, prefix=()):
    """Every (path, value) inside nested dicts and lists."""
    yield prefix, value
    if isinstance(value, dict):
        for key, inner in value.items():
            yield from _paths(inner, (*prefix, key))
    elif isinstance(value, list):
        for index, inner in enumerate(value):
            yield from _paths(inner, (*prefix, index))


def _set(table, path, value):
    for key in path[:-1]:
        table = table[key]
    table[path[-1]] = value


def _delete(table, path):
    for key in path[:-1]:
        table = table[key]
    if isinstance(table, dict):
        table.pop(path[-1], None)
    elif isinstance(table, list) and len(table) > 1:
        table.pop(path[-1])


replacement = st.one_of(st.sampled_from(NUMBERS), st.sampled_from(STRINGS),
                        st.sampled_from([True, [], {}, [1, 2], {"x": 1}, None]),
                        st.floats(allow_nan=True, allow_infinity=True),
                        st.integers(-10**12, 10**12))


@st.composite
def mutated(draw):
    """A bundled problem's tables with one to three mutations."""
    name = draw(st.sampled_from(sorted(BUNDLED)))
    table = copy.deepcopy(BUNDLED[name])
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p, _ in _paths(table) if p]
        path = draw(st.sampled_from(paths))
        action = draw(st.sampled_from(["replace", "replace", "delete", "unknown", "scale"]))
        try:
            if action == "replace":
                value = copy.deepcopy(draw(replacement))  # sampled objects are shared
                _set(table, path, None if value is None else value)
                if value is None:
                    _delete(table, path)
            elif action == "delete":
                _delete(table, path)
            elif action == "unknown":
                parent = table
                for key in path[:-1]:
                    parent = parent[key]
                if isinstance(parent, dict):
                    parent[draw(st.sampled_from(["colour", "Samples", "extend", "radious"]))] = 1
            else:  # scale a number by an extreme factor, keeping its unit
                _, old = next((p, v) for p, v in _paths(table) if p == path)
                factor = draw(st.sampled_from([1e-200, 1e-12, 1e12, 1e200, -1]))
                if isinstance(old, int | float) and not isinstance(old, bool):
                    _set(table, path, old * factor)
                elif isinstance(old, str) and re.match(r"^\s*[-+]?[\d.]+", old):
                    number, rest = re.match(r"^\s*([-+]?[\d.eE+-]+)(.*)$", old).groups()
                    try:
                        _set(table, path, f"{float(number) * factor:g}{rest}")
                    except ValueError:
                        pass
        except (KeyError, IndexError, TypeError):
            continue
    return _capped(table)


def _quantity(draw, units) -> object:
    magnitude = draw(st.sampled_from([1e-200, 1e-12, 1e-6, 1e-4, 1e-3, 1e-3, 0.01, 0.01, 0.1,
                                      1.0, 10.0, 1e6, 1e200, 0.0, -1e-3]))
    unit = draw(st.sampled_from(units))
    if draw(st.booleans()):
        return magnitude
    return f"{magnitude:g} {unit}".strip()


@st.composite
def generated(draw):
    """A problem from the schema: an ETS robot of 1..MAX_JOINTS joints with random axes and
    constants, limits (sometimes reversed), envelopes, and an allocation."""
    count = draw(st.integers(1, MAX_JOINTS))
    joints, chain = [], []
    for j in range(count):
        kind = draw(st.sampled_from(["revolute", "revolute", "prismatic"]))
        name = f"q{j + 1}"
        axis = draw(st.sampled_from(AXES))
        chain.append(f"{'r' if kind == 'revolute' else 't'}{axis}({name})")
        if draw(st.booleans()):
            length = draw(st.sampled_from(["0.3 m", "100 mm", "1e-9 m", "1e9 m", "0 m", "2"]))
            chain.append(f"t{draw(st.sampled_from(AXES))}({length})")
        lo, hi = (("-90 deg", "90 deg") if kind == "revolute" else ("0 m", "0.5 m"))
        if draw(st.integers(0, 49)) == 0:
            lo, hi = hi, lo
        joints.append({"name": name, "type": kind, "limits": [lo, hi]})
    envelopes = []
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["prism", "sphere", "cone", "pyramid", "triangle"]))
        if kind == "prism":
            envelopes.append({"type": kind, "frame": draw(st.sampled_from(["tool", "base"])),
                              "half_widths": [_quantity(draw, UNITS_LENGTH) for _ in range(3)]})
        elif kind == "sphere":
            envelopes.append({"type": kind, "radius": _quantity(draw, UNITS_LENGTH)})
        elif kind == "pyramid":
            envelopes.append({"type": kind, "axis": draw(st.sampled_from(AXES)),
                              "angles": [_quantity(draw, UNITS_ANGLE) for _ in range(2)]})
        else:
            envelopes.append({"type": kind, "axis": draw(st.sampled_from(AXES)),
                              "angle": _quantity(draw, UNITS_ANGLE)})
    allocation = {"semantics": draw(st.sampled_from(SEMANTICS[:4])),
                  "objective": draw(st.sampled_from(["ray", "min-cost", "max-volume"]))}
    names = [j["name"] for j in joints]
    if allocation["objective"] == "min-cost":
        allocation["costs"] = {n: {"model": draw(st.sampled_from(MODELS)),
                                   "a": draw(st.sampled_from([0.0, 1.0, 100.0, -1.0])),
                                   "b": draw(st.sampled_from([1e-6, 1e-3, 1.0, 1e3, 0.5])),
                                   "c": draw(st.sampled_from([0.0, 0.5, 1e-9, 1e3, 1e6]))}
                               for n in names}
    if allocation["objective"] == "max-volume":
        allocation["weights"] = {n: draw(st.sampled_from([1.0, 1e-4, 1e4, 3000.0]))
                                 for n in names}
    if allocation["objective"] != "ray" and draw(st.booleans()):
        allocation["bounds"] = {names[0]: {"max": "1 rad" if joints[0]["type"] == "revolute"
                                           else "1 m"}}
    table = {"robot": {"name": "fuzzed", "ets": " ".join(chain), "joints": joints},
             "workspace": {"samples": draw(st.sampled_from([1, 2, 10, 50, 200])),
                           "method": draw(st.sampled_from(["random", "sobol", "grid"])),
                           "seed": draw(st.integers(0, 5))},
             "envelopes": envelopes, "allocation": allocation}
    return _capped(table)


def _names(table) -> list[str]:
    """The problem's group names (or joint names), as far as its mangled tables tell."""
    def part(value, key):
        return value.get(key) if isinstance(value, dict) else None

    groups = part(part(table, "allocation"), "groups")
    if isinstance(groups, dict) and groups:
        return [str(g) for g in groups]
    joints = part(part(table, "robot"), "joints")
    names = [str(j.get("name")) for j in joints or [] if isinstance(j, dict)] \
        if isinstance(joints, list) else []
    return names or ["q1"]


def _tolerances(draw, table) -> list[str]:
    names = _names(table)
    out = []
    for name in draw(st.lists(st.sampled_from([*names, "q9", ""]), max_size=4)):
        unit = draw(st.sampled_from(UNITS_ANGLE + UNITS_LENGTH))
        value = draw(st.sampled_from(["0.1", "1e-3", "0", "-1", "1e-16", "nan", "1e300", "x"]))
        out += ["-t", draw(st.sampled_from([f"{name}={value}{unit}", f"{name}{value}",
                                            f"{name}={value} {unit}"]))]
    return out


@st.composite
def cases(draw):
    """(arguments, {file name: text}, None): one command on one problem file (the URDF
    cases, `fuzzing_urdf.urdf_cases`, are drawn apart: they say what they expect)."""
    table = draw(st.one_of(mutated(), generated()))
    command = draw(st.sampled_from(["show", "analyze", "solve", "validate", "domain",
                                    "check"]))
    args = [command, "problem.toml"]
    if command in ("analyze", "validate"):
        args += _tolerances(draw, table)
    if command in ("analyze", "solve", "domain") and draw(st.booleans()):
        args += ["--semantics", draw(st.sampled_from(SEMANTICS))]
    if command in ("analyze", "solve", "validate") and draw(st.integers(0, 3)) == 0:
        args += ["--samples", draw(st.sampled_from(["0", "3", "17", "-5", "x", "1e3", "250"]))]
    if command == "solve" and draw(st.integers(0, 4)) == 0:
        args += ["--certify"]
    if command == "domain":
        groups = _names(table)
        args += ["--x", draw(st.sampled_from([*groups, "nope"])),
                 "--y", draw(st.sampled_from([*groups, "nope"]))]
    if draw(st.booleans()):
        args.append("--json")
    if command == "check":
        args = ["check", "problem.toml"]
    return args, {"problem.toml": _toml(table)}, None


def _toml(table: dict) -> str:
    """TOML text of a table (None values left out: TOML has none)."""
    def clean(v):
        if isinstance(v, dict):
            return {str(k): clean(x) for k, x in v.items() if x is not None}
        if isinstance(v, list):
            return [clean(x) for x in v if x is not None]
        return v

    return tomli_w.dumps(clean(table))


def _without_inputs(out: str, files: dict[str, str]) -> str:
    """The output less the strings the problem file gave (a title "nan mm" is no answer)."""
    try:
        tables = [tomllib.loads(text) for name, text in files.items() if name.endswith(".toml")]
    except tomllib.TOMLDecodeError:
        return out
    given = sorted({v for t in tables for _, v in _paths(t) if isinstance(v, str) and v},
                   key=len, reverse=True)
    for text in given:
        out = out.replace(text, "").replace(json.dumps(text)[1:-1], "")
    return out


NAN = re.compile(r"(?<![A-Za-z_])nan(?![A-Za-z_])", re.IGNORECASE)


def run(cli, case) -> tuple[str | None, int | None]:
    """(what went wrong with this case, or None; its exit code). Runs in a temporary folder,
    with a time limit, every Python warning recorded. A case with reference files must give
    their answer: the same exit code and, where they are answered, the same JSON (numbers
    to 1e-9 relative: a direction normalised from another length rounds differently); one
    with a reference exit code, that code."""
    args, files, reference = case
    finding, code, out = _run(cli, args, files)
    if finding is None and isinstance(reference, int):
        if code != reference:
            finding = f"exit {code} where the input must be refused (exit {reference})"
    elif finding is None and reference is not None:
        expected, expected_code, expected_out = _run(cli, args, reference)
        if expected is None and expected_code != code:
            finding = f"exit {code} where the unmutated files give {expected_code}"
        elif expected is None and code in (0, 1) and not _same(json.loads(out),
                                                               json.loads(expected_out)):
            finding = "a different answer from the unmutated files'"
    return finding, code


TIES = ("active", "configuration", "row", "component")  # where: a tie may fall either way


def _same(a, b) -> bool:
    """JSON values equal, numbers to 1e-9 relative (1e-300 absolute); which configuration
    or row is worst is not compared (two that tie to rounding may swap)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a
                                            if not any(tie in k for tie in TIES))
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float | int) and isinstance(b, float | int) and not isinstance(a, bool):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-300)
    return a == b


def _run(cli, args, files):
    from click.testing import CliRunner

    with tempfile.TemporaryDirectory() as folder:
        for name, text in files.items():
            (Path(folder) / name).write_text(text)
        args = [str(Path(folder) / a) if a in files else a for a in args]

        def alarm(signum, frame):
            raise Hang

        previous = signal.signal(signal.SIGALRM, alarm)
        signal.setitimer(signal.ITIMER_REAL, LIMIT)
        start = time.perf_counter()
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                result = CliRunner().invoke(cli, args, catch_exceptions=True)
        except Hang:
            return f"hang: over {LIMIT:g} s", None, ""
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
        seconds = time.perf_counter() - start
    code, out = result.exit_code, result.stdout
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        escaped = result.exception
        return f"exception escaped: {type(escaped).__name__}: {escaped}", code, out
    if caught:
        return f"warning: {caught[0].category.__name__}: {caught[0].message}", code, out
    err = result.stderr
    if "Traceback" in out + err:
        return "traceback printed", code, out
    errors = [line for line in err.splitlines() if not line.startswith("toldesign: note: ")]
    if result.exit_code == 2:
        if len(errors) != 1 or not errors[0].startswith("toldesign: error: "):
            return f"exit 2 without one error line: {err!r}", code, out
    elif result.exit_code in (0, 1):
        if errors:
            return f"exit {result.exit_code} with stderr: {err!r}", code, out
        if NAN.search(_without_inputs(out, files)):
            return "nan in the answer", code, out
    else:
        return f"exit {result.exit_code}: {err.strip()[:300]}", code, out
    if seconds > LIMIT:
        return f"slow: {seconds:.1f} s", code, out
    return None, code, out
