"""Continuous-workspace certification against fresh samples and brute force.

Reference: independent checks on configurations the certification never saw (fresh random
samples with other seeds), by brute-force vertex enumeration (tests/helpers.py), and at the
configurations it reports, with Jacobians from finite differences of fk. Sampling can only
under-estimate a maximum, so finding nothing above 1 + 1e-6 on many fresh samples is the
evidence the issue asks for; the bench runs 1e6 of them, the tests 1e5 to 2e5. What certify
guarantees by construction (it returns only once its own search finds nothing above
1 + TOLERANCE, and the search starts from the worst sample) is not re-asserted here.
"""

import numpy as np
import pytest
from helpers import brute_force, fd_jacobian, reference_sample

from toldesign.errors import InputError
from toldesign.model.groups import Groups
from toldesign.synthesis.allocator import Allocator
from toldesign.synthesis.certify import TOLERANCE, certify, worst_in_box
from toldesign.synthesis.inverse import solve_problem

GROUPS = Groups(("prismatic", "revolute"), ((0, 1, 2), (3, 4, 5)))


@pytest.fixture(scope="module")
def fresh(problems):
    robot = problems["benhabib1987"].robot
    return reference_sample(robot.limits, 200_000, "random", seed=20261213)


@pytest.fixture(scope="module")
def puma_fresh(problems):
    """100 000 fresh PUMA 560 configurations (puma560 and puma560-cost share the robot) and
    their Jacobians in both frames."""
    robot = problems["puma560"].robot
    Q = reference_sample(robot.limits, 100_000, "random", seed=778)
    return Q, {frame: robot.jacobian(Q, frame) for frame in ("base", "tool")}


def _in_box(robot, q):
    lo, hi = robot.limits[:, 0], robot.limits[:, 1]
    return bool(np.all((q >= lo) & (q <= hi)))


# misses: whether the 500 samples leave a measurable gap (the cube does, by 0.2-0.4 %; at
# k = 0.01 the cone binds, which 500 samples already pin to ~1e-6)
@pytest.mark.parametrize("name, k, misses", [("benhabib1987", 1.0, True),
                                             ("benhabib1987", 0.1, True),
                                             ("benhabib1987-fig10", 0.01, False)])
def test_certified_tolerances_hold_on_fresh_samples(problems, fresh, name, k, misses):
    problem = problems[name]
    robot = problem.robot
    ray = np.array([k, 1.0])

    def solve(Q):
        return Allocator(robot, Q, problem.envelopes, GROUPS).ray(ray)

    result = certify(robot, problem.configurations, problem.envelopes, "worst-case", solve)
    check = Allocator(robot, fresh, problem.envelopes, GROUPS)
    assert check.utilisation(result.certified.tolerances)[0] <= 1 + TOLERANCE
    assert np.all(result.certified.tolerances <= result.sampled.tolerances)
    if misses:  # the samples alone miss the continuous worst case: fresh samples overrun them
        assert check.utilisation(result.sampled.tolerances)[0] > 1 + 1e-4
        assert max(f.utilisation for f in result.sampled_overrun) > 1 + 1e-4
    # The added configurations are real counterexamples to the sampled tolerances: inside the
    # joint box, and overrun there by brute force on finite-difference Jacobians. Each was
    # found above 1 + TOLERANCE for its round's tolerances, which on a ray are the sampled
    # ones scaled down, so the sampled ones overrun by at least as much; the FD Jacobian is
    # good to ~1e-9 relative (h = 1e-6), hence 1 + TOLERANCE - 1e-8. Measured: 1.0036, 1.0022
    # and 1.0000017 (k = 0.01, where the samples nearly pin the cone).
    assert len(result.added) >= 1 and result.rounds >= 2
    for q in result.added:
        assert _in_box(robot, q)
        overrun = max(brute_force(e, fd_jacobian(robot, q, e.frame), result.sampled.tolerances)[0]
                      for e in problem.envelopes)
        assert overrun > 1 + TOLERANCE - 1e-8


def test_search_beats_fresh_samples(problems, puma_fresh):
    """The search's worst is at least the worst of 100 000 fresh samples (measured 0.36181 vs
    0.35915 for the cube, whose 2000 samples reach 0.35105; 0.0721110 vs 0.0721074 for the
    cone), and it is the utilisation there: brute force on a finite-difference Jacobian at
    the configuration found agrees to 1e-6 (measured 7e-11; FD error ~1e-9)."""
    problem = problems["puma560"]
    robot = problem.robot
    t = np.full(6, 1e-4)
    Q, J = puma_fresh
    for i, envelope in enumerate(problem.envelopes):
        found = worst_in_box(robot, problem.configurations, envelope, i, t, "worst-case",
                             np.random.default_rng(0))
        fresh_max = brute_force(envelope, J[envelope.frame], t).max()
        assert found.utilisation >= fresh_max * (1 - 1e-9)
        assert _in_box(robot, found.configuration)
        at = brute_force(envelope, fd_jacobian(robot, found.configuration, envelope.frame), t)
        assert found.utilisation == pytest.approx(at[0], rel=1e-6)


@pytest.mark.slow
def test_certify_through_the_problem_api(problems, puma_fresh):
    """The certified min-cost tolerances hold on 100 000 fresh samples by brute force
    (measured 0.9886) where the sampled ones overrun (1.0423): the certification matters."""
    problem = problems["puma560-cost"]
    [run] = solve_problem(problem, certify=True).certified
    assert run.certified.total_cost >= run.sampled.total_cost  # more rows cost more
    _, J = puma_fresh

    def worst(t):
        return max(brute_force(e, J[e.frame], t).max() for e in problem.envelopes)

    assert worst(run.certified.tolerances) <= 1 + TOLERANCE
    assert worst(run.sampled.tolerances) > 1 + 1e-2


def test_certify_refuses_statistical_and_streamed(problems):
    with pytest.raises(InputError, match="semantics"):
        solve_problem(problems["benhabib1987"], "statistical", certify=True)
    with pytest.raises(InputError, match="^certify: "):
        solve_problem(problems["benhabib1987"].with_samples(300_000), certify=True)
