"""The CLI's outputs against the Python API they wrap."""

import json

import numpy as np
from click.testing import CliRunner

from toldesign.bundled import bundled_problems
from toldesign.cli import cli
from toldesign.direct import direct_analysis


def run(*args):
    result = CliRunner().invoke(cli, list(args))
    assert result.exit_code == 0, result.output
    return result.output


def test_list_names_every_bundled_problem():
    output = run("list")
    for name in bundled_problems():
        assert name in output


def test_show_lists_joints_with_units_and_envelopes():
    output = run("show", "stanford")
    assert "q3     prismatic  0.3048 m  1.27 m" in output  # 12 in .. 50 in, converted
    assert "-170 deg" in output and "sphere R = 1 mm" in output and "[2] triangle" in output


def test_analyze_json_matches_the_api(problems):
    problem = problems["benhabib1987"]
    args = ["analyze", "benhabib1987", "-t", "q1=0.5mm", "-t", "q4=20arcsec", "--json"]
    data = json.loads(run(*args))
    t = np.zeros(6)
    t[0], t[3] = 0.5e-3, 20 / 3600 * np.pi / 180
    np.testing.assert_allclose(list(data["tolerances"].values()), t, rtol=1e-12)
    expected = direct_analysis(problem.robot, problem.configurations, problem.envelopes, t)
    assert data["configurations"] == 500 and data["semantics"] == "worst-case"
    assert [e["type"] for e in data["envelopes"]] == ["prism"]
    for got, want in zip(data["envelopes"], expected, strict=True):
        assert got["utilisation"] == want.utilisation
        assert got["worst_configuration"] == want.configuration.tolist()
        assert got["passed"] == want.passed


def test_analyze_table_shows_units_and_verdict(problems):
    problem = problems["planar2r"]
    t = np.array([1e-3, 1e-3])
    results = direct_analysis(problem.robot, problem.configurations, problem.envelopes, t)
    lines = run("analyze", "planar2r", "-t", "q1=1mrad", "-t", "q2=1mrad").splitlines()
    sphere = next(line for line in lines if line.startswith("0  sphere"))
    triangle = next(line for line in lines if line.startswith("1  triangle"))
    # The triangle about z sees rz = dq1 + dq2: worst case 2 mrad against 2 mrad allowed.
    assert "2 mrad" in triangle and "1.0000" in triangle and "pass" in triangle
    assert f"{results[0].utilisation:.4f}" in sphere and "mm" in sphere
    assert ("pass" if results[0].passed else "FAIL") in sphere
