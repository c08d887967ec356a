"""Nonlinear validation (exact kinematics) against closed forms and the linearised analysis.

References: scipy's Rotation for the matrix log; poses built from known errors (a fake robot
whose fk is written out here) for the error measures and frames; exact linearity of the
gantry's prismatic joints; and Taylor's theorem, by which the nonlinear error of a design at
linearised utilisation 1 differs from the linearised one by O(t) relatively.
"""

import numpy as np
import pytest
from helpers import brute_force
from scipy.spatial.transform import Rotation

from toldesign.analysis.validate import (
    SMALL_ANGLE,
    box_vertices,
    nonlinear_utilisation,
    rotation_vector,
    validate,
)
from toldesign.kinematics import workspace
from toldesign.model import envelopes as env

# |nonlinear / linear - 1| <= C max(t) at linearised utilisation 1. The second-order Taylor
# term of fk, (1/2) dq^T H dq, against the first-order J dq: the curvature H is made of the
# same lever arms as J (a revolute pair turns a lever arm through both angles; a prismatic
# joint adds none of its own), so per row |H dq dq| / |J dq| <= sum_j t_j * |H| / |J| with
# |H| / |J| ~ 1 at the peak, and the 1/2 leaves (N / 2) max(t) = 3 max(t) for six joints.
# Measured: at most 0.16 max(t) in the cases below (0.29 for other tolerance directions, Stanford
# sphere), so C = 3 has a margin of 10 or more.
C = 3.0


def test_rotation_vector_matches_scipy():
    # scipy goes through a quaternion (Shepperd's method), an independent route. Errors are
    # rounding only (measured <= 1e-15 absolute, <= 5e-16 relative to the angle), so 1e-12
    # both absolute and relative to the angle: the relative check is what tests tiny angles.
    rng = np.random.default_rng(11)
    angles = [0.0, 1e-12, 1e-9, 1e-6, SMALL_ANGLE * (1 - 1e-3), SMALL_ANGLE * (1 + 1e-3), 1e-2,
              0.5, np.pi / 2 - 1e-9, np.pi / 2, np.pi / 2 + 1e-9, 2.5, np.pi - 1e-6]
    axes = rng.normal(size=(len(angles), 200, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    rotvecs = np.concatenate([(axes * np.array(angles)[:, None, None]).reshape(-1, 3),
                              Rotation.random(1000, random_state=12).as_rotvec()])
    R = Rotation.from_rotvec(rotvecs).as_matrix()
    ours = rotation_vector(R)
    reference = Rotation.from_matrix(R).as_rotvec()
    np.testing.assert_allclose(ours, reference, rtol=0, atol=1e-12)
    angle = np.linalg.norm(reference, axis=1)
    relative = np.linalg.norm(ours - reference, axis=1) / np.where(angle > 0, angle, 1.0)
    assert relative.max() <= 1e-12
    assert np.all(rotation_vector(np.eye(3)) == 0)  # exact at the identity, no 0/0
    # batched over any leading shape
    np.testing.assert_allclose(rotation_vector(R.reshape(-1, 2, 3, 3)).reshape(-1, 3), ours,
                               rtol=0, atol=0)


class PoseRobot:
    """fk(q) = T0 [exp(q[3:]^), q[:3]]: at q[3:] = 0 a joint error dq gives the tool-frame
    translation dq[:3] and the tool-frame rotation vector dq[3:] exactly, by construction."""

    dof = 6

    def __init__(self, seed):
        rng = np.random.default_rng(seed)
        self.R0 = Rotation.random(random_state=seed).as_matrix()
        self.p0 = rng.normal(size=3)

    def fk(self, Q):
        Q = np.atleast_2d(Q)
        T = np.zeros((len(Q), 4, 4))
        T[:, :3, :3] = self.R0 @ Rotation.from_rotvec(Q[:, 3:]).as_matrix()
        T[:, :3, 3] = self.p0 + Q[:, :3] @ self.R0.T
        T[:, 3, 3] = 1.0
        return T


def test_error_measures_on_poses_with_known_errors():
    # Large errors (up to 0.8 rad), so any linearisation or frame slip would show: the exact
    # answers are the tool-frame dq itself, R0 dq in the base frame (R0 [exp(w^)] R0^T is the
    # rotation exp((R0 w)^)), and for the tilt of a tool axis a under a rotation theta about
    # k, cos(tilt) = cos(theta) + (1 - cos(theta)) (k . a)^2. Rounding only: rotation
    # vectors to 1e-12 relative; positions are differences p(q + dq) - p(q) of coordinates up
    # to 3.3 m, rounded to a few eps |p| ~ 2e-15 m, i.e. ~4e-12 of the 0.5 mm limit: 1e-11
    # absolute; the reference tilt goes through arccos, 1 / sin(tilt) ~ 100 times eps / tilt
    # (tilts 0.01..0.8 rad): 1e-11 relative. Measured: 1e-12, 1e-13.
    robot = PoseRobot(5)
    rng = np.random.default_rng(6)
    M, K = 20, 30
    Q = np.concatenate([rng.normal(size=(M, 3)), np.zeros((M, 3))], axis=1)
    dQ = np.concatenate([rng.uniform(-1e-3, 1e-3, (M, K, 3)), rng.uniform(-0.8, 0.8, (M, K, 3))],
                        axis=2) / np.sqrt(3)
    c, alpha = np.array([1e-3, 2e-3, 0.5e-3]), 0.1
    envelopes = [env.prism(c, "tool"), env.prism(c, "base"), env.sphere(1e-3, "base"),
                 env.pyramid("z", (0.2, 0.3)), env.triangle("y", 0.4),
                 env.Envelope("rotation", "base", (3, 4, 5), (0.1, 0.2, 0.3), False)]
    envelopes += [env.cone(axis, alpha) for axis in "xyz"]
    values = nonlinear_utilisation(robot, Q, dQ, envelopes)
    dp, w = dQ[..., :3], dQ[..., 3:]
    theta = np.linalg.norm(w, axis=-1)
    expected = [
        (np.abs(dp) / c).max(axis=-1),
        (np.abs(dp @ robot.R0.T) / c).max(axis=-1),
        np.linalg.norm(dp, axis=-1) / 1e-3,
        np.maximum(np.abs(w[..., 0]) / 0.2, np.abs(w[..., 1]) / 0.3),
        np.abs(w[..., 1]) / 0.4,
        (np.abs(w @ robot.R0.T) / np.array([0.1, 0.2, 0.3])).max(axis=-1),
    ]
    for axis in range(3):
        cos_tilt = np.cos(theta) + (1 - np.cos(theta)) * (w[..., axis] / theta) ** 2
        expected.append(np.arccos(np.clip(cos_tilt, -1, 1)) / alpha)
    for envelope, got, want in zip(envelopes, values, expected, strict=True):
        assert got.shape == (M, K)
        position = envelope.rows[0] < 3
        np.testing.assert_allclose(got, want, rtol=1e-11 if envelope.kind == "cone" else 1e-12,
                                   atol=1e-11 if position else 0, err_msg=envelope.label)


def test_box_vertices():
    # every sign vector (both s and -s: the nonlinear error is not odd), exact joints skipped
    vertices = box_vertices([1e-3, 0.0, 2e-3])
    assert vertices.shape == (4, 3) and np.all(vertices[:, 1] == 0)
    assert {tuple(v) for v in vertices} == {(a, 0.0, b) for a in (1e-3, -1e-3)
                                            for b in (2e-3, -2e-3)}
    np.testing.assert_array_equal(box_vertices(np.zeros(4)), np.zeros((1, 4)))


def _scaled_to_utilisation_one(robot, Q, envelope, seed):
    """A random direction of tolerances, scaled so that the linearised worst case is exactly
    1 by brute-force vertex enumeration (not by the code under test)."""
    t0 = np.random.default_rng(seed).uniform(0.3, 1.0, robot.dof)
    return t0 / brute_force(envelope, robot.jacobian(Q, envelope.frame), t0).max()


CASES = [("benhabib1987", 0), ("puma560", 0), ("puma560", 1), ("stanford", 0), ("stanford", 1),
         ("stanford", 2)]


@pytest.mark.parametrize(("name", "which"), CASES)
def test_small_tolerances_agree_with_linearisation_to_first_order(problems, name, which):
    # t from 1.6e-4 to 8.6e-3 (m or rad): linearised utilisation 1 for each envelope alone
    problem = problems[name]
    robot, envelope = problem.robot, problem.envelopes[which]
    Q = problem.configurations[:500]
    t = _scaled_to_utilisation_one(robot, Q, envelope, seed=which + 1)
    full, half = (validate(robot, Q, [envelope], s)[0] for s in (t, t / 2))
    # the linearised worst case is the brute-force one (rounding only), homogeneous in t
    np.testing.assert_allclose(full.linear, 1.0, rtol=1e-12)
    np.testing.assert_allclose(half.linear, 0.5, rtol=1e-12)
    difference, half_difference = full.ratio - 1, half.ratio - 1
    assert abs(difference) <= C * t.max(), (difference, t.max())
    assert abs(half_difference) <= C * t.max() / 2
    # The difference is the second-order term over the first: linear in t, so halving t halves
    # it, up to the next order (measured ratios 0.500..0.506 over these cases).
    assert 0.3 <= half_difference / difference <= 0.7, (difference, half_difference)


def test_prismatic_errors_of_the_gantry_are_exactly_linear(problems):
    # p = (q1, q2, q3) + R(q4, q5, q6) tool: errors on q1..q3 alone move the tool point by dq
    # exactly and do not rotate it, so the exact and linearised errors agree up to rounding
    # (errors ~1e-3 m computed as differences of positions ~1 m: ~1e-16 / 1e-3 relative).
    problem = problems["benhabib1987"]
    robot, Q, envelopes = problem.robot, problem.configurations, problem.envelopes
    t = np.array([0.3e-3, 0.5e-3, 0.7e-3, 0, 0, 0])
    vertices = box_vertices(t)
    values = nonlinear_utilisation(robot, Q, np.broadcast_to(vertices, (len(Q), 8, 6)),
                                   envelopes)[0]
    J = robot.jacobian(Q, "tool")
    linear_at_vertices = (np.abs(J[:, :3] @ vertices.T) / 1e-3).max(axis=1)  # (M, 8)
    np.testing.assert_allclose(values, linear_at_vertices, rtol=1e-12, atol=0)
    (result,) = validate(robot, Q, envelopes, t, uniform_samples=10)
    np.testing.assert_allclose(result.nonlinear, result.linear, rtol=1e-12)
    assert result.linear > 0.5  # not vacuous


@pytest.mark.parametrize("name", ["benhabib1987", "puma560"])
def test_worst_case_is_at_a_sign_vertex(problems, name):
    # The linearised prism utilisation is convex in dq, so its maximum over the box is at a
    # vertex; the exact one differs from it by <= C max(t) relatively (at utilisation ~1), so
    # the uniform samples cannot beat the vertices by more than twice that.
    problem = problems[name]
    robot, Q = problem.robot, problem.configurations[:300]
    prism = problem.envelopes[0]
    t = _scaled_to_utilisation_one(robot, Q, prism, seed=3)
    (result,) = validate(robot, Q, [prism], t, uniform_samples=300, seed=4)
    assert result.at_vertex  # the reported worst dq is a vertex ...
    assert result.uniform_utilisation < result.vertex_utilisation  # ... 0.90..0.91 vs 1
    assert result.uniform_utilisation > 0.8  # the samples did reach near the boundary


def test_chunks_do_not_change_the_result(problems):
    # Uniform samples are drawn configuration by configuration from one stream
    problem = problems["stanford"]
    robot, Q = problem.robot, problem.configurations[:50]
    t = np.full(robot.dof, 1e-3)
    whole = validate(robot, Q, problem.envelopes, t, uniform_samples=5, seed=8)
    pieces = validate(robot, Q, problem.envelopes, t, uniform_samples=5, seed=8, chunk=7)
    for a, b in zip(whole, pieces, strict=True):
        assert (a.nonlinear, a.configuration_index, a.linear) == (b.nonlinear,
                                                                   b.configuration_index, b.linear)
        np.testing.assert_array_equal(a.dq, b.dq)


@pytest.mark.slow
def test_table_one_k01_overruns_the_cube_in_the_exact_kinematics(problems):
    # Table I as printed at k = 0.1: dq_P = 0.42 mm on q1..q3, dq_R = 4.2 mrad on q4..q6. The
    # README's linearised worst case over 400,000 configurations is 1.317; on 20,000 the exact
    # kinematics give the same to 1e-5 (measured 1.31659 vs 1.31658 at seed 0: the
    # second-order terms are ~t ~ 4e-3 relative at most, and smaller at the peak), so 0.02
    # is loose, and 1.25 confirms the overrun is real, not an artefact of linearising. With
    # 50 uniform draws per configuration (1e6 in all; they reach 1.161), the worst is still
    # at a sign vertex.
    problem = problems["benhabib1987"]
    robot = problem.robot
    Q = workspace.sample(robot.limits, 20_000, "random", 0)
    t = np.array([0.42e-3] * 3 + [4.2e-3] * 3)
    (result,) = validate(robot, Q, problem.envelopes, t, uniform_samples=50)
    assert abs(result.nonlinear - result.linear) <= 0.02
    assert result.nonlinear > 1.25
    assert result.uniform_utilisation < result.vertex_utilisation
    assert result.at_vertex and np.all(np.abs(result.dq) == t)
