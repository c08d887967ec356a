"""The CLI's outputs against the Python API they wrap, brute force and the README's numbers."""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import brute_force, problem_text, reference_sample

from toldesign.analysis.direct import direct_analysis
from toldesign.app.cli import cli
from toldesign.model.bundled import bundled_problems


def run(*args, code=0):
    result = CliRunner().invoke(cli, list(args))
    assert result.exit_code == code, result.output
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


TABLE_ONE_K1 = ["-t", "q1=0.57mm", "-t", "q2=0.57mm", "-t", "q3=0.57mm", "-t", "q4=0.57mrad",
                "-t", "q5=0.57mrad", "-t", "q6=0.57mrad"]


def test_analyze_table_one_k1_against_brute_force_and_the_readme(problems):
    """The README's example: Table I's k = 1 allocation fails the exact worst case at 1.0630,
    sample 457, and passes the paper's reading at 0.9956. References: brute-force vertex
    enumeration (rounding only: 1e-12) and, for the paper's reading, the signed sum J t
    (eq. 17); the README's four digits to half a unit of the last (5e-5)."""
    problem = problems["benhabib1987"]
    (cube,) = problem.envelopes
    J = problem.robot.jacobian(problem.configurations, cube.frame)
    t = np.full(6, 0.57e-3)
    data = json.loads(run("analyze", "benhabib1987", *TABLE_ONE_K1, "--json", code=1))
    (got,) = data["envelopes"]
    values = brute_force(cube, J, t)
    assert got["utilisation"] == pytest.approx(values.max(), rel=1e-12)
    assert got["utilisation"] == pytest.approx(1.0630, abs=5e-5) and not got["passed"]
    assert got["worst_configuration_index"] == int(values.argmax()) == 457
    data = json.loads(run("analyze", "benhabib1987", *TABLE_ONE_K1, "--semantics", "paper",
                          "--json"))
    (got,) = data["envelopes"]
    paper = np.abs(J[:, :3] @ t).max(axis=1) / 1e-3
    assert got["utilisation"] == pytest.approx(paper.max(), rel=1e-12)
    assert got["utilisation"] == pytest.approx(0.9956, abs=5e-5) and got["passed"]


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


def test_solve_table_has_units():
    output = run("solve", "benhabib1987", "--semantics", "paper")
    assert "prismatic (mm)" in output and "revolute (mrad)" in output
    assert "paper semantics" in output


def test_reproduce_json_matches_the_api_and_brute_force(problems):
    """Every entry as the API computes it (the printed and recomputed values themselves are
    held in test_paper_tables.py), and the overrun column over exactly the 2000 fresh samples
    asked for: brute-force vertex enumeration on them (regenerated from their definition:
    seed OVERRUN_SEED) gives the same maxima, to rounding (1e-12)."""
    from toldesign.app.reproduce import OVERRUN_SEED, table_one, table_two

    data = json.loads(run("reproduce", "benhabib1987", "--json", "--overrun-samples", "2000"))
    problem = problems["benhabib1987"]
    table1 = table_one(problem, overrun_samples=2000)
    table2 = table_two([problems[f"benhabib1987-cone-{a}deg"] for a in ("0.1", "0.2", "0.5")])
    pair = ("dq_p", "dq_r")
    assert len(data["table1"]) == len(table1) and len(data["table2"]) == len(table2)
    for got, want in zip(data["table1"], table1, strict=True):
        assert got["k"] == want.k
        for key in ("paper", "paper_reading", "worst_case"):
            assert got[key] == dict(zip(pair, getattr(want, key), strict=True))
    for got, want in zip(data["table2"], table2, strict=True):
        assert got["alpha_e"] == want.alpha_e
        assert got["paper"] == {"dq_r": want.paper}
        assert got["paper_reading"] == {"dq_r": want.paper_reading}
        assert got["worst_case"] == {"dq_r": want.worst_case}
    fresh = reference_sample(problem.robot.limits, 2000, "random", OVERRUN_SEED)
    (cube,) = problem.envelopes
    J = problem.robot.jacobian(fresh, cube.frame)
    for got in data["table1"]:
        t = np.repeat([got["paper"]["dq_p"], got["paper"]["dq_r"]], 3)
        assert got["paper_overrun"] == pytest.approx(brute_force(cube, J, t).max(), rel=1e-12)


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


@pytest.mark.slow
def test_domain_and_reproduce_write_figures(tmp_path):
    run("domain", "stanford", "--x", "q2", "--y", "q3", "--out", str(tmp_path / "d.svg"))
    assert (tmp_path / "d.svg").read_text().lstrip().startswith("<?xml")
    run("reproduce", "benhabib1987", "--overrun-samples", "1000", "--figures", str(tmp_path))
    for name in ("fig9.png", "fig10.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "<svg" in (tmp_path / "fig10.svg").read_text()


# problems/puma560-cost.toml's costs, as written there: C(t) = a + b/t (t in rad)
PUMA_COSTS = {"q1": (400.0, 0.060), "q2": (400.0, 0.060), "q3": (300.0, 0.040),
              "q4": (150.0, 0.015), "q5": (150.0, 0.015), "q6": (150.0, 0.015)}


def test_min_cost_worked_example(problems):
    """The README's reading of puma560-cost: the arm joints are tight, the shoulder (q2,
    longest lever arm, dearest) tightest; the cube is active, the cone slack. References: the
    reciprocal formula with the file's coefficients (rounding: 1e-12), and brute-force
    vertex enumeration at the printed tolerances: the reported utilisations are the true
    maxima (1e-12), the cube's is 1 to the solver's accuracy (1e-8; Clarabel's gap is
    1e-10, measured 5e-13) at the configuration it names, the cone's 0.26."""
    from toldesign.synthesis.inverse import solve_optimal

    problem = problems["puma560-cost"]
    data = json.loads(run("solve", "puma560-cost", "--json"))
    result = solve_optimal(problem)
    assert list(data["tolerances"].values()) == result.tolerances.tolist()
    t = data["tolerances"]
    assert min(t, key=t.get) == "q2"
    assert max(t["q1"], t["q2"], t["q3"]) < min(t["q4"], t["q5"], t["q6"])
    costs = {q: a + b / t[q] for q, (a, b) in PUMA_COSTS.items()}
    assert data["costs"] == pytest.approx(costs, rel=1e-12)
    assert data["total_cost"] == pytest.approx(sum(costs.values()), rel=1e-12)
    tolerances = np.array(list(t.values()))
    cube, cone = data["envelopes"]
    for got, envelope in zip((cube, cone), problem.envelopes, strict=True):
        J = problem.robot.jacobian(problem.configurations, envelope.frame)
        values = brute_force(envelope, J, tolerances)
        assert got["utilisation"] == pytest.approx(values.max(), rel=1e-12)
        assert values[got["active"]["configuration"]] == pytest.approx(values.max(), rel=1e-12)
    assert cube["utilisation"] == pytest.approx(1, abs=1e-8) and cube["saving_per_percent"] > 0
    assert cone["utilisation"] < 0.5 and abs(cone["saving_per_percent"]) < 1e-6
    text = run("solve", "puma560-cost")
    assert "total cost" in text and "saving if loosened 1 %" in text and "mrad" in text


def test_max_volume_objective_from_a_file(problems, tmp_path):
    text = problem_text("benhabib1987").replace(
        'objective = "ray"', 'objective = "max-volume"').replace(
        "ratios = [100, 10, 1, 0.1, 0.01, 0.001]   # k = k1/k2, Table I", "")
    (tmp_path / "b.toml").write_text(text)
    data = json.loads(run("solve", str(tmp_path / "b.toml"), "--json"))
    assert data["objective"] == "max-volume" and data["costs"] is None
    # the largest box is on the boundary: tight by brute force, to 1e-8 (Clarabel's gap is
    # 1e-10; measured 5e-12)
    problem = problems["benhabib1987"]
    (cube,) = problem.envelopes
    J = problem.robot.jacobian(problem.configurations, cube.frame)
    worst = brute_force(cube, J, np.array(list(data["tolerances"].values()))).max()
    assert worst == pytest.approx(1, abs=1e-8)
    assert data["utilisation"] == pytest.approx(worst, rel=1e-12)
