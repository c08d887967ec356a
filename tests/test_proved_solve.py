"""`solve --prove`: answers shrunk until proved, held against validate at fresh
configurations (an independent measure through fk(q + dq)), and the price reported."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from toldesign import Problem, Robot, Workspace, load_problem, prism, revolute
from toldesign.analysis.validate import validate
from toldesign.app.cli import cli


def _fresh_worst(problem, t, count=20_000, seed=3):
    Q = np.random.default_rng(seed).uniform(problem.robot.limits[:, 0],
                                            problem.robot.limits[:, 1],
                                            (count, problem.robot.dof))
    return max(r.nonlinear for r in validate(problem.robot, Q, problem.envelopes, t))


def test_a_ray_is_shrunk_to_its_proved_scale():
    """planar2r's ray at 2 mrad: the nonlinear errors overrun the certified (linearised)
    scale a little; the proved tolerances are at most the certified ones, proved <= 1,
    and hold at 2 x 10^4 fresh configurations."""
    problem = load_problem("planar2r")
    solution = problem.solve(prove=True, budget=10, gap=1e-3)
    (proved,) = solution.proved
    certified = solution.results[0].tolerances
    assert proved.proof.status == "proved" and proved.rounds >= 2  # it had to shrink
    assert np.all(proved.tolerances < certified)
    assert _fresh_worst(problem, proved.tolerances) <= 1.0
    entry = solution.to_dict()["results"][0]["proved"]
    assert entry["proof"]["status"] == "proved" and entry["rounds"] >= 1


@pytest.mark.slow
def test_a_min_cost_optimum_is_shrunk_and_re_solved():
    """A 2R arm with a base-frame cube and reciprocal costs: the certified optimum's
    nonlinear error passes 1 by its second-order part; solve --prove shrinks the cube and
    solves again until proved, the cost rising a little (never falling), and the proved
    tolerances hold at fresh configurations."""
    arm = Robot.from_ets("rz(q1) tx(0.4) rz(q2) tx(0.3)",
                         [revolute("q1", "-170 deg", "170 deg"),
                          revolute("q2", "-150 deg", "150 deg")])
    problem = Problem(arm, Workspace.sobol(256, seed=1), [prism("3 mm", "base")],
                      objective="min-cost",
                      costs={"q1": {"model": "reciprocal", "a": 1.0, "b": 1e-3},
                             "q2": {"model": "reciprocal", "a": 1.0, "b": 5e-4}},
                      bounds={"q1": {"min": "1e-6 rad", "max": "0.05 rad"},
                              "q2": {"min": "1e-6 rad", "max": "0.05 rad"}})
    solution = problem.solve(prove=True, budget=10, gap=1e-3)
    (proved,) = solution.proved
    certified = solution.certified[0].certified
    assert proved.proof.status == "proved" and proved.rounds >= 2 and proved.shrink[0] < 1
    assert proved.total_cost >= certified.total_cost * (1 - 1e-9)
    assert proved.total_cost <= certified.total_cost * 1.02
    assert _fresh_worst(problem, proved.tolerances) <= 1.0


def test_solve_prove_on_the_command_line():
    result = CliRunner().invoke(cli, ["solve", "planar2r", "--prove", "--budget", "10",
                                      "--gap", "1e-3"])
    assert result.exit_code == 0, result.output
    assert "proved (" in result.output and "sampled -> certified -> proved" in result.output
    data = json.loads(CliRunner().invoke(cli, ["solve", "planar2r", "--prove", "--budget",
                                               "10", "--json"]).output)
    assert data["results"][0]["proved"]["proof"]["status"] == "proved"
    refused = CliRunner().invoke(cli, ["solve", "planar2r", "--prove", "--semantics",
                                       "paper"])
    assert refused.exit_code == 2 and "worst-case" in refused.output
