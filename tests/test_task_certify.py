"""A task-space allocation held by an independent computation: the UR5e drilling cell.

`ur5e-drilling` is a 400 x 300 mm panel 150 mm above the base, centred 500 mm out along x,
the tool's z axis straight down and its roll free. Its certified allocation (`--certify`:
the cell searched through its task coordinates) is checked at 1e5 fresh poses of the cell
drawn here (x, y uniform on the panel, roll uniform over the turn, R = Rx(pi) Rz(roll): the
cell as its problem file states it, not through `model.task_cell`), every branch of each from
the UR5e's analytic inverse (`helpers.ur5e_inverse`), each envelope's worst-case
utilisation evaluated by brute force over the 2^6 sign vertices of the joint-error box
(`helpers.brute_force`). No utilisation may exceed 1 + 1e-6 (certification's own
tolerance). The sampled allocation's overrun between the samples is reported, and must be
one: the reason to certify.
"""

import numpy as np
import pytest
from helpers import brute_force, ur5e_fk, ur5e_inverse

from toldesign import load_problem

FRESH = 100_000


def fresh_configurations(count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = 0.5 + 0.4 * (rng.random(count) - 0.5)
    y = 0.3 * (rng.random(count) - 0.5)
    roll = rng.uniform(-np.pi, np.pi, count)
    c, s = np.cos(roll), np.sin(roll)
    T = np.zeros((count, 4, 4))
    # Rx(pi) Rz(roll) = [[c, -s, 0], [-s, -c, 0], [0, 0, -1]]
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, -s, -c
    T[:, 2, 2], T[:, 3, 3] = -1.0, 1.0
    T[:, 0, 3], T[:, 1, 3], T[:, 2, 3] = x, y, 0.15
    branches = ur5e_inverse(T).reshape(-1, 6)
    Q = branches[~np.isnan(branches).any(axis=1)]
    pose = np.repeat(np.arange(count), 8)[~np.isnan(ur5e_inverse(T)).any(axis=2).ravel()]
    assert np.abs(ur5e_fk(Q) - T[pose]).max() < 1e-9  # the branches reach their poses
    return Q


def worst(problem, Q, t):
    """Each envelope's largest utilisation over Q, by brute force over the sign vertices."""
    robot = problem.robot
    out = []
    for envelope in problem.envelopes:
        values = [brute_force(envelope, robot.jacobian(Q[k:k + 50_000], envelope.frame), t)
                  for k in range(0, len(Q), 50_000)]
        out.append(float(np.concatenate(values).max()))
    return out


@pytest.fixture(scope="module")
def certified():
    problem = load_problem("ur5e-drilling")
    return problem, problem.solve(certify=True)


@pytest.mark.slow
def test_the_certified_cell_allocation_holds_at_fresh_poses_of_every_branch(certified):
    problem, solution = certified
    run = solution.certified[0]
    Q = fresh_configurations(FRESH, seed=22)
    assert len(Q) > 7 * FRESH  # nearly every pose of the panel has its eight branches
    certified_worst = worst(problem, Q, run.certified.tolerances)
    sampled_worst = worst(problem, Q, run.sampled.tolerances)
    print(f"\ncertified: worst {certified_worst} at {len(Q):,} fresh configurations;"
          f" sampled: worst {sampled_worst} there, {[f.utilisation for f in run.sampled_overrun]}"
          " found by the search")
    assert max(certified_worst) <= 1 + 1e-6
    # the sampled allocation overruns between its samples: what certification is for
    assert max(sampled_worst) > 1 + 1e-6
    assert max(f.utilisation for f in run.sampled_overrun) > 1 + 1e-6


def test_the_search_stays_in_the_cell(certified):
    """Every configuration the search added reaches a pose of the panel, tool axis down."""
    problem, solution = certified
    added = solution.certified[0].added
    assert len(added)
    T = ur5e_fk(added)
    assert np.all(np.abs(T[:, 0, 3] - 0.5) <= 0.2 + 1e-9)
    assert np.all(np.abs(T[:, 1, 3]) <= 0.15 + 1e-9)
    np.testing.assert_allclose(T[:, 2, 3], 0.15, atol=1e-9)
    np.testing.assert_allclose(T[:, :3, 2], np.tile([0.0, 0.0, -1.0], (len(T), 1)), atol=1e-9)
