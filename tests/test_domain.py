"""Exact 2-D feasible domains against the numeric utilisation they describe.

Reference: along any direction d >= 0 the constraints are homogeneous, so the boundary
radius is 1 / max over envelopes and configurations of the utilisation of d (envelopes.py,
itself checked against brute-force vertex enumeration). The domain is computed from
closed-form crossings of its pieces, a different computation; 1e-9 relative is far above
rounding (1e-15 seen) and far below any real misplacement of a vertex.
"""

import numpy as np
import pytest
from helpers import random_configurations

from toldesign.errors import UnboundedError
from toldesign.kinematics import ets
from toldesign.kinematics.robot import Joint, Robot
from toldesign.model import envelopes as env
from toldesign.model.groups import Groups
from toldesign.model.semantics import Statistical
from toldesign.synthesis.allocator import Allocator
from toldesign.synthesis.domain import feasible_domain, polygon_radius

CASES = {
    # name: (problem, groups, semantics, held tolerances of the other joints)
    "table1 worst": ("benhabib1987", ((0, 1, 2), (3, 4, 5)), "worst-case", None),
    "table1 paper": ("benhabib1987", ((0, 1, 2), (3, 4, 5)), "paper", None),
    "fig10 worst": ("benhabib1987-fig10", ((0, 1, 2), (3, 4, 5)), "worst-case", None),
    "fig10 abs-bound": ("benhabib1987-fig10", ((0, 1, 2), (3, 4, 5)), "abs-bound", None),
    "stanford sphere arcs": ("stanford", ((1,), (2,)), "worst-case", None),
    "stanford paper": ("stanford", ((0,), (3, 4, 5)), "paper", None),
    "planar sphere": ("planar2r", ((0,), (1,)), "worst-case", None),
    "puma held": ("puma560", ((0, 1, 2), (3, 4)), "worst-case", None),
    "cobra held linear": ("cobra600", ((0,), (1,)), "worst-case",
                          np.array([0, 0, 5e-6, 1e-4])),
    # held tolerances make the Euclidean pieces affine: bracketed, not exact
    "fig10 held bracketed": ("benhabib1987-fig10", ((0, 1, 2), (3, 5)), "worst-case",
                             np.array([0, 0, 0, 0, 1e-3, 0])),
    "paper held bracketed": ("benhabib1987", ((0, 1), (3, 4, 5)), "paper",
                             np.array([0, 0, 1e-4, 0, 0, 0])),
    "statistical arcs": ("benhabib1987-fig10", ((0, 1, 2), (3, 4, 5)), Statistical(), None),
    "statistical held": ("benhabib1987-fig10", ((0, 1, 2), (3, 5)), Statistical("uniform"),
                         np.array([0, 0, 0, 0, 1e-3, 0])),
}


@pytest.fixture(scope="module", params=CASES)
def case(request, problems):
    name, members, semantics, held = CASES[request.param]
    problem = problems[name]
    envelopes = problem.envelopes if name != "cobra600" else problem.envelopes[:1]
    allocator = Allocator(problem.robot, problem.configurations, envelopes,
                          Groups(("x", "y"), members), semantics, held)
    return allocator, feasible_domain(allocator)


def _utilisation(allocator, v):
    return allocator.utilisation(allocator.t0 + allocator.P @ np.asarray(v))[0]


def _radius(allocator, d):
    """Boundary radius along d by the numbers alone: closed form if nothing is held,
    else bisection on the (monotone) utilisation."""
    if not np.any(allocator.t0):
        return 1 / _utilisation(allocator, d)
    lo, hi = 0.0, 1.0
    while _utilisation(allocator, d * hi) <= 1:
        hi *= 2
    for _ in range(100):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if _utilisation(allocator, d * mid) <= 1 else (lo, mid)
    return lo


@pytest.mark.slow
def test_boundary_radius_along_1000_directions(case):
    allocator, domain = case
    scale = domain.vertices.max(axis=0)  # spread directions evenly in the domain's own scale
    rng = np.random.default_rng(1987)
    count = 1000 if not np.any(allocator.t0) else 60  # bisection is slow; 60 is plenty
    for angle in rng.uniform(0, np.pi / 2, count):
        d = np.array([np.cos(angle), np.sin(angle)]) * scale
        d /= np.linalg.norm(d)
        true = _radius(allocator, d)
        if domain.outer is None:
            assert domain.radius(d) == pytest.approx(true, rel=1e-9)
        else:  # the true boundary lies between the polygons, which are within the gap
            inner, outer = domain.radius(d), polygon_radius(domain.outer, d)
            assert inner <= true * (1 + 1e-12) and true <= outer * (1 + 1e-12)
            assert outer / inner - 1 <= domain.gap * (1 + 1e-9) + 1e-12
            assert domain.gap <= 1e-6


def test_vertices_feasible_and_tight(case):
    allocator, domain = case
    # the boundary starts and ends on the axes, at each group's own largest tolerance (the
    # numeric radius along the axis; bisection where tolerances are held)
    x, y = _radius(allocator, np.array([1.0, 0.0])), _radius(allocator, np.array([0.0, 1.0]))
    np.testing.assert_allclose(domain.vertices[0], [x, 0.0], rtol=1e-9, atol=0)
    np.testing.assert_allclose(domain.vertices[-1], [0.0, y], rtol=1e-9, atol=0)
    for v in domain.vertices:
        assert _utilisation(allocator, v) <= 1 + 1e-9
        assert _utilisation(allocator, v * (1 + 1e-6)) > 1


def test_pieces_name_the_active_constraint(case):
    allocator, domain = case
    for a, b in zip(domain.vertices[:-1], domain.vertices[1:], strict=True):
        assert np.any(a != b)
    for piece in domain.pieces:
        if piece.kind == "bracketed":  # named where it was sampled: at its start
            point = piece.start
        else:
            mid_angle = (np.arctan2(*piece.start[::-1]) + np.arctan2(*piece.end[::-1])) / 2
            d = np.array([np.cos(mid_angle), np.sin(mid_angle)])
            point = d * domain.radius(d)
        value, active = allocator.utilisation(allocator.t0 + allocator.P @ point)
        assert value == pytest.approx(1, rel=1e-9)
        assert (active.envelope, active.row) == (piece.envelope, piece.row)
        # the named configuration is tight there (another may tie with it exactly)
        A = allocator.rows[piece.envelope][[piece.configuration]]
        u, _ = allocator.envelopes[piece.envelope].utilisation(
            A, allocator.t0 + allocator.P @ point, allocator.semantics)
        assert u[0] == pytest.approx(1, rel=1e-9)


def test_linear_domain_is_the_polygon_of_its_vertices(problems):
    """For linear envelopes the vertices alone give the boundary: ray-polygon intersection."""
    problem = problems["benhabib1987"]
    allocator = Allocator(problem.robot, problem.configurations, problem.envelopes,
                          Groups(("x", "y"), ((0, 1, 2), (3, 4, 5))))
    domain = feasible_domain(allocator)
    assert all(p.kind == "line" for p in domain.pieces)
    V = domain.vertices
    for angle in np.linspace(0.01, np.pi / 2 - 0.01, 200):
        d = np.array([np.cos(angle), np.sin(angle) * 10])  # the y axis is 10x longer here
        d /= np.linalg.norm(d)
        radii = []
        for a, b in zip(V[:-1], V[1:], strict=True):
            # solve a + s (b - a) = r d
            M = np.column_stack([b - a, -d])
            s, r = np.linalg.solve(M, -a)
            if -1e-12 <= s <= 1 + 1e-12:
                radii.append(r)
        assert min(radii) == pytest.approx(1 / _utilisation(allocator, d), rel=1e-9)


def _tight_at(allocator, piece, v):
    """The utilisation of the piece's envelope at the piece's configuration, at v."""
    A = allocator.rows[piece.envelope][[piece.configuration]]
    return allocator.envelopes[piece.envelope].utilisation(
        A, allocator.t0 + allocator.P @ v, allocator.semantics)[0][0]


def test_breakpoints_are_tight_for_both_adjacent_pieces(case):
    """Each breakpoint is a boundary point where the constraints named by the two pieces
    that meet there are both tight, by the numeric utilisation (not the pieces' own
    quadratics): to 1e-9, as required. Bracketed pieces are named where they were sampled,
    at their start, so there only the piece after is held to it."""
    allocator, domain = case
    for before, after in zip(domain.pieces[:-1], domain.pieces[1:], strict=True):
        v = after.start
        assert _utilisation(allocator, v) == pytest.approx(1, rel=1e-9)
        assert _tight_at(allocator, after, v) == pytest.approx(1, rel=1e-9)
        if before.kind != "bracketed":
            assert _tight_at(allocator, before, v) == pytest.approx(1, rel=1e-9)


def test_a_sphere_gives_elliptic_arcs(problems):
    problem = problems["stanford"]
    allocator = Allocator(problem.robot, problem.configurations, problem.envelopes[:1],
                          Groups(("q2", "q3"), ((1,), (2,))))
    domain = feasible_domain(allocator)
    arcs = [p for p in domain.pieces if p.kind == "arc"]
    assert arcs and all(np.linalg.det(p.quadratic) > 0 for p in arcs)
    for p in arcs:  # the true boundary between the ends follows the ellipse v' G v = 1
        angles = np.linspace(np.arctan2(*p.start[::-1]), np.arctan2(*p.end[::-1]), 7)
        for angle in angles:
            d = np.array([np.cos(angle), np.sin(angle)])
            v = d / _utilisation(allocator, d)  # the boundary point by the numbers alone
            assert v @ p.quadratic @ v == pytest.approx(1, rel=1e-9)


def test_unbounded_axis_is_named(problems):
    problem = problems["benhabib1987-cone-0.5deg"]
    allocator_args = (problem.robot, problem.configurations, problem.envelopes)
    with pytest.raises(UnboundedError, match="prismatic"):
        feasible_domain(Allocator(*allocator_args, Groups(("prismatic", "revolute"),
                                                          ((0, 1, 2), (3, 4, 5)))))


def test_held_euclidean_domain_is_bracketed_and_exact_otherwise(problems):
    problem = problems["benhabib1987-fig10"]
    args = (problem.robot, problem.configurations, problem.envelopes,
            Groups(("x", "y"), ((0, 1, 2), (3, 5))))
    held = feasible_domain(Allocator(*args, fixed=np.array([0, 0, 0, 0, 1e-3, 0])))
    assert held.outer is not None and 0 < held.gap <= 1e-6
    assert {p.kind for p in held.pieces} == {"bracketed"}
    free = feasible_domain(Allocator(*args))
    assert free.outer is None and free.gap == 0
    assert held.vertices[:, 1].max() < free.vertices[:, 1].max()  # holding q5 costs room


def test_unbounded_combination_is_refused_not_drawn():
    """dx = dq1 - dq2 (a reviewer's robot): in the paper's signed reading the direction
    dq1 = dq2 moves nothing, so ray and domain are unbounded; round-off in the other rows
    (sin 180 deg ~ 1e-16) must not pass for a limit."""
    names, prismatic = ["q1", "q2", "q3"], [True] * 3
    robot = Robot("neg", [Joint(n, "prismatic", 0, 1) for n in names],
                  ets.parse_ets("tx(q1) rz(180 deg) tx(q2) ty(q3)", names, prismatic))
    Q = random_configurations(robot, 10, seed=1)
    allocator = Allocator(robot, Q, [env.prism((1e-3,) * 3, "base")],
                          Groups(("a", "b"), ((0,), (1,))), "paper")
    with pytest.raises(UnboundedError, match="along the direction k"):
        allocator.ray(np.array([1.0, 1.0]))
    with pytest.raises(UnboundedError, match="unbounded along the direction"):
        feasible_domain(allocator)
