"""Working sets and streaming against the program with every row.

Reference: the convex program over all sampled rows at once (no working set, no
screening), and the closed-form ray over all rows. The working set and the streamed screen
only leave out rows that the final solution satisfies, so their optimum is the all-rows
optimum; 1e-6 relative is the solvers' accuracy with room (Clarabel converges to ~1e-8).
Tolerance vectors of min-cost optima are compared to 1e-4 only: at the optimum the cost is
flat along the boundary, so a displacement d changes it by O(d^2); costs that agree to 1e-9
(as measured here) pin the tolerances only to ~3e-5.
"""

import numpy as np
import pytest

from toldesign.analysis.direct import direct_analysis
from toldesign.analysis.streaming import direct_streaming
from toldesign.kinematics import workspace
from toldesign.kinematics.workspace import Sampler
from toldesign.model.costs import cost_model
from toldesign.model.groups import Bounds, Groups
from toldesign.synthesis.allocator import Allocator
from toldesign.synthesis.objectives import max_volume, min_cost
from toldesign.synthesis.scale import solve_streaming

GROUPS = Groups(("prismatic", "revolute"), ((0, 1, 2), (3, 4, 5)))
COSTS = [cost_model("reciprocal", 1.0, 2e-4, 0, "p"), cost_model("power", 0.5, 1e-4, 1.5, "r")]
NO_BOUNDS = Bounds(np.zeros(2), np.full(2, np.inf))


def _held(problem, count, method, seed, chunk):
    """The problem, a chunked sampler of its workspace, and an allocator holding every row."""
    sampler = Sampler(problem.robot.limits, count, method, seed, chunk=chunk)
    return problem, sampler, Allocator(problem.robot, sampler.sample(), problem.envelopes,
                                       GROUPS)


@pytest.fixture(scope="module")
def cube(problems):
    """The paper's robot and Table I cube over 50 000 configurations, in 5 chunks."""
    return _held(problems["benhabib1987"], 50_000, "random", 11, 12_000)


@pytest.fixture(scope="module")
def cube_and_cone(problems):
    """Fig. 10's cube and cone over 10 000 Sobol configurations, in 4 chunks."""
    return _held(problems["benhabib1987-fig10"], 10_000, "sobol", 5, 3_000)


@pytest.mark.parametrize("which", ["cube", "cube_and_cone"])
def test_ray_working_set_and_streaming_equal_all_rows(request, which):
    problem, sampler, allocator = request.getfixturevalue(which)
    for k in ([1.0, 1.0], [0.1, 1.0], [100.0, 1.0]):
        k = np.array(k)
        closed, _ = allocator.closed_form_ray(k)
        every = allocator.ray(k, working_set=False)
        working = allocator.ray(k, working_set=True)
        [(streamed, report)] = solve_streaming(problem.robot, sampler, problem.envelopes,
                                               GROUPS, "worst-case", np.zeros(6),
                                               [lambda a, k=k: a.ray(k)])
        assert every.scale == pytest.approx(closed, rel=1e-6)
        assert working.scale == pytest.approx(every.scale, rel=1e-6)
        assert streamed.closed_form_scale == pytest.approx(closed, rel=1e-12)  # exact over all
        assert streamed.utilisation == pytest.approx(1, rel=1e-6)
        assert report.candidates < sampler.count / 20  # the point of screening
        # the tight configuration is named by its index in the whole workspace
        Q = sampler.sample()
        values, _ = allocator.envelopes[streamed.active.envelope].utilisation(
            allocator.rows[streamed.active.envelope][[streamed.active.configuration]],
            streamed.tolerances)
        assert values[0] == pytest.approx(1, rel=1e-6)
        assert len(Q) == sampler.count


@pytest.mark.parametrize("which", ["cube", "cube_and_cone"])
def test_min_cost_working_set_and_streaming_equal_all_rows(request, which):
    problem, sampler, allocator = request.getfixturevalue(which)
    every = min_cost(allocator, COSTS, NO_BOUNDS, working_set=False)
    working = min_cost(allocator, COSTS, NO_BOUNDS)
    [(streamed, _)] = solve_streaming(problem.robot, sampler, problem.envelopes, GROUPS,
                                      "worst-case", np.zeros(6),
                                      [lambda a: min_cost(a, COSTS, NO_BOUNDS)])
    for result in (working, streamed):
        assert result.total_cost == pytest.approx(every.total_cost, rel=1e-6)
        np.testing.assert_allclose(result.group_tolerances, every.group_tolerances, rtol=1e-4)
    assert streamed.utilisation <= 1 + 1e-6
    volume_every = max_volume(allocator, np.ones(2), NO_BOUNDS, working_set=False)
    volume = max_volume(allocator, np.ones(2), NO_BOUNDS)
    np.testing.assert_allclose(volume.group_tolerances, volume_every.group_tolerances, rtol=1e-4)


def test_streamed_direct_analysis_equals_in_memory(problems):
    problem = problems["puma560"]
    sampler = Sampler(problem.robot.limits, 7_000, "sobol", 3, chunk=1_500)
    t = np.full(6, 2e-4)
    expected = direct_analysis(problem.robot, sampler.sample(), problem.envelopes, t)
    got = direct_streaming(problem.robot, sampler, problem.envelopes, t)
    for a, b in zip(got, expected, strict=True):
        assert a.utilisation == b.utilisation and a.configuration_index == b.configuration_index
        np.testing.assert_array_equal(a.configuration, b.configuration)
        assert a.row == b.row


@pytest.mark.parametrize("method", ["random", "sobol", "grid"])
def test_chunks_are_the_same_sequence(method):
    limits = np.array([[0.0, 1.0], [-2.0, 2.0], [0.0, 3.0]])
    whole = workspace.sample(limits, 1000, method, 7)
    parts = np.concatenate([Q for _, Q in workspace.chunks(limits, 1000, method, 7, size=97)])
    np.testing.assert_array_equal(whole, parts)
    assert np.all((whole >= limits[:, 0]) & (whole <= limits[:, 1]))


def test_progress_reports_every_chunk_of_each_pass(problems):
    problem = problems["planar2r"]
    sampler = Sampler(problem.robot.limits, 2_500, "random", 2, chunk=1_000)
    calls = []
    solve_streaming(problem.robot, sampler, problem.envelopes, Groups.each_joint(problem.robot),
                    "worst-case", np.zeros(2), [lambda a: a.ray(np.ones(2))],
                    progress=lambda stage, done, total: calls.append((stage, done, total)))
    assert calls[:3] == [("screening", 1000, 2500), ("screening", 2000, 2500),
                         ("screening", 2500, 2500)]
    assert calls[3:] == [("verifying", 1000, 2500), ("verifying", 2000, 2500),
                         ("verifying", 2500, 2500)]
