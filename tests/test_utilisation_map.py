"""Where the envelopes bind (`toldesign map`): the worst utilisation over two joints.

References: direct analyses (`Problem.analyze`) of problems whose workspace lists exactly a
cell's configurations; the 2R arm's closed form for its sphere's worst case; the grid,
held and drawn coordinates read back from the configurations.
"""

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.stats import kstest

import toldesign as td
from toldesign.app.cli import cli
from toldesign.errors import InputError
from toldesign.model.responses import UtilisationMapResponse

T_PUMA = {"q1": "0.3 mrad", "q2": "0.3 mrad", "q3": "0.3 mrad", "q4": "0.5 mrad",
          "q5": "0.5 mrad", "q6": "0.5 mrad"}


@pytest.fixture(scope="module")
def puma_map():
    problem = td.load_problem("puma560")
    return problem.utilisation_map(T_PUMA, "q2", "q3", grid=(5, 4), held={"q1": "0.3 rad"},
                                   samples_per_cell=4, seed=3)


def test_cells_are_direct_analyses_of_their_configurations(puma_map):
    m = puma_map
    problem = m.problem
    for j in range(len(m.ys)):
        for i in range(len(m.xs)):
            cell = problem.with_workspace(td.Workspace.listed(m.configurations[j, i]))
            analysis = cell.analyze(T_PUMA)
            worst = [e.utilisation for e in analysis.envelopes]
            # 1e-12: the same arithmetic on the same Jacobians, batched differently
            np.testing.assert_allclose(m.per_envelope[:, j, i], worst, rtol=1e-12)
            assert m.envelope[j, i] == int(np.argmax(worst))


def test_held_joints_are_held_and_the_others_drawn_in_their_limits(puma_map):
    m = puma_map
    Q, limits = m.configurations, m.problem.robot.limits
    assert Q.shape == (4, 5, 4, 6)
    assert np.all(Q[..., 0] == 0.3)  # q1 held
    np.testing.assert_array_equal(Q[..., 1], np.broadcast_to(m.xs[None, :, None], (4, 5, 4)))
    np.testing.assert_array_equal(Q[..., 2], np.broadcast_to(m.ys[:, None, None], (4, 5, 4)))
    np.testing.assert_allclose(m.xs[[0, -1]], limits[1], rtol=1e-15)  # the limits, included
    drawn = Q[..., 3:].reshape(-1, 3)
    assert np.all((drawn >= limits[3:, 0]) & (drawn <= limits[3:, 1]))
    assert len(np.unique(drawn[:, 0])) == len(drawn)  # every draw its own
    assert m.sampled == ("q4", "q5", "q6") and m.held == {"q1": 0.3}
    # uniform over the whole span, not a part of it: each free joint's 80 draws, mapped to
    # [0, 1] by its limits, against the uniform distribution (Kolmogorov-Smirnov; a draw
    # from the lower half only has D >= 0.5, p < 1e-17; the seed is fixed, and p > 1e-3
    # fails a correct sampler with chance 1e-3), and both halves of every span drawn
    unit = (drawn - limits[3:, 0]) / (limits[3:, 1] - limits[3:, 0])
    for k in range(3):
        assert kstest(unit[:, k], "uniform").pvalue > 1e-3
        assert (unit[:, k] < 0.5).any() and (unit[:, k] > 0.5).any()
    again = m.problem.utilisation_map(T_PUMA, "q2", "q3", grid=(5, 4), held={"q1": 0.3},
                                      samples_per_cell=4, seed=3)
    np.testing.assert_array_equal(again.values, m.values)  # the seed fixes the draws


def test_the_2r_sphere_against_its_closed_form():
    """Equal tolerances t: the worst of ||s1 J1 + s2 J2|| t is t max(||p1 + p2||, l1), p1 and
    p2 the tool point from joints 1 and 2 (s1 = -s2 leaves only link 1's lever), so the
    sphere's utilisation is t max(sqrt(l1^2 + 4 l2^2 + 4 l1 l2 cos q2), l1) / R."""
    m = td.load_problem("planar2r").utilisation_map({"q1": "1 mrad", "q2": "1 mrad"}, "q1",
                                                     "q2", grid=(7, 9))
    q2 = m.ys[:, None] + 0 * m.xs[None, :]
    closed = np.maximum(np.sqrt(0.16 + 4 * 0.09 + 4 * 0.12 * np.cos(q2)), 0.4)
    np.testing.assert_allclose(m.per_envelope[0], closed, rtol=1e-12)  # double rounding only
    assert m.samples_per_cell == 1 and m.sampled == ()  # nothing to draw on a 2R arm


@pytest.mark.parametrize(("options", "field"), [
    ({"x": "q9"}, "x"),
    ({"y": "q1"}, "y"),  # the same joint as x
    ({"held": {"q1": "0.1 rad"}}, "held q1"),  # on an axis
    ({"held": {"q7": "0.1 rad"}}, "held q7"),
    ({"grid": 1}, "grid"),
    ({"grid": 1000}, "grid"),
    ({"x_range": ("10 deg", "-10 deg")}, "x_range"),  # reversed
    ({"x_range": ("-10 deg", "400 deg")}, "x_range"),  # beyond the limits
    ({"y_range": ("nan deg", "10 deg")}, "y_range"),
])
def test_bad_input_names_its_field(options, field):
    problem = td.load_problem("planar2r")
    kwargs = {"x": "q1", "y": "q2", **options}
    with pytest.raises(InputError) as caught:
        problem.utilisation_map({"q1": "1 mrad"}, **kwargs)
    assert caught.value.field == field


def test_a_held_coordinate_outside_its_limits_is_refused():
    with pytest.raises(InputError) as caught:
        td.load_problem("puma560").utilisation_map(T_PUMA, "q2", "q3", held={"q1": "400 deg"})
    assert caught.value.field == "held q1"


def test_a_held_coordinate_in_the_wrong_unit_is_refused_naming_the_joint():
    """A length for a revolute joint: the unit reader's error, re-raised under the field."""
    with pytest.raises(InputError) as caught:
        td.load_problem("puma560").utilisation_map(T_PUMA, "q2", "q3", held={"q1": "0.3 m"})
    assert caught.value.field == "held q1"


def test_command_line_json_figure_and_errors(tmp_path):
    runner = CliRunner()
    args = ["map", "planar2r", "-t", "q1=1mrad", "-t", "q2=1mrad", "--x", "q1", "--y", "q2",
            "--grid", "5", "--x-range", "-90deg", "90deg"]
    out = tmp_path / "map.png"
    result = runner.invoke(cli, [*args, "--json", "--out", str(out)])
    assert result.exit_code == 0, result.output  # every cell within 1 + 1e-9
    data = UtilisationMapResponse.model_validate_json(result.stdout)
    assert data.xs == pytest.approx(np.radians([-90, -45, 0, 45, 90]), rel=1e-15)
    assert out.read_bytes()[:4] == b"\x89PNG"
    over = runner.invoke(cli, ["map", "planar2r", "-t", "q1=2mrad", "--x", "q1", "--y", "q2",
                               "--grid", "3"])
    assert over.exit_code == 1 and "cells over 1" in over.stdout  # q1 alone: 2 mrad of 2, and
    # the sphere 0.7 m x 2 mrad at q2 = 0, 1.4 mm of 1
    for bad, flag in ((["--x", "q9"], "--x"), (["--hold", "q1=0"], "--hold q1"),
                      (["--x-range", "10deg", "-10deg"], "--x-range")):
        refused = runner.invoke(cli, [*args, *bad])
        assert refused.exit_code == 2
        assert refused.stderr.startswith(f"toldesign: error: {flag}"), refused.stderr
