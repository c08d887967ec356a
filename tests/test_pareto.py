"""The cost trade-off curve (`toldesign pareto`): one DPP program re-solved per envelope size.

References: fresh solves of problems rebuilt from their TOML tables with the envelope's size
changed (the ordinary `Problem.solve`, its own program and certificate); the closed form of
a triangle-limited 2R arm with reciprocal costs; the utilisation of fixed tolerances alone
(l2 t2 / R) for where a sweep turns infeasible; central differences of the curve for its
slope.
"""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

import toldesign as td
from toldesign.app.cli import cli
from toldesign.errors import InputError
from toldesign.model.bundled import bundled_problems
from toldesign.model.loader import problem_from_dict, read_problem_file
from toldesign.model.responses import ParetoResponse
from toldesign.synthesis.pareto import PARAMETRIC, sweep_sizes

B1, B2 = 0.004, 0.001  # reciprocal costs 1 + b/t of the 2R arm's joints (t in rad)
BETA = 2e-3  # planar2r's triangle |rz| = |dq1 + dq2| <= 2 mrad


def puma_with_cube(size_mm: float | None = None, samples: int = 300):
    """puma560-cost from its tables, with 300 samples and (if given) the cube's half-width."""
    path = bundled_problems()["puma560-cost"]
    data = read_problem_file(path)
    data["workspace"]["samples"] = samples
    if size_mm is not None:
        data["envelopes"][0]["half_widths"] = [f"{size_mm!r} mm"] * 3
    return problem_from_dict(data, name="puma560-cost", path=path)


def planar(**allocation):
    """planar2r (1 mm sphere, 2 mrad triangle) with a min-cost allocation."""
    p = td.load_problem("planar2r")
    costs = {"q1": {"model": "reciprocal", "a": 1.0, "b": B1},
             "q2": {"model": "reciprocal", "a": 1.0, "b": B2}}
    allocation.setdefault("costs", costs)
    return td.Problem(p.robot, p.workspace, p.envelopes, objective="min-cost", **allocation)


@pytest.fixture(scope="module")
def puma_curve():
    return puma_with_cube().pareto(0, ["0.3 mm", "0.6 mm", "1.2 mm"])


def test_each_point_is_a_fresh_solve_at_that_size(puma_curve):
    for point in puma_curve.points:
        assert point.status == "optimal"
        assert point.solver == PARAMETRIC  # the swept program itself, not the fallback
        fresh = puma_with_cube(point.size * 1e3).solve().results[0]
        # 1e-6: both are certified to 1e-6 of the objective's variation (README)
        assert point.total_cost == pytest.approx(fresh.total_cost, rel=1e-6)
        np.testing.assert_allclose(point.group_tolerances, fresh.group_tolerances, rtol=1e-3)
        # tolerances to 1e-3 only: near the optimum the cost is flat to second order, so
        # a cost within 1e-6 places the tolerances within about sqrt(1e-6)


def test_cost_never_rises_as_the_envelope_grows(puma_curve):
    costs = [p.total_cost for p in puma_curve.points]
    assert all(b < a for a, b in zip(costs, costs[1:], strict=False))
    assert all(p.slope < 0 and 0 in p.binding for p in puma_curve.points)


def test_the_slope_is_the_curve_s_derivative():
    """The swept envelope's dual against a central difference of the curve at +-1 %."""
    h = 0.01
    curve = puma_with_cube().pareto(0, [0.6e-3 * (1 - h), 0.6e-3, 0.6e-3 * (1 + h)])
    low, mid, high = curve.points
    difference = (high.total_cost - low.total_cost) / (high.size - low.size)
    # 2e-3: the difference's truncation error is ~h^2 = 1e-4 of the slope (the cost is
    # smooth while the same rows bind), and each cost's 1e-6 relative error over a 1.2 %
    # change in size adds up to 2e-6 * C / (0.012 |C'| s) ~ 5e-4 here
    assert mid.slope == pytest.approx(difference, rel=2e-3)


def test_the_active_envelope_changes_where_the_curves_cross():
    """Sweeping the 2R arm's sphere: for large spheres only the triangle binds, and the
    minimum of 2 + b1/t1 + b2/t2 with t1 + t2 = beta is at t_i = beta sqrt(b_i) /
    (sqrt b1 + sqrt b2): cost 2 + (sqrt b1 + sqrt b2)^2 / beta. The sphere stops binding at
    the size where it just holds those tolerances: s* = R u(t_B), u from a direct analysis."""
    flat = 2 + (math.sqrt(B1) + math.sqrt(B2)) ** 2 / BETA
    t_b = BETA * np.array([math.sqrt(B1), math.sqrt(B2)]) / (math.sqrt(B1) + math.sqrt(B2))
    problem = planar()
    crossing = 1e-3 * problem.analyze(t_b).envelopes[0].utilisation
    below = crossing * np.array([0.5, 0.8, 0.95])
    above = crossing * np.array([1.05, 1.5, 3.0])
    curve = problem.pareto(0, np.concatenate([below, above]))
    for p in curve.points[:3]:
        assert p.active.envelope == 0 and 0 in p.binding
        assert p.total_cost > flat * (1 + 1e-4)  # strictly dearer than the triangle alone
    for p in curve.points[3:]:
        assert p.binding == (1,) and p.active.envelope == 1
        assert p.total_cost == pytest.approx(flat, rel=1e-6)  # the certificate's 1e-6
        np.testing.assert_allclose(p.group_tolerances, t_b, rtol=1e-3)  # flat: sqrt(1e-6)


def test_an_infeasible_size_is_recorded_not_raised():
    """q2 held at 1 mrad moves the tool point 0.3 m x 1 mrad at most (link 2's lever, at
    every configuration): alone it overruns any sphere below 0.3 mm, by 0.3 mm / R."""
    problem = planar(groups={"q1": ["q1"]}, fixed={"q2": "1 mrad"},
                     costs={"q1": {"model": "reciprocal", "a": 1.0, "b": B1}})
    small, large = problem.pareto(0, ["0.2 mm", "0.4 mm"]).points
    assert small.status == "infeasible" and small.total_cost is None
    assert "1.5 " in small.message  # 0.3 mm / 0.2 mm, printed to 6 digits
    assert large.status == "optimal"


def test_a_sweep_takes_quantities_in_the_envelope_s_unit():
    cube = td.prism("1 mm")
    np.testing.assert_allclose(sweep_sizes(cube, "0.5 mm", "1 mm", 3), [5e-4, 7.5e-4, 1e-3],
                               rtol=1e-15)
    np.testing.assert_allclose(sweep_sizes(td.cone("z", "1 deg"), "0.1 deg", "10 deg", 3,
                                           log=True),
                               np.radians([0.1, 1.0, 10.0]), rtol=1e-12)


@pytest.mark.parametrize(("start", "stop", "steps", "field"), [
    ("1 mm", "0.5 mm", 3, "to"),  # reversed
    ("0.5 deg", "1 mm", 3, "from"),  # an angle for a length
    ("nan mm", "1 mm", 3, "from"),
    ("0 mm", "1 mm", 3, "from"),
    ("0.5 mm", "1 mm", 1, "steps"),
    ("0.5 mm", "1 mm", 10_000, "steps"),
])
def test_bad_sweeps_name_their_option(start, stop, steps, field):
    with pytest.raises(InputError) as caught:
        sweep_sizes(td.prism("1 mm"), start, stop, steps)
    assert caught.value.field == field


def test_a_sweep_needs_a_min_cost_allocation_and_a_real_envelope():
    with pytest.raises(InputError) as caught:
        td.load_problem("planar2r").pareto(0, ["1 mm"])
    assert caught.value.field == "objective"
    with pytest.raises(InputError) as caught:
        planar().pareto(2, ["1 mm"])
    assert caught.value.field == "envelope"


def test_command_line_json_figure_and_errors(tmp_path):
    runner = CliRunner()
    args = ["pareto", "puma560-cost", "--samples", "200", "--envelope", "0", "--from",
            "0.4mm", "--to", "0.8mm", "--steps", "2"]
    out = tmp_path / "curve.svg"
    result = runner.invoke(cli, [*args, "--json", "--out", str(out)])
    assert result.exit_code == 0, result.output
    data = ParetoResponse.model_validate_json(result.stdout)
    assert [p.size for p in data.points] == pytest.approx([4e-4, 8e-4], rel=1e-12)
    assert out.read_text().lstrip().startswith("<?xml")
    text = runner.invoke(cli, args)
    assert text.exit_code == 0 and "d cost / d size" in text.stdout
    for bad, flag in ((["--envelope", "7"], "--envelope"), (["--from", "1deg"], "--from"),
                      (["--to", "0.1mm"], "--to")):
        wrong = list(args)
        wrong[wrong.index(bad[0]) + 1] = bad[1]
        refused = runner.invoke(cli, wrong)
        assert refused.exit_code == 2
        assert refused.stderr.startswith(f"toldesign: error: {flag}"), refused.stderr
        assert "Traceback" not in refused.stderr
    assert json.loads(result.stdout)["compilations"] >= 1


def test_the_slope_far_from_the_sweep_s_middle(puma_curve):
    """The solver's scale is set at the sweep's geometric middle (0.6 mm); the slope at
    0.3 mm must still be d cost / d size there: against a central difference of fresh
    solves at 0.3 mm +- 1 % (the problem rebuilt with the cube's size, `Problem.solve`)."""
    h = 0.01
    point = puma_curve.points[0]
    assert point.size == pytest.approx(0.3e-3, rel=1e-12)
    low, high = (puma_with_cube(0.3 * f).solve().results[0].total_cost for f in (1 - h, 1 + h))
    difference = (high - low) / (2 * h * point.size)
    # 2e-3, as in the test above: truncation ~h^2, and each cost's 1e-6 over a 2 % step
    assert point.slope == pytest.approx(difference, rel=2e-3)


def test_every_size_infeasible_is_recorded():
    """q2 held at 1 mrad alone reaches 0.3 mm / R of the sphere (link 2's lever): 3 at
    R = 0.1 mm and 1.5 at 0.2 mm, every size of the sweep infeasible; with q2 at 4 mrad it
    overruns the file's own 1 mm sphere too (1.2) and the 2 mrad triangle (2) at any size."""
    q1_cost = {"q1": {"model": "reciprocal", "a": 1.0, "b": B1}}
    problem = planar(groups={"q1": ["q1"]}, fixed={"q2": "1 mrad"}, costs=q1_cost)
    points = problem.pareto(0, ["0.1 mm", "0.2 mm"]).points
    assert [p.status for p in points] == ["infeasible", "infeasible"]
    assert "utilisation 3 " in points[0].message and "utilisation 1.5 " in points[1].message
    held = planar(groups={"q1": ["q1"]}, fixed={"q2": "4 mrad"}, costs=q1_cost)
    curve = held.pareto(0, ["0.5 mm", "2 mm"])
    assert [p.status for p in curve.points] == ["infeasible", "infeasible"]
    assert "utilisation 2 of envelope 1" in curve.points[1].message  # 4 / 2 mrad


def test_a_catalogue_allocation_is_refused():
    with pytest.raises(InputError) as caught:
        td.load_problem("benhabib1987-catalogue").pareto(0, ["0.5 mm", "1 mm"])
    assert caught.value.field == "allocation.catalogues"
    refused = CliRunner().invoke(cli, ["pareto", "benhabib1987-catalogue", "--envelope", "0",
                                       "--from", "0.5mm", "--to", "1mm", "--steps", "3"])
    assert refused.exit_code == 2
    assert refused.stderr.startswith("toldesign: error: allocation.catalogues: ")
