"""The wheel installs anywhere: built from the sdist, checked, installed alone in a fresh venv.

`python -m build` makes the sdist and, from it, the wheel (so the sdist must carry what the
wheel needs); `twine check` passes both; the wheel holds the bundled problems, the robots and
data they name, and the studies. Installed (not editable) with its `service` extra into a
fresh virtual environment, dependencies from the package index, it is run from a folder
outside the checkout: `toldesign reproduce benhabib1987` prints what the checkout prints (the
reference: the same command in this process, on the checkout's files), the URDF and CSV
problems load, a missing extra names the wheel's install line, and `toldesign serve` answers
`/healthz` with the version `--version` prints. Slow: the build and the install download and
install every dependency (about 2 to 5 minutes).
"""

import os
import shutil
import subprocess
import sys
import time
import tomllib
import zipfile
from pathlib import Path

import pytest
from click.testing import CliRunner
from helpers import free_port, stop_server

ROOT = Path(__file__).resolve().parent.parent
VERSION = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]

pytestmark = pytest.mark.slow


def isolated() -> dict:
    """This process's environment without PYTHONPATH: a checkout on it (as the tests run from
    one) would be imported by the venv's python before the installed wheel."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


def run(command, cwd, timeout=900, check=True, env=None):
    result = subprocess.run([str(c) for c in command], cwd=cwd, capture_output=True, text=True,
                            timeout=timeout, env={**isolated(), **(env or {})})
    if check and result.returncode != 0:
        raise AssertionError(f"{command}: exit {result.returncode}\n{result.stdout}\n"
                             f"{result.stderr}")
    return result


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(sdist, wheel) built from a copy of the checkout's tracked files (no venv, no cache,
    no site/ of a local build), as a fresh clone would have them."""
    folder = tmp_path_factory.mktemp("build")
    source = folder / "source"
    tracked = run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                  ROOT).stdout.split("\0")
    for name in filter(None, tracked):
        if (ROOT / name).is_file():
            (source / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, source / name)
    run([sys.executable, "-m", "build", "--outdir", folder / "dist", source], folder)
    sdist, = (folder / "dist").glob("*.tar.gz")
    wheel, = (folder / "dist").glob("*.whl")
    return sdist, wheel


@pytest.fixture(scope="module")
def venv(built, tmp_path_factory):
    """A fresh venv with only the wheel and its service extra, and a folder to run in.
    `--no-compile`: the dependencies' bytecode is written when first imported, not all of it
    at install (measured 54 s -> 34 s for the install)."""
    folder = tmp_path_factory.mktemp("installed")
    run([sys.executable, "-m", "venv", folder / "venv"], folder)
    bin_ = folder / "venv" / "bin"
    run([bin_ / "python", "-m", "pip", "install", "--quiet", "--no-compile",
         f"{built[1]}[service]"], folder)
    elsewhere = folder / "elsewhere"
    elsewhere.mkdir()
    return bin_, elsewhere


def test_twine_check_passes_and_the_wheel_carries_problems_robots_studies(built):
    sdist, wheel = built
    checked = run([sys.executable, "-m", "twine", "check", "--strict", sdist, wheel], ROOT)
    assert checked.stdout.count("PASSED") == 2
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = {f"toldesign/_problems/{p.relative_to(ROOT / 'problems')}"
               for p in (ROOT / "problems").rglob("*") if p.is_file()}
    shipped |= {f"toldesign/_studies/{p.name}" for p in (ROOT / "studies").glob("*.toml")}
    assert "toldesign/_problems/robots/ur5_robot.urdf" in shipped  # what is meant by robots
    assert "toldesign/_problems/data/ur5e-pick-place.csv" in shipped
    assert shipped <= names, sorted(shipped - names)


def test_the_installed_wheel_reproduces_the_paper_from_another_folder(venv):
    bin_, elsewhere = venv
    assert not (elsewhere / "problems").exists()
    from toldesign.app.cli import cli

    ours = CliRunner().invoke(cli, ["reproduce", "benhabib1987"], catch_exceptions=False)
    theirs = run([bin_ / "toldesign", "reproduce", "benhabib1987"], elsewhere)
    assert theirs.stdout == ours.stdout
    assert "Table I" in theirs.stdout and "1.317" in theirs.stdout  # the paper overrun
    version = run([bin_ / "toldesign", "--version"], elsewhere).stdout
    assert version.strip() == f"toldesign, version {VERSION}"
    # the package is the wheel's, not this checkout's
    where = run([bin_ / "python", "-c", "import toldesign; print(toldesign.__file__)"],
                elsewhere).stdout
    assert "site-packages" in where and str(ROOT) not in where


def test_the_installed_wheel_finds_its_robots_data_and_studies(venv):
    bin_, elsewhere = venv
    listed = run([bin_ / "toldesign", "list", "--json"], elsewhere).stdout
    assert all(f'"{p.stem}"' in listed for p in (ROOT / "problems").glob("*.toml"))
    urdf = run([bin_ / "toldesign", "solve", "ur5-urdf"], elsewhere).stdout
    assert "UR5 from its ROS URDF" in urdf
    study = run([bin_ / "python", "-c", "from toldesign.model.bundled import resolve_study; "
                 "from toldesign.model.study import load_study; "
                 "print(len(load_study(resolve_study('tool-length')[0]).points))"],
                elsewhere).stdout
    assert int(study) == 78  # 26 tool lengths x 3 ratios (studies/tool-length.toml)


def test_a_missing_extra_names_the_wheels_install_line(venv):
    bin_, elsewhere = venv
    refused = run([bin_ / "toldesign", "reproduce", "benhabib1987", "--figures", "figs"],
                  elsewhere, check=False)
    assert refused.returncode == 2
    assert "pip install 'toldesign[plot]'" in refused.stderr
    assert "-e" not in refused.stderr and len(refused.stderr.strip().splitlines()) == 1


def test_the_installed_wheel_serves_healthz_with_its_version(venv):
    import httpx

    bin_, elsewhere = venv
    log = elsewhere / "serve.log"
    with open(log, "w") as stderr:
        process = subprocess.Popen(
            [bin_ / "toldesign", "serve", "--port", str(port := free_port()), "--workers", "1",
             "--store", f"sqlite:///{elsewhere / 'store.sqlite3'}"], cwd=elsewhere,
            stdout=subprocess.DEVNULL, stderr=stderr, env=isolated())
    client = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10)
    try:
        health, deadline = None, time.monotonic() + 120
        while time.monotonic() < deadline and process.poll() is None:
            try:
                health = client.get("/healthz")
                if health.status_code == 200:
                    break
            except httpx.TransportError:
                pass
            time.sleep(0.2)
        assert health is not None and health.status_code == 200, log.read_text()
        assert health.json()["version"] == VERSION
        assert health.json()["status"] == "ok"
    finally:
        stop_server(process, client)  # and every process it started gone
