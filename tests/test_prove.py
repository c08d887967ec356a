"""Proved bounds (`toldesign prove`): the interval kernels against exact values, and every
proved upper bound against the largest utilisation sampling and local search find.

References, none of them the prover's: CasADi's symbolic derivatives of fk (`chain_pose`,
differentiated by CasADi), mpmath for cos and sin of intervals, `validate`'s evaluation
through fk(q + dq) at every sign vertex of the joint-error box over fresh random
configurations, and `helpers.adversarial_worst` (L-BFGS-B on finite differences of that
same utilisation, over q and dq together). A proved bound may exceed them by any amount
(it is an upper bound); it may fall below them only by the floating-point re-evaluation's
own rounding (`ValidationResult.rounding`, the documented estimate of fk's rounding as a
utilisation).
"""

import math

import casadi as ca
import mpmath
import numpy as np
import pytest
from helpers import BUNDLED, adversarial_worst, random_robot

from toldesign import load_problem, prism
from toldesign.analysis import intervals as iv
from toldesign.analysis.box_bounds import Piece, orientation_limit, second_order
from toldesign.analysis.box_polynomials import (
    Vertices,
    _revolute_table,
    _triangle_table,
    chain_polynomials,
)
from toldesign.analysis.interval_chain import Chain
from toldesign.analysis.reductions import reduce
from toldesign.analysis.validate import validate
from toldesign.kinematics.robot import chain_pose
from toldesign.synthesis.prove import prove

ROBOTS = ["puma560-cost", "benhabib1987", "ur5-urdf", "ur5e-tolerances", "panda"]


# --- the kernels ------------------------------------------------------------------------

@pytest.mark.parametrize("name", ROBOTS)
def test_polynomials_are_the_jacobian_everywhere_in_the_box(name):
    """The polynomials of a box, evaluated at (cos d - 1, sin d) (or d) of points inside it,
    are the Jacobian there (robot.jacobian, CasADi's): the representation is exact, to the
    rounding of a few hundred operations (1e-13 of the entries, ~1)."""
    robot = load_problem(name).robot
    rng = np.random.default_rng(7)
    n, N = 6, robot.dof
    centre = rng.uniform(-2, 2, (n, N))
    varying = [j for j in range(N) if not robot.joints[j].geometric]
    h = np.full((n, N), 0.4)
    polynomials, _ = chain_polynomials(Chain(robot), centre, h, varying, {"base", "tool"})
    d = rng.uniform(-0.4, 0.4, (n, len(varying)))
    q = centre.copy()
    q[:, varying] += d
    for frame, (omega, J) in polynomials.items():
        reference = robot.jacobian(q, frame)  # (n, 6, N)
        for poly, rows in ((J, slice(0, 3)), (omega, slice(3, 6))):
            value = poly.mid
            for k, j in enumerate(varying):
                basis = (np.stack([np.ones(n), np.cos(d[:, k]) - 1, np.sin(d[:, k])], 1)
                         if robot.joints[j].type == "revolute"
                         else np.stack([np.ones(n), d[:, k]], 1))
                size = value.shape[3]
                value = (value * basis[:, :size].reshape((n, 1, 1, size)
                                                         + (1,) * (value.ndim - 4))).sum(3)
            np.testing.assert_allclose(value, reference[:, rows].transpose(0, 2, 1),
                                       atol=1e-13)
        # the radius covers the rounding: the centre's enclosure holds the Jacobian there
        at_centre = robot.jacobian(centre, frame)[:, :3].transpose(0, 2, 1)
        enclosed = J.constant()
        assert np.all((enclosed.lo <= at_centre + 1e-15) & (at_centre - 1e-15 <= enclosed.hi))


def _symbolic_pieces(robot):
    """v(q, q2) of each piece kind, built by CasADi from fk: the reference derivatives."""
    N = robot.dof
    q, q2 = ca.SX.sym("q", N), ca.SX.sym("q2", N)
    R, p, _ = chain_pose(robot.chain, q)
    R2, p2, _ = chain_pose(robot.chain, q2)
    dR = ca.mtimes(R.T, R2)
    return q, q2, {
        Piece("position", "base", (0, 1, 2), (1, 1, 1), False): p2 - p,
        Piece("position", "tool", (0, 1, 2), (1, 1, 1), False): ca.mtimes(R.T, p2 - p),
        Piece("rotation", "tool", (0, 1, 2), (1, 1, 1), False): 0.5 * ca.vertcat(
            dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]),
        Piece("tilt", "tool", (0, 1), (1,), True, 2): ca.vertcat(-dR[1, 2], dR[0, 2]),
        Piece("tilt", "tool", (0, 1), (1,), True, 0): ca.vertcat(-dR[2, 0], dR[1, 0]),
    }


@pytest.mark.parametrize("name", ["puma560-cost", "ur5-urdf", "ur5e-tolerances"])
def test_interval_derivatives_enclose_casadi(name):
    """G = dv/ddq and V = d2v/ddq2 over boxes of configurations x joint errors contain
    CasADi's derivatives of v(q, q + dq) at points of the boxes (rounding slack 1e-13)."""
    robot = load_problem(name).robot
    chain, N = Chain(robot), robot.dof
    q, q2, functions = _symbolic_pieces(robot)
    rng = np.random.default_rng(3)
    t = np.full(N, 2e-3)
    _, delta, _ = orientation_limit(t, robot)
    lo = rng.uniform(-2, 2, (4, N))
    hi = lo + 0.05
    wide = iv.Iv(lo, hi).inflate(t)
    over = chain.evaluate(wide, {"base", "tool"})
    for piece, v in functions.items():
        G, V = second_order(chain, piece, over[piece.frame], delta)
        first = ca.jacobian(v, q2)
        reference = ca.Function("f", [q, q2], [first, ca.jacobian(ca.vec(first), q2)])
        for k in range(len(lo)):
            for _ in range(5):
                point = lo[k] + (hi[k] - lo[k]) * rng.random(N)
                dq = t * rng.uniform(-1, 1, N)
                g, h = (x.full() for x in reference(point, point + dq))
                h = h.reshape(g.shape[0], N, N, order="F")
                for box, value in ((G[k], g), (V[k], h)):
                    slack = 1e-13 * max(1.0, np.abs(value).max())
                    assert np.all(box.lo <= value + slack), piece
                    assert np.all(value - slack <= box.hi), piece


@pytest.mark.parametrize("table", [_triangle_table, _revolute_table])
def test_polygons_hold_their_arcs(table):
    """Every point (cos d - 1, sin d), |d| <= h, is inside the polygon of its half-width:
    on the inner side of each edge (the vertices in order around it), for half-widths
    from the series' range to beyond pi."""
    widths = np.array([1e-6, 5e-5, 1e-3, 0.05, 0.15] + ([0.3, 0.7, 1.2, 2.0, 3.5]
                                                        if table is _revolute_table else []))
    vertices = table(widths)[:, :, 1:]  # (n, V, 2): (u, v)
    order = [0, 2, 3, 1] if vertices.shape[1] == 4 else [0, 2, 1]
    for k, h in enumerate(widths):
        polygon = vertices[k, order]
        d = np.linspace(-min(h, np.pi), min(h, np.pi), 2001)
        arc = np.stack([np.cos(d) - 1, np.sin(d)], 1)
        centre = polygon.mean(axis=0)
        for a, b in zip(polygon, np.roll(polygon, -1, axis=0), strict=True):
            normal = np.array([b[1] - a[1], a[0] - b[0]])
            normal *= np.sign(normal @ (a - centre))  # outward
            assert np.all((arc - a) @ normal <= 1e-15 * np.abs(normal).sum()), (h, a, b)


def test_interval_cos_and_sin_enclose_mpmath():
    """cos and sin of random intervals (widths 1e-12 to 7 rad, centres to 1e4 rad) hold
    mpmath's values at their ends and at 200 points inside (50 digits), and any extremum
    (-1 or 1) inside."""
    rng = np.random.default_rng(11)
    centres = rng.uniform(-1, 1, 400) * 10.0 ** rng.integers(0, 5, 400)
    widths = 10.0 ** rng.uniform(-12, 0.85, 400)
    x = iv.Iv(centres - widths, centres + widths)
    mpmath.mp.dps = 50
    for f, name in ((iv.cos, "cos"), (iv.sin, "sin")):
        y = f(x)
        for k in range(0, 400, 7):
            points = np.linspace(x.lo[k], x.hi[k], 200)
            exact = [float(getattr(mpmath, name)(mpmath.mpf(float(p)))) for p in points]
            assert y.lo[k] <= min(exact) and max(exact) <= y.hi[k], (name, x.lo[k], x.hi[k])


def test_interval_arithmetic_is_outward():
    """Products and sums of random intervals hold the exact results (mpmath, 60 digits) at
    their corners: the widening covers rounding to nearest."""
    rng = np.random.default_rng(5)
    a = rng.normal(size=(2, 300)) * 10.0 ** rng.integers(-200, 200, (2, 300))
    b = rng.normal(size=(2, 300)) * 10.0 ** rng.integers(-100, 100, (2, 300))
    A, B = iv.Iv(a.min(0), a.max(0)), iv.Iv(b.min(0), b.max(0))
    mpmath.mp.dps = 60
    for k in range(300):
        corners = [mpmath.mpf(float(x)) * mpmath.mpf(float(y))
                   for x in (A.lo[k], A.hi[k]) for y in (B.lo[k], B.hi[k])]
        product = (A * B)
        assert product.lo[k] <= min(corners) and max(corners) <= product.hi[k]
        total = A + B
        assert total.lo[k] <= mpmath.mpf(float(A.lo[k])) + mpmath.mpf(float(B.lo[k]))
        assert mpmath.mpf(float(A.hi[k])) + mpmath.mpf(float(B.hi[k])) <= total.hi[k]


# --- the reductions ---------------------------------------------------------------------

def test_held_joints_do_not_change_the_error():
    """The joints `reduce` holds leave the real utilisation unchanged (validate at 200
    configurations, the held joint moved across its range: equal within fk's rounding,
    1e-9 relative); a pivot's prism is the norm across the axis at its best turn."""
    problem = load_problem("puma560-cost")
    robot, t = problem.robot, np.full(6, 3e-4)
    rng = np.random.default_rng(2)
    Q = rng.uniform(robot.limits[:, 0], robot.limits[:, 1], (200, 6))
    for envelope in problem.envelopes:
        reduction = reduce(robot, envelope, t)
        for j in reduction.held:
            if reduction.pivot is not None and j == reduction.pivot[0]:
                continue
            moved = Q.copy()
            moved[:, j] = rng.uniform(robot.limits[j, 0], robot.limits[j, 1], 200)
            before = validate(robot, Q, [envelope], t, chunk=1)
            after = validate(robot, moved, [envelope], t, chunk=1)
            assert abs(before[0].nonlinear - after[0].nonlinear) <= 1e-9
    cube = problem.envelopes[0]
    assert reduce(robot, cube, t).pivot == (0, 2)  # q1 turns about the base z


# --- soundness ----------------------------------------------------------------------------

def _check_sound(robot, envelopes, t, budget, samples, starts, seed):
    """The proof's upper bound against validate over fresh configurations and against the
    adversarial search, for every envelope; the lower bound's witness re-evaluates to it."""
    proof = prove(None, robot, envelopes, t, budget=budget, gap=1e-2)
    rng = np.random.default_rng(seed)
    Q = rng.uniform(robot.limits[:, 0], robot.limits[:, 1], (samples, robot.dof))
    sampled = validate(robot, Q, envelopes, t)
    for e, found in zip(proof.envelopes, sampled, strict=True):
        assert e.upper >= found.nonlinear - found.rounding, (e.envelope.label, e.upper,
                                                             found.nonlinear)
        searched = adversarial_worst(robot, e.envelope, t, robot.limits, starts, seed)
        assert e.upper >= searched - found.rounding, (e.envelope.label, e.upper, searched)
        assert e.lower <= e.upper
        again = validate(robot, e.configuration[None], [e.envelope], np.abs(e.dq) + 0 * t)
        assert again[0].nonlinear >= e.lower * (1 - 1e-12)
    return proof


@pytest.mark.parametrize("name", BUNDLED)
@pytest.mark.slow
def test_sound_on_every_bundled_problem(name, problems):
    """On every bundled problem, tolerances of a third of its envelopes' scale: the proved
    bound holds against 10^4 fresh configurations x every sign vertex (fewer where the
    vertices are many: about 6 x 10^5 evaluations of fk; 10^6 configurations in the bench)
    and 100 local searches."""
    problem = problems[name]
    robot = problem.robot
    if problem.workspace.configurations is not None:
        pytest.skip("listed configurations: test_listed_configurations")
    J = robot.jacobian(problem.configurations[:200], "base")
    reach = np.abs(J).max(axis=(0, 1)) + 1e-300
    smallest = min(min(e.limits) for e in problem.envelopes)
    t = np.where(np.any(J != 0, axis=(0, 1)), smallest / reach / robot.dof / 3, 0.0)
    samples = max(1000, 10_000 * 64 // 2 ** int(np.count_nonzero(t)))  # ~6e5 fk each
    _check_sound(robot, problem.envelopes, t, budget=1.0, samples=samples, starts=100,
                 seed=len(name))


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.slow
def test_sound_on_random_robots(seed):
    """Random arms (2-7 joints, skewed URDF axes, prismatic joints, tool offsets) with
    random tolerances: sound against 10^4 configurations and 100 local searches (20 arms
    and 10^6 configurations in the bench)."""
    robot, envelopes = random_robot(seed)
    t = np.random.default_rng(seed).uniform(0.2, 1.0, robot.dof) * 4e-4
    _check_sound(robot, envelopes, t, budget=1.0, samples=10_000, starts=100, seed=seed)


@pytest.mark.parametrize("scale", [1e-6, 1e3])
@pytest.mark.slow
def test_sound_at_extreme_scales(scale):
    """A micro-arm (1e-6 m) and a kilometre one (1e3 m), with envelopes and prismatic
    tolerances scaled alike: sound, and bracketing the same maximum as the metre-sized arm
    (each one's lower bound below the other's upper bound)."""
    robot, envelopes = random_robot(3, scale)
    t = np.where([j.prismatic for j in robot.joints], 4e-4 * scale, 4e-4)
    proof = _check_sound(robot, envelopes, t, budget=1.5, samples=10_000, starts=30, seed=3)
    metre, envelopes1 = random_robot(3)
    t1 = np.where([j.prismatic for j in metre.joints], 4e-4, 4e-4)
    reference = prove(None, metre, envelopes1, t1, budget=1.5, gap=1e-2)
    for a, b in zip(proof.envelopes, reference.envelopes, strict=True):
        assert a.lower <= b.upper * (1 + 1e-9) and b.lower <= a.upper * (1 + 1e-9)


@pytest.mark.slow
def test_cartesian_errors_closed_form():
    """The paper's gantry with tolerances on its prismatic joints only: the error is
    exactly linear, R^T (dq1, dq2, dq3) in the tool frame, so the worst over the box of a
    cube of c is max over the wrist's rotations of t sum_j |R_ji| / c: sqrt 3 t / c where
    a tool axis can lie along a diagonal (the Z-X-Z wrist over [0, pi]^3 puts x_t along
    (1, 1, 1) / sqrt 3), and t / c in the base frame, the errors untouched. The proof
    brackets both within 1e-4 (its lower bound is the exact value). The search is
    deterministic and ends at its gap; the budget is only a backstop (30 s ran out at load
    8.5 on 2 cores with other suites beside it)."""
    problem = load_problem("benhabib1987")
    t = np.array([3e-4, 3e-4, 3e-4, 0.0, 0.0, 0.0])
    envelopes = [prism("1 mm", "tool"), prism("1 mm", "base")]
    proof = prove(problem, problem.robot, envelopes, t, budget=600, gap=1e-4)
    assert all(e.gap <= 1e-4 for e in proof.envelopes)
    for e, exact in zip(proof.envelopes, (math.sqrt(3) * 0.3, 0.3), strict=True):
        assert e.lower == pytest.approx(exact, rel=1e-9)
        assert exact <= e.upper <= exact * (1 + 1e-4)
        assert e.status == "proved"


def test_listed_configurations():
    """A listed workspace is proved at each configuration over the error box: the bound
    holds against every vertex and 1000 uniform draws there."""
    problem = load_problem("puma560-cost")
    Q = np.random.default_rng(4).uniform(problem.robot.limits[:, 0],
                                         problem.robot.limits[:, 1], (20, 6))
    t = np.full(6, 4e-4)
    proof = prove(problem, problem.robot, problem.envelopes, t, budget=5, listed=Q)
    checked = validate(problem.robot, Q, problem.envelopes, t, uniform_samples=1000)
    for e, found in zip(proof.envelopes, checked, strict=True):
        assert e.upper >= found.nonlinear - found.rounding
        assert e.boxes == 20


@pytest.mark.slow
def test_a_tool_frame_prism_in_base_and_tool_frames():
    """The same cube in the tool frame and the base frame of a tool-frame-symmetric arm:
    both sound (the tool frame's columns are built term by term, `_tool_columns`)."""
    problem = load_problem("ur5-urdf")
    t = np.full(6, 3e-4)
    _check_sound(problem.robot, [prism("1 mm", "tool"), prism("1 mm", "base")], t,
                 budget=2.0, samples=10_000, starts=30, seed=9)


def test_vertices_values_enclose_the_polynomial():
    """Vertices.values: the exact value of a polynomial at each product vertex is within
    the radius of mid (recomputed at 50 digits with mpmath from the coefficients)."""
    robot = load_problem("puma560-cost").robot
    centre = np.random.default_rng(1).uniform(-1, 1, (2, 6))
    h = np.full((2, 6), 0.1)
    polynomials, grown = chain_polynomials(Chain(robot), centre, h, [1, 2, 3], {"base"})
    _, J = polynomials["base"]
    vertices = Vertices(grown, np.ones(3, dtype=bool))
    mid, radius = vertices.values(J)
    mpmath.mp.dps = 50
    tables = vertices.tables
    for box in range(2):
        for v in range(0, mid.shape[-1], 5):
            a, b, c = np.unravel_index(v, (3, 3, 3))
            basis = [tables[0][box, a], tables[1][box, b], tables[2][box, c]]
            coefficients = J.mid[box, 1, 0].reshape(-1, 3, 3, 3)[0]
            exact = mpmath.fsum(mpmath.mpf(float(coefficients[i, j, k]))
                                * mpmath.mpf(float(basis[0][i])) * mpmath.mpf(float(basis[1][j]))
                                * mpmath.mpf(float(basis[2][k]))
                                for i in range(3) for j in range(3) for k in range(3))
            assert abs(exact - mpmath.mpf(float(mid[box, 1, 0, v]))) <= radius[box, 1, 0, v]
