"""The exact Euclidean worst case beyond enumeration, and validation beyond 12 contributors.

`model.semantics.worst_vertex` enumerates the sign vertices up to 13 contributors
(ENUMERATED) and, beyond, finds max_s ||A diag(s) t|| by branch and bound. References,
written here and independent of the code under test:

- brute force: every one of the 2**(n-1) sign vectors with s_0 = +1 (s and -s give the same
  norm), the sum split as a + b over the first and the last columns so that n = 20 stays
  affordable (2**10 x 2**9 sums, not a 2**19 x 20 sign matrix);
- beyond brute force (n = 40, 64): lower bounds, 20 000 random sign vectors and the greedy
  start written out here (s = sign(C^T u), u the top left singular vector, then s <-
  sign(C^T C s) while that helps), and upper bounds, the sum of the column norms and
  || |C| 1 || (the abs-bound);
- validation: `robot.fk` at each joint error, the position error measured here.

Tolerances. The norms are sums of at most 64 terms in double precision, summed in different
orders by the code and by the references. The maximum is at least the largest column's norm
(||c_0 + r|| or ||c_0 - r|| is >= ||c_0||), so each sum's rounding, <= n u sum_j ||c_j||
<= n^2 u max (u = 1.1e-16, the unit roundoff), is <= 4.5e-13 relative at n = 64 (4.4e-14
at n = 20): 1e-12 relative throughout (measured: <= 4.5e-16 at every n here).
"""

import itertools
import math
import types

import numpy as np
import pytest

import toldesign as td
from toldesign.analysis import validate as validation
from toldesign.errors import InputError
from toldesign.kinematics.robot import Geometric
from toldesign.model import semantics
from toldesign.model.semantics import ENUMERATED, WorstCase, worst_vertex

RTOL = 1e-12  # see the module docstring: <= n^2 eps of rounding, n <= 64


def brute_force(C):
    """max over s in {-1, 1}^n, s_0 = +1, of ||C s|| for C (r, n): every sign vector (of the
    columns that are not zero: the others add nothing to any sum)."""
    C = C[:, np.any(C != 0, axis=0)]
    r, n = C.shape
    half = n // 2
    heads = np.array([(1.0, *s) for s in itertools.product((1.0, -1.0), repeat=half - 1)])
    tails = np.array(list(itertools.product((1.0, -1.0), repeat=n - half)))
    a = heads @ C[:, :half].T  # (2**(half-1), r)
    b = tails @ C[:, half:].T  # (2**(n-half), r)
    return float(np.sqrt(((a[:, None, :] + b[None, :, :]) ** 2).sum(axis=-1).max()))


def attained(A, t, signs):
    """||A diag(s) t|| for each configuration: (M,)."""
    return np.linalg.norm(np.einsum("mrj,mj->mr", A, signs * t), axis=1)


def degenerate(kind, n, rng, count=3):
    """(count, 3, n) scaled rows of one degenerate family (t = 1 unless said otherwise)."""
    if kind == "random":
        return rng.normal(size=(count, 3, n)) * rng.uniform(0.1, 2.0, (count, 1, n))
    if kind == "parallel":  # one direction, norms of both signs
        u = rng.normal(size=(count, 3, 1))
        return u * rng.uniform(-2.0, 2.0, (count, 1, n))
    if kind == "anti-parallel":  # +-c pairs, plus a few others
        base = rng.normal(size=(count, 3, n // 2))
        A = np.concatenate([base, -base], axis=2)
        return np.concatenate([A, rng.normal(size=(count, 3, n - A.shape[2]))], axis=2)
    if kind == "coplanar":  # every column in one plane (rank 2), many of them nearly parallel
        basis = rng.normal(size=(count, 3, 2))
        angles = np.sort(rng.uniform(0, np.pi, (count, n)), axis=1)
        return np.einsum("mri,min->mrn", basis, np.stack([np.cos(angles), np.sin(angles)], 1))
    if kind == "regular":  # the plane's directions evenly spaced: many exact ties
        angles = np.pi * np.arange(n) / n
        plane = np.stack([np.cos(angles), np.sin(angles), np.zeros(n)])
        return np.broadcast_to(plane, (count, 3, n)).copy()
    if kind == "zero":  # three more columns, zero everywhere; two others zero at one
        A = rng.normal(size=(count, 3, n + 3))
        A[:, :, [2, 9, 15]] = 0.0
        A[0, :, [0, 5]] = 0.0
        return A
    if kind == "duplicated":  # each column four times
        return np.repeat(rng.normal(size=(count, 3, math.ceil(n / 4))), 4, axis=2)[:, :, :n]
    if kind == "rank 1":
        return np.einsum("mr,mn->mrn", rng.normal(size=(count, 3)), rng.normal(size=(count, n)))
    if kind == "rank 2":
        return np.einsum("mri,min->mrn", rng.normal(size=(count, 3, 2)),
                         rng.normal(size=(count, 2, n)))
    if kind == "dynamic range":  # norms from 1e-12 to 1: signs below rounding still exact
        return rng.normal(size=(count, 3, n)) * 10.0 ** rng.uniform(-12, 0, (count, 1, n))
    if kind == "two rows":  # a cone: two rows only
        return rng.normal(size=(count, 2, n))
    raise ValueError(kind)


KINDS = ["random", "parallel", "anti-parallel", "coplanar", "regular", "zero", "duplicated",
         "rank 1", "rank 2", "dynamic range", "two rows"]


@pytest.fixture
def no_enumeration(monkeypatch):
    """Beyond ENUMERATED contributors nothing may enumerate the sign vertices: the search
    must."""
    def refuse(count):
        raise AssertionError(f"enumerated {count} joints' sign vertices")

    monkeypatch.setattr(semantics, "sign_vertices", refuse)


@pytest.mark.parametrize("n, kind", [(n, kind) for n in (17, 18, 19, 20) for kind in KINDS]
                         + [(n, kind) for n in (14, 15, 16)
                            for kind in ("random", "coplanar", "rank 2", "regular")])
@pytest.mark.slow
def test_search_matches_brute_force(no_enumeration, kind, n):
    rng = np.random.default_rng([n, KINDS.index(kind)])
    A = degenerate(kind, n, rng)
    t = rng.uniform(0.5, 2.0, A.shape[2])
    active = np.any(A != 0, axis=(0, 1)).sum()
    assert active > ENUMERATED  # the search, not enumeration, is what is tested
    norms, signs = worst_vertex(A, t)
    expected = [brute_force(a * t) for a in A]
    np.testing.assert_allclose(norms, expected, rtol=RTOL, atol=0)
    assert set(np.unique(signs)) <= {-1.0, 1.0}
    np.testing.assert_allclose(attained(A, t, signs), norms, rtol=RTOL, atol=0)
    if kind == "zero":  # the joints that add nothing keep +1
        assert np.all(signs[:, [2, 9, 15]] == 1.0)


def test_zero_tolerances_take_no_sign(no_enumeration):
    # 20 columns, 3 of them with t_j = 0: 17 contributors, searched; those three stay +1
    rng = np.random.default_rng(3)
    A = rng.normal(size=(2, 3, 20))
    t = rng.uniform(0.5, 2.0, 20)
    t[[1, 7, 12]] = 0.0
    norms, signs = worst_vertex(A, t)
    np.testing.assert_allclose(norms, [brute_force(a[:, t > 0] * t[t > 0]) for a in A],
                               rtol=RTOL, atol=0)
    assert np.all(signs[:, [1, 7, 12]] == 1.0)


def greedy(C):
    """The greedy start written out: s = sign(C^T u), then s <- sign(C^T C s) while it helps."""
    u = np.linalg.svd(C)[0][:, 0]
    s = np.where(C.T @ u >= 0, 1.0, -1.0)
    while True:
        step = np.where(C.T @ (C @ s) >= 0, 1.0, -1.0)
        if np.linalg.norm(C @ step) <= np.linalg.norm(C @ s):
            return float(np.linalg.norm(C @ s))
        s = step


@pytest.mark.parametrize("n", [40, 64])
@pytest.mark.parametrize("kind", ["random", "coplanar", "dynamic range", "duplicated"])
def test_search_between_bounds_beyond_brute_force(no_enumeration, kind, n):
    # Both sides can fail: an answer below a sign vector tried here is not the maximum, one
    # above the sum of the norms (or || |C| 1 ||, >= ||C s|| for every s) is no sign vector's
    rng = np.random.default_rng([n, len(kind)])
    A = degenerate(kind, n, rng, count=2)
    t = rng.uniform(0.5, 2.0, n)
    norms, signs = worst_vertex(A, t)
    np.testing.assert_allclose(attained(A, t, signs), norms, rtol=RTOL, atol=0)
    for a, norm in zip(A, norms, strict=True):
        C = a * t
        random_signs = rng.choice((-1.0, 1.0), (20_000, n))
        lower = max(float(np.linalg.norm(random_signs @ C.T, axis=1).max()), greedy(C))
        upper = min(float(np.linalg.norm(C, axis=0).sum()),
                    float(np.linalg.norm(np.abs(C).sum(axis=1))))
        assert lower * (1 - RTOL) <= norm <= upper * (1 + RTOL), (lower, norm, upper)


def test_more_than_64_contributors_are_refused():
    A = np.ones((1, 3, 65))
    with pytest.raises(InputError, match="at most 64"):
        worst_vertex(A, np.ones(65))


def test_sphere_utilisation_with_20_contributors_is_the_brute_force(no_enumeration):
    # Envelope.utilisation(s) under worst-case semantics goes through the search beyond 16:
    # one and two tolerance vectors at once, against every sign vector
    rng = np.random.default_rng(20)
    sphere = td.sphere("1 mm")
    A = rng.normal(size=(4, 3, 20)) * 1e3  # scaled rows: J / 1 mm
    T = rng.uniform(1e-5, 1e-4, (2, 20))
    expected = np.array([[brute_force(a * t) for t in T] for a in A])  # (M, D)
    value, row = sphere.utilisation(A, T[0], WorstCase())
    np.testing.assert_allclose(value, expected[:, 0], rtol=RTOL, atol=0)
    assert np.all(row == -1)
    values, _ = sphere.utilisations(A, T, WorstCase())
    np.testing.assert_allclose(values, expected, rtol=RTOL, atol=0)
    # the smooth piece that certify follows is that worst vertex: same norm
    rows, S = WorstCase().smooth_piece(sphere, A[0], T[0])
    assert rows == [0, 1, 2] and S.shape == (3, 20)
    np.testing.assert_allclose(np.linalg.norm((S * A[0]) @ T[0]), expected[0, 0], rtol=RTOL)


def test_programs_refuse_euclidean_pieces_beyond_16_naming_the_envelope():
    sphere = td.sphere("1 mm")
    with pytest.raises(InputError, match=r"programs \(solve, domain\).*16 contributors.*"
                                         r"analyze and validate") as caught:
        WorstCase().pieces(sphere, np.ones((1, 3, 17)))
    assert caught.value.field == "envelopes"
    assert sphere.label in caught.value.message
    assert WorstCase().pieces(sphere, np.ones((1, 3, 16))).shape == (1, 2**15, 3, 16)
    # per-component envelopes have one piece per row, at any count
    assert WorstCase().pieces(td.prism("1 mm"), np.ones((1, 3, 40))).shape == (1, 3, 1, 40)


# ---------------------------------------------------------------------------------------------
# Validation: a 7-joint arm with geometric contributors

DEG = math.pi / 180
ARM = [(0.0, -90 * DEG, 0.34, 0.0), (0.0, 90 * DEG, 0.0, 0.0), (0.0, 90 * DEG, 0.4, 0.0),
       (0.0, -90 * DEG, 0.0, 0.0), (0.0, -90 * DEG, 0.4, 0.0), (0.0, 90 * DEG, 0.0, 0.0),
       (0.0, 0.0, 0.126, 0.0)]  # a 7R arm (iiwa-like) as a standard DH table
JOINTS = [td.revolute(f"q{i + 1}", -170 * DEG, 170 * DEG) for i in range(7)]
SIX = [Geometric("q2", "a"), Geometric("q3", "d"), Geometric("q4", "a"), Geometric("q5", "d"),
       Geometric("q6", "a"), Geometric("q7", "d")]
TEN = SIX + [Geometric("q1", "d"), Geometric("q2", "alpha"), Geometric("q4", "alpha"),
             Geometric("q6", "alpha")]
RADIUS, HALF = 1e-3, 1e-3  # the sphere (base frame) and the cube (tool frame) in m


def arm(geometric):
    return td.Robot.from_dh(JOINTS, ARM, tool=[0.0, 0.0, 0.1], geometric=geometric,
                            name="arm7")


def configurations(robot, count, seed):
    Q = np.zeros((count, robot.dof))  # the contributors held at 0
    Q[:, :7] = np.random.default_rng(seed).uniform(-2.0, 2.0, (count, 7))
    return Q


def measured(robot, q, dQ):
    """Per joint error dQ (K, N) at q, the sphere's and the cube's utilisations, from fk:
    ||p(q + dq) - p(q)|| / R in the base frame, max |R(q)^T (p(q + dq) - p(q))| / c."""
    desired = robot.fk(q[None])[0]
    actual = robot.fk(q + dQ)
    dp = actual[:, :3, 3] - desired[:3, 3]
    return np.linalg.norm(dp, axis=1) / RADIUS, np.abs(dp @ desired[:3, :3]).max(axis=1) / HALF


ENVELOPES = [td.sphere(RADIUS, "base"), td.prism(HALF, "tool")]


@pytest.mark.parametrize(("geometric", "count"), [(SIX, 4), (TEN[:9], 2)])
def test_validation_up_to_16_contributors_tries_every_vertex(geometric, count):
    # 7 joints and 6 link parameters (2**13 = 8192 vertices), or 9 (2**16 = 65536, the most):
    # every vertex, against an fk loop over all of them here. The same fk values at the same
    # joint errors: rounding of the norm alone, 1e-12 (measured: identical).
    robot = arm(geometric)
    Q = configurations(robot, count, seed=1)
    n = robot.dof
    t = np.array([2e-4] * 7 + [2e-5] * (n - 7))
    results = validation.validate(robot, Q, ENVELOPES, t)
    vertices = np.array(list(itertools.product((1.0, -1.0), repeat=n))) * t  # (2**n, n)
    worst = np.max([measured(robot, q, vertices) for q in Q], axis=(0, 2))  # per envelope
    for result, expected in zip(results, worst, strict=True):
        assert result.vertices == 2**n and result.every_vertex
        np.testing.assert_allclose(result.nonlinear, expected, rtol=RTOL)
        assert result.at_vertex and np.all(np.abs(result.dq) == t)
        assert 0.1 < result.nonlinear < 1  # not vacuous


def test_a_configurations_vertices_split_across_batches(monkeypatch):
    # 8192 vertices in batches of 1000 fk evaluations: the same answer as in one batch
    robot = arm(SIX)
    Q = configurations(robot, 3, seed=2)
    t = np.array([2e-4] * 7 + [2e-5] * 6)
    whole = validation.validate(robot, Q, ENVELOPES, t, uniform_samples=7, seed=3)
    monkeypatch.setattr(validation, "EVALUATIONS", 1000)
    split = validation.validate(robot, Q, ENVELOPES, t, uniform_samples=7, seed=3)
    for a, b in zip(whole, split, strict=True):
        assert (a.nonlinear, a.configuration_index, a.at_vertex, a.vertex_utilisation,
                a.uniform_utilisation) == (b.nonlinear, b.configuration_index, b.at_vertex,
                                           b.vertex_utilisation, b.uniform_utilisation)
        np.testing.assert_array_equal(a.dq, b.dq)


def test_validation_of_17_contributors_tries_the_first_order_worst_vertices():
    # Beyond 16: at each configuration, the sphere's exact linearised worst vertex +-s (brute
    # force over 2**16 sign vectors here) and the cube's +-sign(row i) for its three rows,
    # 8 joint errors each, all measured by fk here; validate must find the same maximum
    # (same fk at the same joint errors: 1e-12) and say that not every vertex was tried.
    robot = arm(TEN)
    Q = configurations(robot, 3, seed=4)
    t = np.array([2e-4] * 7 + [2e-5] * 6 + [1e-5] + [5e-5] * 3)
    assert np.count_nonzero(t) == 17
    results = validation.validate(robot, Q, ENVELOPES, t, uniform_samples=5, seed=5)
    worst = np.full(2, -np.inf)
    for q in Q:
        rows = robot.jacobian(q[None], "base")[0, :3] / RADIUS
        tool = robot.jacobian(q[None], "tool")[0, :3] / HALF
        s = sphere_worst_signs(rows * t)
        signs = np.vstack([s, np.where(tool >= 0, 1.0, -1.0)])
        dQ = np.vstack([signs, -signs]) * t
        worst = np.maximum(worst, [u.max() for u in measured(robot, q, dQ)])
    for result, expected in zip(results, worst, strict=True):
        assert result.vertices == 8 and not result.every_vertex
        assert result.at_vertex  # the uniform draws are inside the box: smaller, to first order
        np.testing.assert_allclose(result.nonlinear, expected, rtol=RTOL)
        assert math.isfinite(result.uniform_utilisation)
    problem = td.Problem(robot, td.Workspace.listed(Q), ENVELOPES)
    notes = problem.validate(dict(zip(robot.joint_names, t, strict=True))).notes
    assert any("more than 16 nonzero tolerances" in note and "8 of the sign vertices" in note
               for note in notes)


def sphere_worst_signs(C):
    """The sign vector (s_0 = +1) of brute_force's maximum, for C (3, n)."""
    n = C.shape[1]
    signs = np.array([(1.0, *s) for s in itertools.product((1.0, -1.0), repeat=n - 1)])
    return signs[int(np.argmax(np.linalg.norm(signs @ C.T, axis=1)))]


def test_more_than_64_nonzero_tolerances_are_refused_clearly():
    # no robot has more than 64 joints, so a stand-in: refused before any kinematics
    robot = types.SimpleNamespace(dof=65)
    with pytest.raises(InputError, match="65 joints with nonzero tolerance; validate takes at "
                                         "most 64"):
        validation.validate(robot, np.zeros((1, 65)), ENVELOPES, np.full(65, 1e-4))


def test_a_search_that_does_not_settle_is_refused_not_left_running(no_enumeration):
    """Columns evenly spread over a plane prune least: at n = 56 they need 4.3e5 nodes, over
    the budget, and the error says what to do; at n = 40 they settle, exactly (the maximum
    of ||sum_j s_j c_j|| over a regular fan of unit vectors in closed form: the sum of the
    half of them within 90 deg of a direction, |sum_j e^{i theta_j}| over that half,
    1 / sin(pi / 2n) for n directions over pi)."""
    def fan(n):
        a = np.linspace(0, np.pi, n, endpoint=False)
        return np.stack([np.cos(a), np.sin(a), np.zeros(n)])[None]

    with pytest.raises(InputError, match="did not settle"):
        worst_vertex(fan(56), np.ones(56))
    norms, _ = worst_vertex(fan(40), np.ones(40))
    assert norms[0] == pytest.approx(1 / np.sin(np.pi / 80), rel=1e-12)
