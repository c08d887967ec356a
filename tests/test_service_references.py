"""Every numerical route of the HTTP service held to an independent reference, not to the
CLI (tests/test_service.py does that: right for transport, blind to a wrong number both
share). The folded planar 2R arm of tests/helpers.py, whose answers have closed forms: its
solve (sync and as a job) and a study job's rows against R / l1 and a brute force over the
sign vertices; analyze's utilisations against the brute force and its shares against the
hand-computed projections; validate against the closed-form fk at the vertices; yield
against the normal closed form and a quadrature; domain's intercepts, pareto's costs
((sqrt b1 + sqrt b2)^2 / beta) and the map's cells against their closed forms."""

import itertools
import math
import tomllib

import numpy as np
import pytest

httpx = pytest.importorskip("httpx")
pytest.importorskip("fastapi")
pytest.importorskip("sqlalchemy")

from helpers import (  # noqa: E402
    BETA,
    FOLDED_2R,
    L1,
    L2,
    RADIUS,
    disc_yield,
    folded_grid,
    folded_worst,
    normal_within,
    planar_jacobian,
    planar_tip,
    poll_job,
    running_server,
    vertex_worst,
)

# each file starts a server of its own (and its worker processes): slow, as a whole
pytestmark = pytest.mark.slow

TOML = {"content": FOLDED_2R.encode(), "headers": {"content-type": "application/toml"}}
T = {"t": ["q1=2mrad", "q2=3mrad"]}  # unequal: the brute force, not the symmetry, decides


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    log = tmp_path_factory.mktemp("service-references") / "server.log"
    with running_server(log) as (client, _):
        yield client


def post(client, command: str, params=(), body=None) -> dict:
    kwargs = {"json": body} if body is not None else TOML
    response = client.post(f"/v1/{command}", params=dict(params), **kwargs)
    assert response.status_code == 200, response.text
    return response.json()


def test_solve_and_a_solve_job_are_the_vertex_brute_force(client):
    """t1 = t2 = R / l1 = 2.5 mrad (1e-9: the program's optimum, to its rounding), and
    there the brute force over the 4 sign vertices puts the sphere at 1 (1e-9) and the
    triangle at 2t / beta. Caught: a sign-vertex table one row short (2.5641 mrad)."""
    for result in (post(client, "solve")["results"][0], _job(client, "solve")["results"][0]):
        t = [result["tolerances"][q] for q in ("q1", "q2")]
        assert t == pytest.approx([RADIUS / L1] * 2, rel=1e-9)
        sphere, triangle = folded_worst(t)
        assert sphere == pytest.approx(1.0, abs=1e-9)
        assert triangle == pytest.approx(2 * t[0] / BETA, rel=1e-12)


def _job(client, command: str) -> dict:
    response = client.post("/v1/jobs", params={"command": command}, **TOML)
    assert response.status_code == 202, response.text
    job = poll_job(client, response.json()["id"], lambda j: j["status"] in ("done", "failed"))
    assert job["status"] == "done", job["error"]
    return job["result"]


def test_a_study_jobs_rows_are_r_over_l1(client):
    """A study job sweeping the sphere's radius: each row's tolerances R / l1 (1e-9)."""
    study = {"title": "radius", "problem": tomllib.loads(FOLDED_2R),
             "axes": [{"path": "envelopes[0].radius", "values": ["0.5 mm", "1 mm"]}]}
    response = client.post("/v1/jobs", params={"command": "study"}, json=study)
    assert response.status_code == 202, response.text
    job = poll_job(client, response.json()["id"], lambda j: j["status"] in ("done", "failed"))
    assert job["status"] == "done", job["error"]
    for radius, row in zip((0.5e-3, 1e-3), job["result"]["rows"], strict=True):
        assert [row["t.q1"], row["t.q2"]] == pytest.approx([radius / L1] * 2, rel=1e-9)


def test_analyze_is_the_brute_force_and_its_shares_the_projections(client):
    """Utilisations of t = (2, 3) mrad: the brute force's, to 1e-12. The shares of t = R /
    l1 at the worst configuration: -(l2 / l1) cos q2 for q2 (the vertex (+, -)), their
    median and largest over the grid those of q2 = 150 and 160 deg (1e-9). Caught:
    abs-sum shares (|c_j| / sum |c_j|: 0.46 for q1 at 140 deg, not 0.425)."""
    answer = post(client, "analyze", T)
    assert [e["utilisation"] for e in answer["envelopes"]] == pytest.approx(
        folded_worst([2e-3, 3e-3]), rel=1e-12)
    shares = post(client, "analyze", {"t": ["q1=2.5mrad", "q2=2.5mrad"],
                                      "contributions": True})["envelopes"][0]
    q2 = shares["worst_configuration"][1]
    expected = -(L2 / L1) * math.cos(q2)
    assert [shares["contributions"][q] for q in ("q1", "q2")] == pytest.approx(
        [1 - expected, expected], abs=1e-9)
    grid = -(L2 / L1) * np.cos(folded_grid()[:, 1])
    assert shares["contributions_median"]["q2"] == pytest.approx(np.median(grid), abs=1e-9)
    assert shares["contributions_largest"]["q2"] == pytest.approx(grid.max(), abs=1e-9)


def test_validate_is_the_closed_form_fk_at_the_vertices(client):
    """The nonlinear sphere error: the largest ||p(q + s t) - p(q)|| / R over the grid and
    the 4 sign vertices, p the closed-form tip (1e-9); the triangle's: |dq1 + dq2| / beta
    exactly (planar), 5 / 6."""
    answer = post(client, "validate", T)
    Q, t = folded_grid(), np.array([2e-3, 3e-3])
    worst = max(np.linalg.norm(planar_tip(Q + s * t) - planar_tip(Q), axis=1).max()
                for s in itertools.product((1.0, -1.0), repeat=2)) / RADIUS
    sphere, triangle = answer["envelopes"]
    assert sphere["nonlinear"] == pytest.approx(worst, rel=1e-9)
    assert triangle["nonlinear"] == pytest.approx(5e-3 / BETA, rel=1e-9)


def test_yield_is_the_normal_closed_form(client):
    """sigma = t (z_t = 1). The triangle: P = 2 Phi(beta / (sqrt 2 ||sigma||)) - 1, the
    RSS to 1e-12 and both Monte Carlo fractions within 4.5 standard errors (10,000 draws);
    the sphere: the disc's chance under the 2-D normal J dq by quadrature, the same way.
    Caught: the Monte Carlo drawing half the errors."""
    answer = post(client, "yield", {**T, "max_draws": 10_000})
    sigma = np.array([2e-3, 3e-3])
    sphere, triangle = answer["envelopes"]
    exact = normal_within(BETA, float(np.linalg.norm(sigma)))
    assert triangle["rss"] == pytest.approx(exact, abs=1e-12)
    disc = disc_yield(planar_jacobian(folded_grid())[:, :2], sigma, RADIUS)
    for envelope, p in ((triangle, exact), (sphere, disc)):
        for kind in ("linear", "nonlinear"):
            y = envelope[kind]
            assert y["draws"] == 10_000
            assert y["fraction"] == pytest.approx(p, abs=4.5 * math.sqrt(p * (1 - p) / 1e4))


def test_domain_intercepts_are_their_closed_forms(client):
    """One joint alone: t1 = R / max |p| (q2 = 140 deg) and t2 = R / l2, to 1e-12 absolute
    (3e-10 relative or less on intercepts of 3.9 and 3.3 mrad)."""
    vertices = post(client, "domain", {"x": "q1", "y": "q2"})["vertices"]
    tip = math.sqrt(L1**2 + L2**2 + 2 * L1 * L2 * math.cos(math.radians(140)))
    assert vertices[0] == pytest.approx([RADIUS / tip, 0.0], abs=1e-12)
    assert vertices[-1] == pytest.approx([0.0, RADIUS / L2], abs=1e-12)


def test_pareto_costs_are_the_lagrange_closed_form(client):
    """Costs b_j / t_j (b = 1e-3, 4e-3) under the triangle t1 + t2 <= beta (the sphere
    slack up to beta = 4.6 mrad): Lagrange gives t_j proportional to sqrt(b_j), t = (beta /
    3, 2 beta / 3), and the cost (sqrt b1 + sqrt b2)^2 / beta = 9e-3 / beta. The programs'
    own tolerance (clarabel, IPOPT): 1e-6 relative."""
    data = tomllib.loads(FOLDED_2R)
    data["allocation"].update(objective="min-cost", costs={
        "q1": {"model": "reciprocal", "a": 0.0, "b": 1e-3},
        "q2": {"model": "reciprocal", "a": 0.0, "b": 4e-3}})
    answer = post(client, "pareto", {"envelope": 1, "from": "1mrad", "to": "4mrad",
                                     "steps": 4}, body=data)
    assert [p["size"] for p in answer["points"]] == pytest.approx([1e-3, 2e-3, 3e-3, 4e-3])
    for point in answer["points"]:
        beta = point["size"]
        assert point["total_cost"] == pytest.approx(9e-3 / beta, rel=1e-6)
        assert [point["tolerances"][q] for q in ("q1", "q2")] == pytest.approx(
            [beta / 3, 2 * beta / 3], rel=1e-5)


def test_the_maps_cells_are_the_brute_force(client):
    """Each cell of a 5 x 5 map of t = (2, 3) mrad (one configuration per cell, its
    centre: the grid's xs and ys) is the brute force's utilisation there, per envelope,
    to 1e-12."""
    answer = post(client, "map", {**T, "x": "q1", "y": "q2", "grid": 5})
    Y, X = np.meshgrid(answer["ys"], answer["xs"], indexing="ij")
    Q = np.stack([X.ravel(), Y.ravel()], axis=1)
    for k, expected in enumerate(vertex_worst(Q, [2e-3, 3e-3])):
        assert np.ravel(answer["per_envelope"][k]) == pytest.approx(expected, rel=1e-12)
