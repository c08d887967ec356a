"""Continuous-workspace certification against fresh samples.

Reference: an independent check of the certified tolerances on configurations the
certification never saw (fresh random samples with another seed). Sampling can only
under-estimate a maximum, so finding nothing above 1 + 1e-6 on many fresh samples is the
evidence the issue asks for; the bench runs 1e6 of them, the test 2e5.
"""

import numpy as np
import pytest

from toldesign.errors import InputError
from toldesign.kinematics import workspace
from toldesign.model.groups import Groups
from toldesign.synthesis.allocator import Allocator
from toldesign.synthesis.certify import TOLERANCE, certify, worst_in_box
from toldesign.synthesis.inverse import solve_problem

GROUPS = Groups(("prismatic", "revolute"), ((0, 1, 2), (3, 4, 5)))


@pytest.fixture(scope="module")
def fresh(problems):
    robot = problems["benhabib1987"].robot
    return workspace.sample(robot.limits, 200_000, "random", seed=20261213)


# misses: whether the 500 samples leave a measurable gap (the cube does, by 0.2-0.4 %; at
# k = 0.01 the cone binds, which 500 samples already pin to ~1e-6)
@pytest.mark.parametrize("name, k, misses", [("benhabib1987", 1.0, True),
                                             ("benhabib1987", 0.1, True),
                                             ("benhabib1987-fig10", 0.01, False)])
def test_certified_tolerances_hold_on_fresh_samples(problems, fresh, name, k, misses):
    problem = problems[name]
    ray = np.array([k, 1.0])

    def solve(Q):
        return Allocator(problem.robot, Q, problem.envelopes, GROUPS).ray(ray)

    result = certify(problem.robot, problem.configurations, problem.envelopes, "worst-case",
                     solve)
    check = Allocator(problem.robot, fresh, problem.envelopes, GROUPS)
    assert check.utilisation(result.certified.tolerances)[0] <= 1 + TOLERANCE
    assert np.all(result.certified.tolerances <= result.sampled.tolerances)
    if misses:  # the samples alone miss the continuous worst case: fresh samples overrun them
        assert check.utilisation(result.sampled.tolerances)[0] > 1 + 1e-4
        assert max(f.utilisation for f in result.sampled_overrun) > 1 + 1e-4
    assert max(f.utilisation for f in result.certified_worst) <= 1 + TOLERANCE
    assert len(result.added) >= 1 and result.rounds >= 2
    lo, hi = problem.robot.limits[:, 0], problem.robot.limits[:, 1]
    assert np.all((result.added >= lo - 1e-12) & (result.added <= hi + 1e-12))


def test_search_finds_at_least_the_worst_sample(problems):
    """The search starts from the worst samples and only climbs: never below them."""
    problem = problems["puma560"]
    t = np.full(6, 1e-4)
    Q = problem.configurations
    for i, envelope in enumerate(problem.envelopes):
        A = envelope.scaled_rows(problem.robot.jacobian(Q, envelope.frame))
        sampled = envelope.utilisation(A, t)[0].max()
        found = worst_in_box(problem.robot, Q, envelope, i, t, "worst-case",
                             np.random.default_rng(0))
        assert found.utilisation >= sampled
        direct = envelope.utilisation(envelope.scaled_rows(problem.robot.jacobian(
            found.configuration[None], envelope.frame)), t)[0][0]
        assert found.utilisation == pytest.approx(direct, rel=1e-12)


def test_certify_through_the_problem_api(problems):
    solution = solve_problem(problems["puma560-cost"], certify=True)
    [run] = solution.certified
    assert run.certified.total_cost >= run.sampled.total_cost  # more rows cost more
    assert max(f.utilisation for f in run.certified_worst) <= 1 + TOLERANCE


def test_certify_refuses_statistical_and_streamed(problems):
    with pytest.raises(InputError, match="semantics"):
        solve_problem(problems["benhabib1987"], "statistical", certify=True)
    with pytest.raises(InputError, match="^certify: "):
        solve_problem(problems["benhabib1987"].with_samples(300_000), certify=True)
