"""The package's layers: imports run only downward, and heavy libraries stay where they are used.

Layers, lowest first: the root (units, errors), kinematics, model, analysis, synthesis, app.
A module may import its own layer and those below. The package facade (toldesign/__init__.py)
and the `Problem` methods (model/problem.py, imports inside functions) are the one exemption:
they import what they call when they are called. cvxpy lives in synthesis alone, matplotlib
in app alone, pydantic in the model's schemas (the edges where problem and study files come
in) and the app.
"""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "toldesign"
LAYERS = ("root", "kinematics", "model", "analysis", "synthesis", "app")
ONLY_IN = {"cvxpy": ("synthesis",), "matplotlib": ("app",),
           "pydantic": ("model/schema.py", "model/loader.py", "model/responses.py",
                        "model/study.py", "app")}


def layer(module: str) -> str:
    """"kinematics" for toldesign.kinematics.robot, "root" for toldesign.units."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else "root"


def imports(path: Path, package: list[str] | None = None):
    """(imported module, line, inside a `Problem` method) for every import in the file;
    `package` the file's package (default: from its place under toldesign/)."""
    tree = ast.parse(path.read_text())
    if package is None:
        relative = path.relative_to(PACKAGE.parent).with_suffix("")
        package = list(relative.parts[:-1] if path.name != "__init__.py" else relative.parts)
    lazy = {id(n) for c in ast.walk(tree) if isinstance(c, ast.ClassDef) and c.name == "Problem"
            for f in c.body if isinstance(f, ast.FunctionDef) for n in ast.walk(f)}
    for node in ast.walk(tree):
        inside = id(node) in lazy
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno, inside
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            # `from pkg import name` may import a module `pkg.name`: name both
            for name in [target] + [f"{target}.{a.name}" for a in node.names]:
                yield name, node.lineno, inside


def upward(path: Path, package: list[str] | None = None) -> list[str]:
    """Every import in the file that runs up a layer (the `Problem` methods of
    model/problem.py, which import what they call when called, exempt)."""
    package = package or list(path.relative_to(PACKAGE.parent).parts[:-1])
    here = package[1] if len(package) > 1 else "root"
    exempt = package == ["toldesign", "model"] and path.name == "problem.py"
    found = []
    for name, line, lazy in imports(path, package):
        if not name.startswith("toldesign.") or (exempt and lazy):
            continue
        there = layer(name)
        if LAYERS.index(there) > LAYERS.index(here):
            found.append(f"{path.name}:{line} imports {name} ({there}) from layer {here}")
    return found


MODULES = sorted(p for p in PACKAGE.rglob("*.py"))


def test_the_layers_are_the_folders():
    folders = {p.name for p in PACKAGE.iterdir() if p.is_dir() and p.name != "__pycache__"}
    assert folders == set(LAYERS[1:])
    root = {p.name for p in PACKAGE.glob("*.py")}
    assert root == {"__init__.py", "__main__.py", "units.py", "errors.py"}


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_run_downward(path):
    if path.relative_to(PACKAGE).as_posix() in ("__init__.py", "__main__.py"):
        return  # the facade and the entry point
    assert upward(path) == []


@pytest.mark.parametrize("text, found", [
    ("from ..synthesis import domain\n", ["toldesign.synthesis"]),
    ("from toldesign import synthesis\n", ["toldesign.synthesis"]),
    ("import toldesign.app.cli\n", ["toldesign.app.cli"]),
    ("def f():\n    from ..analysis.direct import jacobians\n", ["toldesign.analysis.direct"]),
    ("class Problem:\n    def solve(self):\n        from ..synthesis import inverse\n", []),
    ("from ..kinematics.robot import Robot\nfrom ..units import to_si\n", []),
])
def test_the_checker_catches_what_runs_up(tmp_path, text, found):
    """The same check on made-up model-layer modules: relative, absolute and lazy imports
    that run up are caught; a `Problem` method's lazy import (only in model/problem.py) and
    downward imports are not."""
    name = "problem.py" if "class Problem" in text else "fake.py"
    module = tmp_path / name
    module.write_text(text)
    if name == "problem.py":
        assert upward(module, ["toldesign", "model"]) == []  # exempt there only
        assert upward(module, ["toldesign", "kinematics"]) != []
        return
    result = upward(module, ["toldesign", "model"])
    assert [r.split(" imports ")[1].split(" ")[0] for r in result][:len(found)] == found


@pytest.mark.parametrize("library", ONLY_IN)
@pytest.mark.slow
def test_heavy_libraries_stay_in_their_layer(library):
    allowed = ONLY_IN[library]
    for path in MODULES:
        where = path.relative_to(PACKAGE).as_posix()
        for name, line, _ in imports(path):
            if name.split(".")[0] == library:
                assert any(where == a or where.startswith(a + "/") for a in allowed), (
                    f"{where}:{line} imports {library}, allowed only in {', '.join(allowed)}")


LOADS_WITHOUT_CVXPY = """
import sys
from click.testing import CliRunner
import toldesign
toldesign.load_problem("benhabib1987")
assert "cvxpy" not in sys.modules, "load_problem imported cvxpy"
from toldesign.app.cli import cli
for args in (["list"], ["show", "benhabib1987"], ["show", "puma560-cost", "--json"],
             ["analyze", "benhabib1987", "-t", "q1=1mm", "--semantics", "statistical"],
             ["analyze", "benhabib1987", "-t", "q1=1mm", "--samples", "250000"],
             ["validate", "planar2r", "-t", "q1=1mrad"],
             ["solve", "benhabib1987"]):  # a ray: its closed form, no program unless asked
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, (args, result.output)
    assert "cvxpy" not in sys.modules, f"{args} imported cvxpy"
    assert "matplotlib" not in sys.modules, f"{args} imported matplotlib"
print("ok")
"""


def test_loading_showing_and_analysing_do_not_import_cvxpy():
    run = subprocess.run([sys.executable, "-c", LOADS_WITHOUT_CVXPY], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "ok"


@pytest.mark.slow
@pytest.mark.parametrize("call", ["load_problem('planar2r').solve(cross_check=True)",
                                  "load_problem('puma560-cost').with_samples(50).solve()"])
def test_solving_does_import_cvxpy(call):
    """The check above is not vacuous: the programs' layer does bring cvxpy in, for a ray's
    cross-check and for an optimum."""
    run = subprocess.run([sys.executable, "-c", "import sys, toldesign\n"
                          f"toldesign.{call}\n"
                          "print('cvxpy' in sys.modules)"],
                         capture_output=True, text=True, timeout=300)
    assert run.stdout.strip() == "True", run.stderr


LISTS_LIGHTLY = """
import sys
from click.testing import CliRunner
from toldesign.app.cli import cli
for args in (["list"], ["list", "--json"], ["--help"], ["solve", "--help"]):
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, (args, result.output)
heavy = {"numpy", "casadi", "pydantic", "pint", "scipy", "cvxpy"} & set(sys.modules)
assert not heavy, f"imported {sorted(heavy)}"
print("ok")
"""


def test_listing_and_help_import_no_numerics():
    """`toldesign list` (0.24 s) and --help read the bundled problems' tables and the
    command tree only: no numpy, CasADi, pydantic, pint, scipy or cvxpy."""
    run = subprocess.run([sys.executable, "-c", LISTS_LIGHTLY], capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "ok"
