"""The CLI's outputs against the Python API they wrap."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from toldesign.analysis.direct import direct_analysis
from toldesign.app.cli import cli
from toldesign.model.bundled import bundled_problems


def run(*args):
    result = CliRunner().invoke(cli, list(args))
    assert result.exit_code == 0, result.output
    return result.output


def test_list_names_every_bundled_problem():
    output = run("list")
    for name in bundled_problems():
        assert name in output


def test_grid_reports_the_configurations_it_uses(problems):
    # planar2r: 400 requested on a 2-joint grid is 20 x 20; 500 is 22 x 22 = 484
    assert "400 configurations" in run("analyze", "planar2r", "-t", "q1=1mrad")
    assert "484 configurations" in run("analyze", "planar2r", "-t", "q1=1mrad", "--samples",
                                       "500")
    assert problems["planar2r"].with_samples(500).size == 484


def test_envelope_names_lead_their_labels(tmp_path):
    from toldesign.model.bundled import PROBLEMS_DIR

    text = (PROBLEMS_DIR / "planar2r.toml").read_text().replace(
        'type = "sphere"', 'type = "sphere"\nname = "weld seam"')
    (tmp_path / "named.toml").write_text(text)
    assert "[0] weld seam: sphere R = 1 mm" in run("show", str(tmp_path / "named.toml"))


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


def test_solve_json_one_result_per_ratio(problems):
    from toldesign.synthesis.inverse import solve_rays

    data = json.loads(run("solve", "benhabib1987", "--json"))
    expected = solve_rays(problems["benhabib1987"])
    assert [r["ratio"] for r in data["results"]] == [100, 10, 1, 0.1, 0.01, 0.001]
    for got, want in zip(data["results"], expected, strict=True):
        assert list(got["tolerances"].values()) == want.tolerances.tolist()
        row = problems["benhabib1987"].envelopes[0].row_names.index(want.active.row)
        assert got["active"] == {"envelope": want.active.envelope, "row": row,
                                 "component": want.active.row,
                                 "configuration": want.active.configuration}
        q1, q4 = got["tolerances"]["q1"], got["tolerances"]["q4"]
        assert q1 / q4 == pytest.approx(got["ratio"], rel=1e-12)


def test_solve_table_has_units():
    output = run("solve", "benhabib1987", "--semantics", "paper")
    assert "prismatic (mm)" in output and "revolute (mrad)" in output
    assert "paper semantics" in output


def test_reproduce_json_shape():
    data = json.loads(run("reproduce", "benhabib1987", "--json", "--overrun-samples", "2000"))
    assert data["overrun_samples"] == 2000
    assert [r["k"] for r in data["table1"]] == [100, 10, 1, 0.1, 0.01, 0.001]
    row = data["table1"][3]
    assert row["paper"] == {"dq_p": 0.00042, "dq_r": 0.0042}
    assert set(row["paper_reading"]) == set(row["worst_case"]) == {"dq_p", "dq_r"}
    assert row["paper_overrun"] > 1.2  # 1.317 at 400 000 samples (paper-findings.md)
    assert [r["alpha_e"] for r in data["table2"]] == [0.001745, 0.00349, 0.008725]
    assert data["table2"][0]["paper"] == {"dq_r": 0.001234}


def test_reproduce_table_reads_at_a_glance():
    output = run("reproduce", "benhabib1987", "--overrun-samples", "2000")
    assert "Table I" in output and "Table II" in output
    assert "dq_P in mm, dq_R in mrad" in output and "paper overrun" in output
    assert "leaves the 1.0 mm cube by up to" in output


def test_domain_json_matches_the_api(problems):
    from toldesign.synthesis.domain import feasible_domain
    from toldesign.synthesis.inverse import domain_allocator

    data = json.loads(run("domain", "benhabib1987-fig10", "--x", "prismatic", "--y", "revolute",
                          "--json"))
    expected = feasible_domain(domain_allocator(problems["benhabib1987-fig10"], "prismatic",
                                                "revolute"))
    np.testing.assert_array_equal(data["vertices"], expected.vertices)
    assert [p["envelope"] for p in data["pieces"]] == [p.envelope for p in expected.pieces]
    assert data["pieces"][-1]["row"] is None and data["pieces"][0]["row"] in (0, 1, 2)
    assert data["pieces"][0]["component"] == ("dx", "dy", "dz")[data["pieces"][0]["row"]]
    assert data["pieces"][0]["from"] == data["vertices"][0]


def test_domain_and_reproduce_write_figures(tmp_path):
    run("domain", "stanford", "--x", "q2", "--y", "q3", "--out", str(tmp_path / "d.svg"))
    assert (tmp_path / "d.svg").read_text().lstrip().startswith("<?xml")
    run("reproduce", "benhabib1987", "--overrun-samples", "1000", "--figures", str(tmp_path))
    for name in ("fig9.png", "fig10.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "<svg" in (tmp_path / "fig10.svg").read_text()


def test_min_cost_worked_example(problems):
    """The README's reading of puma560-cost: the arm joints are tight, the shoulder (q2,
    longest lever arm, dearest) tightest; the cube is active, the cone slack."""
    from toldesign.synthesis.inverse import solve_optimal

    data = json.loads(run("solve", "puma560-cost", "--json"))
    result = solve_optimal(problems["puma560-cost"])
    assert list(data["tolerances"].values()) == result.tolerances.tolist()
    t = data["tolerances"]
    assert min(t, key=t.get) == "q2"
    assert max(t["q1"], t["q2"], t["q3"]) < min(t["q4"], t["q5"], t["q6"])
    assert data["total_cost"] == pytest.approx(sum(data["costs"].values()), rel=1e-12)
    cube, cone = data["envelopes"]
    assert cube["utilisation"] == pytest.approx(1, rel=1e-6) and cube["saving_per_percent"] > 0
    assert cone["utilisation"] < 0.5 and abs(cone["saving_per_percent"]) < 1e-6
    text = run("solve", "puma560-cost")
    assert "total cost" in text and "saving if loosened 1 %" in text and "mrad" in text


def test_max_volume_objective_from_a_file(tmp_path):
    from toldesign.model.bundled import PROBLEMS_DIR

    text = (PROBLEMS_DIR / "benhabib1987.toml").read_text().replace(
        'objective = "ray"', 'objective = "max-volume"').replace(
        "ratios = [100, 10, 1, 0.1, 0.01, 0.001]   # k = k1/k2, Table I", "")
    (tmp_path / "b.toml").write_text(text)
    data = json.loads(run("solve", str(tmp_path / "b.toml"), "--json"))
    assert data["objective"] == "max-volume" and data["costs"] is None
    assert data["utilisation"] == pytest.approx(1, rel=1e-6)
