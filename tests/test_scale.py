"""Working sets and streaming against the program with every row.

Reference: the convex program over all sampled rows at once (no working set, no
screening), the closed-form ray over all rows, and brute-force vertex enumeration
(tests/helpers.py) over the whole workspace, regenerated here from its documented definition
(`reference_sample`). The working set and the streamed screen only leave out rows that the
final solution satisfies, so their optimum is the all-rows optimum. Rays agree to 1e-8
relative (Clarabel's gap tolerance is 1e-10; `Allocator.ray` itself refuses gaps above 1e-6,
so 1e-6 would check nothing); min-cost totals to 1e-6.
Tolerance vectors of min-cost optima are compared to 1e-4 only: at the optimum the cost is
flat along the boundary, so a displacement d changes it by O(d^2); costs that agree to 1e-9
(as measured here) pin the tolerances only to ~3e-5.
"""

import warnings

import numpy as np
import pytest
from helpers import brute_force, reference_sample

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
    """The paper's robot and Table I cube over 24 000 configurations, in 5 chunks."""
    return _held(problems["benhabib1987"], 24_000, "random", 11, 5_000)


@pytest.fixture(scope="module")
def cube_and_cone(problems):
    """Fig. 10's cube and cone over 4 000 Sobol configurations, in 4 chunks."""
    return _held(problems["benhabib1987-fig10"], 4_000, "sobol", 5, 1_024)


def _regenerated(problem, sampler):
    """The workspace from its definition, checked against the sampler's, and its Jacobians."""
    Q = reference_sample(problem.robot.limits, sampler.count, sampler.method, sampler.seed)
    np.testing.assert_array_equal(sampler.sample(), Q)  # same formula: bit for bit
    return Q, {frame: problem.robot.jacobian(Q, frame) for frame in ("base", "tool")}


def _worst(problem, J, t):
    """Brute-force worst-case utilisation of t over every envelope and configuration."""
    return max(brute_force(e, J[e.frame], t).max() for e in problem.envelopes)


@pytest.mark.parametrize("which", ["cube", "cube_and_cone"])
@pytest.mark.slow
def test_ray_working_set_and_streaming_equal_all_rows(request, which):
    problem, sampler, allocator = request.getfixturevalue(which)
    Q, J = _regenerated(problem, sampler)
    for k in ([1.0, 1.0], [0.1, 1.0], [100.0, 1.0]):
        k = np.array(k)
        closed, _ = allocator.closed_form_ray(k)
        every = allocator.ray(k, working_set=False, cross_check=True)
        working = allocator.ray(k, working_set=True, cross_check=True)
        [(streamed, report)] = solve_streaming(problem.robot, sampler, problem.envelopes,
                                               GROUPS, "worst-case", np.zeros(6),
                                               [lambda a, k=k: a.ray(k, cross_check=True)])
        for result in (every, working, streamed):
            assert abs(result.scale / closed - 1) <= 1e-8
        assert streamed.closed_form_scale == pytest.approx(closed, rel=1e-12)  # exact over all
        assert report.candidates < sampler.count / 20  # the point of screening
        # by brute force over the whole workspace: tight (to 1e-8, as the scale), and tight
        # at the configuration named by its index in the whole workspace
        assert _worst(problem, J, streamed.tolerances) == pytest.approx(1, abs=1e-8)
        e = problem.envelopes[streamed.active.envelope]
        at = J[e.frame][[streamed.active.configuration]]
        assert brute_force(e, at, streamed.tolerances)[0] == pytest.approx(1, abs=1e-8)


@pytest.mark.parametrize("which", ["cube", "cube_and_cone"])
@pytest.mark.slow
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
    # feasible over the whole workspace by brute force, to the 1e-6 the verification allows
    _, J = _regenerated(problem, sampler)
    assert _worst(problem, J, streamed.tolerances) <= 1 + 1e-6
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
    # Against the documented definition (`reference_sample`): default_rng(seed) uniforms,
    # scipy's scrambled Sobol, itertools.product of np.linspace (10^3 = 1000 here). The
    # reference grid is np.linspace(lo, hi, 10), the code's lo + (hi - lo) linspace(0, 1, 10):
    # a few ulps apart on values up to 3 (measured 2.2e-16), so 1e-15 absolute.
    limits = np.array([[0.0, 1.0], [-2.0, 2.0], [0.0, 3.0]])
    whole = workspace.sample(limits, 1000, method, 7)
    parts = np.concatenate([Q for _, Q in workspace.chunks(limits, 1000, method, 7, size=97)])
    np.testing.assert_array_equal(whole, parts)
    np.testing.assert_allclose(whole, reference_sample(limits, 1000, method, 7), rtol=0,
                               atol=1e-15)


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


@pytest.mark.parametrize("method", ["random", "sobol", "grid"])
def test_streamed_chunks_are_made_alone_in_any_order(method):
    """A streamed workspace's chunk k is the documented counter-based draw (random:
    default_rng([seed, k]); Sobol: the scrambled sequence fast-forwarded; grid: its indices),
    the same made alone, in reverse order, as in the one sequential pass; and a workspace
    held in memory is still one default_rng(seed) stream."""
    from scipy.stats import qmc

    limits = np.array([[0.0, 1.0], [-2.0, 2.0], [0.5, 0.7]])
    count, size, seed = 7**3 if method == "grid" else 250_007, 100_000, 11
    sampler = Sampler(limits, count if method != "grid" else 300_000, method, seed, size)
    sequential = dict(sampler.chunks())
    starts = sorted(sequential)
    for start in reversed(starts):
        np.testing.assert_array_equal(sampler.chunk_at(start), sequential[start])
    lo, hi = limits[:, 0], limits[:, 1]
    for start in starts:
        n = len(sequential[start])
        if method == "random":
            unit = np.random.default_rng([seed, start // size]).random((n, 3))
        elif method == "sobol":
            engine = qmc.Sobol(d=3, scramble=True, seed=seed)
            if start:  # scipy refuses to fast-forward by 0
                engine.fast_forward(start)
            with warnings.catch_warnings():  # n is no power of two: fine for a reference
                warnings.simplefilter("ignore", UserWarning)
                unit = engine.random(n)
        else:
            continue  # a grid's points: test_sampler_matches_its_definition
        np.testing.assert_array_equal(sequential[start], lo + (hi - lo) * unit)
    small = Sampler(limits, 1000, "random", seed).sample()
    np.testing.assert_array_equal(small, lo + (hi - lo) * np.random.default_rng(seed).random(
        (1000, 3)))


def test_a_streamed_optimum_names_each_envelope_s_worst_over_the_whole_workspace(problems):
    """The fast check of `_relabel` (the slow min-cost test above covers the optimum's
    value): after verification each envelope's utilisation and its configuration are the
    worst over every configuration of the workspace, not of the screened candidates the
    program saw, and the index is the workspace's. Reference: the vertex brute force over the
    regenerated workspace, the same first-order utilisation evaluated another way (rounding
    of sums of 6 products: 1e-12 relative)."""
    problem = problems["benhabib1987-fig10"]
    sampler = Sampler(problem.robot.limits, 2_000, "sobol", 5, chunk=700)
    [(streamed, report)] = solve_streaming(problem.robot, sampler, problem.envelopes, GROUPS,
                                           "worst-case", np.zeros(6),
                                           [lambda a: min_cost(a, COSTS, NO_BOUNDS)])
    assert report.candidates < sampler.count  # screened: the program saw only some of them
    _, J = _regenerated(problem, sampler)
    assert len(streamed.envelopes) == len(problem.envelopes)
    for shadow in streamed.envelopes:
        e = problem.envelopes[shadow.envelope]
        every = brute_force(e, J[e.frame], streamed.tolerances)  # (2000,)
        assert shadow.utilisation == pytest.approx(every.max(), rel=1e-12)
        assert every[shadow.where.configuration] == pytest.approx(every.max(), rel=1e-12)
    assert streamed.utilisation == pytest.approx(
        max(s.utilisation for s in streamed.envelopes), rel=0)
