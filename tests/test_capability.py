"""`toldesign yield` (analysis/capability.py): Monte Carlo yields through fk(q + dq) and J dq,
the RSS prediction, Cp/Cpk, and the draw count, each against an independent reference:

- an independent sampler written here from `robot.fk` alone (its own generator, its own
  tool-frame error, a Clopper-Pearson interval from scipy's beta quantiles, not Wilson's);
- closed forms: a single row with normal errors, P = Phi((c - m) / s) - Phi((-c - m) / s)
  (math.erf, not scipy), and the isotropic 2-D chi-square P = 1 - exp(-R^2 / 2 s^2);
- Cp and Cpk by hand from the planar arm's Jacobian in closed form (Siciliano eq. 3.40).
"""

import copy
import dataclasses
import itertools
import math

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.stats import beta, ncx2

from toldesign import Problem, load_problem
from toldesign.analysis.capability import BATCH
from toldesign.app.cli import cli
from toldesign.errors import InputError
from toldesign.model.bundled import bundled_problems
from toldesign.model.joint_errors import JointErrors
from toldesign.model.loader import problem_from_dict, read_problem_file
from toldesign.model.responses import CapabilityResponse

L1, L2 = 0.4, 0.3  # the planar arm's links, m
TABLE_ONE_K1 = {f"q{i}": "0.57 mm" for i in (1, 2, 3)} | {f"q{i}": "0.57 mrad" for i in (4, 5, 6)}


def phi(x: float) -> float:
    return 0.5 * (1 + math.erf(x / math.sqrt(2)))


def bundled_data(name: str) -> dict:
    return read_problem_file(bundled_problems()[name])


def with_statistical(name: str, **statistical):
    data = copy.deepcopy(bundled_data(name))
    data.setdefault("allocation", {})["statistical"] = statistical
    return problem_from_dict(data, name)


def clopper_pearson(inside: int, n: int) -> tuple[float, float]:
    low = beta.ppf(0.025, inside, n - inside + 1) if inside > 0 else 0.0
    high = beta.ppf(0.975, inside + 1, n - inside) if inside < n else 1.0
    return float(low), float(high)


def independent_prism_yield(problem, t, z_t: float, draws: int, seed: int):
    """The yield of the tool-frame pseudocube, from fk alone: configurations drawn from the
    workspace samples, dq ~ N(0, (t / z_t)^2), error R(q)^T (p(q + dq) - p(q))."""
    rng = np.random.Generator(np.random.Philox(seed))  # not the code's PCG64 stream
    Q = problem.configurations
    q = Q[rng.integers(0, len(Q), draws)]
    dq = rng.normal(0.0, t / z_t, (draws, len(t)))
    T0 = problem.robot.fk(q).reshape(draws, 4, 4)
    T1 = problem.robot.fk(q + dq).reshape(draws, 4, 4)
    e = np.einsum("mji,mj->mi", T0[:, :3, :3], T1[:, :3, 3] - T0[:, :3, 3])
    inside = int((np.abs(e).max(axis=1) <= 1e-3).sum())
    return inside / draws, clopper_pearson(inside, draws)


def overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return a[0] <= b[1] and b[0] <= a[1]


def test_table_one_k1_as_three_sigma_normal_holds_the_closed_form_defect_rate():
    """The acceptance item: Table I's k = 1 allocation as printed (0.57 mm, 0.57 mrad),
    3-sigma normal. Each component's sigma is ~0.19 mm against 1 mm (~5 sigma), so the
    defect rate is O(1e-6), too small for 200,000 draws to measure; what they can show is
    held to the normal theory computed here, from finite-difference Jacobians of fk (not
    the code's): each row's e_i = J_i dq ~ N(0, s_i^2), s_i = ||J_i * sigma||, so the
    defect rate is mean_q sum_i 2 Phi(-c / s_i) to second order (Bonferroni; the rows'
    joint exceedances are O(rate^2) ~ 1e-13):
    - the code's RSS yield is 1 - that rate (1e-4 relative: the product over rows and the
      sum differ by O(rate^2), the finite differences by ~1e-8);
    - the defects both Monte Carlo runs count are a plausible Poisson count for the
      expected lambda = 200,000 rate ~ 0.09: at most its 1 - 1e-6 quantile (4), and the
      closed form inside both Wilson intervals.
    Errors drawn 1.5x too wide give ~hundreds of defects and fail; errors drawn too narrow
    cannot show at this yield (the z_t = 1.25 variant below, at ~0.93, catches those)."""
    from helpers import fd_jacobian
    from scipy.stats import poisson

    p = load_problem("benhabib1987")
    c = p.capability(TABLE_ONE_K1, precision=1e-6, max_draws=200_000, seed=1)
    assert (c.draws, c.reached) == (200_000, False)  # 1e-6 is out of reach at 2e5: the cap
    sigma = p.tolerances(TABLE_ONE_K1) / 3
    J = fd_jacobian(p.robot, p.configurations, "tool")[:, :3]  # the tool-frame cube's rows
    s = np.sqrt((J**2) @ sigma**2)
    rate = float(np.mean([sum(2 * (1 - phi(1e-3 / v)) for v in row) for row in s]))
    assert 1e-7 < rate < 1e-5  # the regime the test is about
    assert 1 - c.overall.rss == pytest.approx(rate, rel=1e-4)
    most = poisson.isf(1e-6, 200_000 * rate)
    for y in (c.overall.nonlinear, c.overall.linear):
        assert y.draws == 200_000 and y.low <= 1 - rate <= y.high
        assert round((1 - y.fraction) * y.draws) <= most
    # the linearised worst case of the same tolerances: README's 1.0630 at sample 457 (the
    # box's worst signs leave the cube, though 3-sigma normal errors almost never do)
    assert c.overall.worst_case == pytest.approx(1.0630, abs=5e-5)
    assert not c.overall.worst_case_inside


def test_a_low_yield_agrees_with_the_independent_sampler_and_sidak():
    """Same robot and tolerances, read as 1.25-sigma (z_t = 1.25): yield ~0.93, where an
    error in the sampling would show. 100,000 draws each: half-widths ~1.6e-3. The normal
    theory with no mean shift is a lower bound of the linearised yield (Sidak's inequality
    for the product of the rows), so the linear interval's top is above it."""
    p = with_statistical("benhabib1987", z_t=1.25)
    c = p.capability(TABLE_ONE_K1, precision=1e-6, max_draws=100_000, seed=2)
    estimate, interval = independent_prism_yield(p, p.tolerances(TABLE_ONE_K1), 1.25,
                                                 100_000, seed=11)
    assert 0.85 < estimate < 0.97  # the regime the test is about
    assert overlap((c.overall.nonlinear.low, c.overall.nonlinear.high), interval)
    assert c.overall.linear.high >= c.overall.rss


def test_a_single_row_matches_its_closed_form():
    """planar2r's triangle limits rz = dq1 + dq2 (exactly, nonlinearly too, the arm being
    planar) to 2 mrad: with sigma_j = 0.5 mrad, s = sqrt(2) / 2 mrad and P = 2 Phi(c / s) - 1
    = 0.99532. The RSS is that to 1e-12 (ndtr against erf); the closed form lies inside both
    Monte Carlo intervals (100,000 draws)."""
    p = load_problem("planar2r")
    t = {"q1": "1.5 mrad", "q2": "1.5 mrad"}
    c = p.capability(t, precision=1e-6, max_draws=100_000, seed=3)
    s = math.sqrt(2) * 0.5e-3
    exact = 2 * phi(2e-3 / s) - 1
    triangle = c.envelopes[1].estimate
    assert triangle.rss == pytest.approx(exact, abs=1e-12)
    for y in (triangle.nonlinear, triangle.linear):
        assert y.low <= exact <= y.high


def test_an_isotropic_sphere_matches_the_chi_square():
    """At q2 = acos(-l2 / l1) the planar arm's base-frame columns are orthogonal, of squared
    norms l1^2 + l2^2 + 2 l1 l2 cos q2 = 0.07 and l2^2 = 0.09 m^2; sigmas in the ratio
    sqrt(0.09 / 0.07) make the error isotropic, s^2 = 0.07 sigma1^2, and ||e||^2 / s^2 a
    chi-square of 2 degrees: P(||e|| <= R) = 1 - exp(-R^2 / 2 s^2), which the two-moment
    RSS is exactly (1e-12) and the Monte Carlo holds within its interval."""
    data = copy.deepcopy(bundled_data("planar2r"))
    q2 = math.acos(-L2 / L1)
    sigma1 = 2e-3  # rad: s = sqrt(0.07) * 2 mrad = 0.53 mm against R = 1 mm
    data["workspace"] = {"configurations": [[0.0, q2]]}
    data["allocation"] = {"statistical": {"sigma": {"q1": sigma1,
                                                    "q2": sigma1 * math.sqrt(0.07 / 0.09)}}}
    p = problem_from_dict(data, "isotropic")
    c = p.capability({"q1": "6 mrad", "q2": "6 mrad"}, precision=1e-6, max_draws=100_000,
                     seed=4)
    s2 = 0.07 * sigma1**2
    exact = 1 - math.exp(-(1e-3) ** 2 / (2 * s2))
    sphere = c.envelopes[0].estimate
    assert sphere.rss == pytest.approx(exact, abs=1e-12)
    assert sphere.linear.low <= exact <= sphere.linear.high
    # fk(q + dq) at 2 mrad errors: second-order terms ~ l dq^2 ~ 1e-6 m shift the boundary
    # by ~0.1 %; the nonlinear yield stays within 0.01 of the chi-square
    assert sphere.nonlinear.fraction == pytest.approx(exact, abs=0.01)


def planar_rows(q1: float, q2: float) -> np.ndarray:
    """Base-frame dx, dy rows of the 2R arm (Siciliano eq. 3.40)."""
    s1, c1, s12, c12 = math.sin(q1), math.cos(q1), math.sin(q1 + q2), math.cos(q1 + q2)
    return np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])


def test_cp_cpk_by_hand_with_a_mean_shift():
    """Three listed configurations, a base-frame prism (1, 2, 1 mm), t = (1, 2) mrad as
    3-sigma normal, mean shift 0.25 of t: per row s = ||J_i * t / 3||, m = J_i (0.25 t),
    Cp = c / 3 s, Cpk = (c - |m|) / 3 s by hand; the worst is the least Cpk, the 5th
    percentile of three values the least, the median the middle (inverted-CDF quantiles).
    dz sees no error in the plane: Cp infinite. The mean shift lowers Cpk by exactly the
    factor 1 - |m| / c (1e-12)."""
    data = copy.deepcopy(bundled_data("planar2r"))
    Q = [[0.3, 1.1], [-1.0, 0.4], [2.0, -2.2]]
    data["workspace"] = {"configurations": Q}
    data["envelopes"] = [{"type": "prism", "frame": "base",
                          "half_widths": ["1 mm", "2 mm", "1 mm"]}]
    data["allocation"] = {"statistical": {"mean_shift": 0.25}}
    p = problem_from_dict(data, "hand")
    t = np.array([1e-3, 2e-3])
    c = p.capability({"q1": "1 mrad", "q2": "2 mrad"}, max_draws=BATCH)
    rows = c.envelopes[0].rows
    for i, limit in enumerate((1e-3, 2e-3)):
        J = np.array([planar_rows(*q)[i] for q in Q])
        s = np.sqrt((J**2) @ (t / 3) ** 2)
        m = J @ (0.25 * t)
        cp, cpk = limit / (3 * s), (limit - np.abs(m)) / (3 * s)
        worst = int(np.argmin(cpk))
        r = rows[i]
        assert r.worst_configuration == worst
        assert r.cpk.worst == pytest.approx(cpk.min(), rel=1e-12)
        assert r.cp_at_worst == pytest.approx(cp[worst], rel=1e-12)
        assert r.cpk.p5 == pytest.approx(np.sort(cpk)[0], rel=1e-12)
        assert r.cpk.median == pytest.approx(np.sort(cpk)[1], rel=1e-12)
        assert r.cp.median == pytest.approx(np.sort(cp)[1], rel=1e-12)
        assert r.cpk.worst == pytest.approx(r.cp_at_worst * (1 - abs(m[worst]) / limit),
                                            rel=1e-12)
    assert math.isinf(rows[2].cp.worst) and rows[2].component == "dz"
    assert c.to_dict()["envelopes"][0]["rows"][2]["cp"]["worst"] is None  # JSON: no inf


def test_a_mean_shift_moves_the_yield_as_the_closed_form_says():
    """planar2r's triangle, t = 1.5 mrad each, shift 0.3: m = 0.3 (3 mrad) = 0.9 mrad,
    s = sqrt(2) / 2 mrad, P = Phi((c - m) / s) - Phi((-c - m) / s) = 0.94; the closed form
    lies inside both Monte Carlo intervals (100,000 draws) and equals the RSS (1e-12);
    Cpk = (c - m) / 3 s."""
    p = with_statistical("planar2r", mean_shift={"q1": 0.3, "q2": 0.3})
    c = p.capability({"q1": "1.5 mrad", "q2": "1.5 mrad"}, precision=1e-6,
                     max_draws=100_000, seed=5)
    m, s, limit = 0.9e-3, math.sqrt(2) * 0.5e-3, 2e-3
    exact = phi((limit - m) / s) - phi((-limit - m) / s)
    triangle = c.envelopes[1]
    assert triangle.estimate.rss == pytest.approx(exact, abs=1e-12)
    for y in (triangle.estimate.nonlinear, triangle.estimate.linear):
        assert y.low <= exact <= y.high
    assert triangle.rows[0].cpk.worst == pytest.approx((limit - m) / (3 * s), rel=1e-12)


def test_the_draw_count_is_the_first_batch_that_reaches_the_precision():
    """precision 0.001 on yields near 0.993 (about 3.84 p (1 - p) / 0.001^2 = 27,000 draws
    needed): every reported interval's half-width is at most 0.001, and one batch fewer (the
    same stream, capped there) does not reach it."""
    p = load_problem("planar2r")
    t = {"q1": "1.5 mrad", "q2": "1.5 mrad"}
    c = p.capability(t, precision=0.001, seed=6)
    assert c.reached and c.draws > BATCH and c.draws % BATCH == 0
    yields = [c.overall.nonlinear, c.overall.linear] + [
        y for e in c.envelopes for y in (e.estimate.nonlinear, e.estimate.linear)]
    assert all((y.high - y.low) / 2 <= 0.001 for y in yields)
    fewer = p.capability(t, precision=0.001, max_draws=c.draws - BATCH, seed=6)
    assert not fewer.reached and fewer.notes
    assert max((y.high - y.low) / 2 for y in (fewer.overall.nonlinear,
                                              fewer.overall.linear)) > 0.001


def test_a_relative_precision_bounds_the_dpm_interval():
    p = load_problem("planar2r")
    c = p.capability({"q1": "1.5 mrad", "q2": "1.5 mrad"}, relative_precision=0.1, seed=8)
    assert c.reached
    y = c.overall.nonlinear
    assert (y.high - y.low) / 2 <= 0.1 * (1 - y.fraction)


def test_cli_prints_the_table_and_json_of_its_model():
    args = ["yield", "planar2r", "-t", "q1=1.5mrad", "-t", "q2=1.5mrad", "--seed", "1"]
    text = CliRunner().invoke(cli, args)
    assert text.exit_code == 0, text.output
    for word in ("worst case", "RSS yield", "linearised MC", "nonlinear MC", "all at once",
                 "[1] rz: Cp"):
        assert word in text.stdout
    data = CliRunner().invoke(cli, args + ["--json"])
    parsed = CapabilityResponse.model_validate_json(data.stdout)
    assert parsed.draws % BATCH == 0 and parsed.envelopes[1].rows[0].component == "rz"
    capped = CliRunner().invoke(cli, args + ["--precision", "1e-5", "--max-draws", "10000"])
    assert "toldesign: note: the cap of 10,000 draws" in capped.stderr


@pytest.mark.parametrize(("statistical", "field"), [
    ({"sigma": {"q9": "1 mrad"}}, "allocation.statistical.sigma.q9"),
    ({"sigma": {"q1": "-1 mrad"}}, "allocation.statistical.sigma.q1"),
    ({"sigma": {"q1": "1 mm"}}, "allocation.statistical.sigma.q1"),  # a length for an angle
    ({"sigma": {"q1": float("nan")}}, "allocation.statistical.sigma.q1"),
    ({"sigma": ["1 mrad"]}, "allocation.statistical.sigma"),
    ({"mean_shift": 1.5}, "allocation.statistical.mean_shift"),
    ({"mean_shift": {"q2": float("nan")}}, "allocation.statistical.mean_shift.q2"),
    ({"mean_shift": {"q7": 0.1}}, "allocation.statistical.mean_shift.q7"),
    ({"mean_shift": "0.1"}, "allocation.statistical.mean_shift"),
    ({"mean_shift": True}, "allocation.statistical"),
])
def test_bad_statistical_tables_name_their_field(statistical, field):
    with pytest.raises(InputError) as caught:
        with_statistical("planar2r", **statistical)
    assert caught.value.field.startswith(field), caught.value


@pytest.mark.parametrize(("keywords", "field"), [
    ({"precision": 0.0}, "precision"), ({"precision": float("nan")}, "precision"),
    ({"relative_precision": 2.0}, "relative_precision"), ({"max_draws": 5}, "max_draws"),
    ({"max_draws": 10**9}, "max_draws"), ({"seed": -1}, "seed"),
])
def test_bad_arguments_name_themselves(keywords, field):
    with pytest.raises(InputError) as caught:
        load_problem("planar2r").capability({"q1": "1 mrad"}, **keywords)
    assert caught.value.field == field


def test_a_sigma_for_an_exact_joint_and_a_streamed_workspace_are_refused():
    p = with_statistical("planar2r", sigma={"q2": "0.1 mrad"})
    with pytest.raises(InputError, match="no tolerance") as caught:
        p.capability({"q1": "1 mrad"})
    assert caught.value.field == "allocation.statistical.sigma.q2"
    with pytest.raises(InputError) as caught:
        load_problem("planar2r").with_samples(300_000).capability({"q1": "1 mrad"})
    assert caught.value.field == "samples"


def test_cli_refuses_a_bad_precision_in_one_line():
    result = CliRunner().invoke(cli, ["yield", "planar2r", "-t", "q1=1mrad",
                                      "--precision", "0"])
    assert result.exit_code == 2 and "--precision" in result.stderr


# --- review findings: each test below failed on the code before its fix ------------------

Z95 = 1.959963984540054  # the normal 0.975 quantile of the Wilson interval


def planar_problem(**changes):
    """planar2r with its top-level tables replaced (workspace, envelopes, allocation)."""
    data = copy.deepcopy(bundled_data("planar2r"))
    data.update(changes)
    return problem_from_dict(data, "planar2r-variant")


def rz_row(n: int) -> np.ndarray:
    return np.ones((n, 2))  # rz = dq1 + dq2, at every configuration of the planar arm


@pytest.mark.parametrize("statistical", [
    {"distribution": "uniform", "mean_shift": 0.3},
    {"distribution": "uniform", "mean_shift": {"q1": 0.3, "q2": -0.5},
     "sigma": {"q1": "0.2 mrad"}},
])
def test_the_uniform_worst_case_is_over_the_box_the_errors_are_drawn_from(statistical):
    """Uniform errors lie in [mu - sqrt(3) sigma, mu + sqrt(3) sigma]: the worst case is the
    largest utilisation over that box's vertices, enumerated here with the arm's closed-form
    Jacobian at every configuration. The review's case (shift 0.3, t = 0.9 mrad, default
    sigma t / sqrt 3): the box is [-0.63, 1.17] mrad per joint, the triangle's worst
    |dq1 + dq2| 2.34 mrad of 2: 1.17, not the 0.9 of |dq| <= t. 1e-12: the enumeration and
    the code differ by rounding only."""
    p = with_statistical("planar2r", **statistical)
    c = p.capability({"q1": "0.9 mrad", "q2": "0.9 mrad"}, max_draws=BATCH, seed=1)
    t = np.array([0.9e-3, 0.9e-3])
    shift = statistical["mean_shift"]
    mu = t * (np.array([shift["q1"], shift["q2"]]) if isinstance(shift, dict) else shift)
    sigma = np.array([0.2e-3 if "sigma" in statistical else t[0] / math.sqrt(3),
                      t[1] / math.sqrt(3)])
    lower, upper = mu - math.sqrt(3) * sigma, mu + math.sqrt(3) * sigma
    vertices = np.array(list(itertools.product(*zip(lower, upper, strict=True))))  # (4, 2)
    Q = p.configurations
    sphere = max(np.linalg.norm(planar_rows(*q) @ vertices.T, axis=0).max() for q in Q) / 1e-3
    triangle = np.abs(vertices.sum(axis=1)).max() / 2e-3
    assert c.envelopes[0].estimate.worst_case == pytest.approx(sphere, rel=1e-12)
    assert c.envelopes[1].estimate.worst_case == pytest.approx(triangle, rel=1e-12)
    assert c.overall.worst_case == pytest.approx(max(sphere, triangle), rel=1e-12)
    if statistical["mean_shift"] == 0.3:
        assert triangle == pytest.approx(1.17, rel=1e-12) and not c.overall.worst_case_inside
    box = c.to_dict()["worst_case_box"]
    assert box["over"] == "drawn"
    assert list(box["lower"].values()) == pytest.approx(lower, rel=1e-12)
    assert list(box["upper"].values()) == pytest.approx(upper, rel=1e-12)


def test_the_normal_worst_case_is_over_the_tolerances_whatever_the_shift():
    """Normal errors are unbounded: the worst case stays the tolerance check |dq| <= t, a
    mean shift changing nothing (triangle: 2 t / 2 mrad = 0.9 exactly), and says so."""
    p = with_statistical("planar2r", mean_shift=0.3)
    c = p.capability({"q1": "0.9 mrad", "q2": "0.9 mrad"}, max_draws=BATCH)
    assert c.envelopes[1].estimate.worst_case == pytest.approx(0.9, rel=1e-12)
    box = c.to_dict()["worst_case_box"]
    assert box["over"] == "tolerance"
    assert list(box["upper"].values()) == pytest.approx([0.9e-3, 0.9e-3], rel=1e-15)
    text = CliRunner().invoke(cli, ["yield", "planar2r", "-t", "q1=1mrad", "--max-draws",
                                    "10000"]).stdout
    assert "over |dq| <= t" in text and "unbounded" in text


def test_uniform_errors_match_the_triangular_closed_form():
    """Uniform errors with the default sigma t / sqrt 3 are uniform on [-t, t]; the
    triangle's rz = dq1 + dq2 is then triangular on [-2t, 2t], P(|rz| <= c) =
    1 - (2t - c)^2 / (4 t^2) = 8 / 9 at t = 1.5 mrad, c = 2 mrad. A uniform draw on [-1, 1]
    instead of [-sqrt 3, sqrt 3], or a default sigma of t / z_t, would leave every draw
    inside (yield 1). Both Monte Carlo intervals (100,000 draws, half-width ~2e-3) hold it
    (rz through fk is exactly dq1 + dq2 on a planar arm)."""
    p = with_statistical("planar2r", distribution="uniform")
    c = p.capability({"q1": "1.5 mrad", "q2": "1.5 mrad"}, precision=1e-6,
                     max_draws=100_000, seed=12)
    assert c.sigma == pytest.approx([1.5e-3 / math.sqrt(3)] * 2, rel=1e-15)
    exact = 1 - (3e-3 - 2e-3) ** 2 / (4 * 1.5e-3**2)
    for y in (c.envelopes[1].estimate.nonlinear, c.envelopes[1].estimate.linear):
        assert y.low <= exact <= y.high and y.high - y.low < 0.01


@pytest.mark.parametrize("shift", [0.3, -0.3])
def test_a_mean_shift_has_its_sign(shift):
    """Every envelope is symmetric (|e| <= c), so a yield cannot tell a shift from its
    opposite: the signed mean error at the worst configuration can. The triangle's
    rz = dq1 + dq2 has mean 2 shift t = +-0.9 mrad at t = 1.5 mrad; the drawn errors' sample
    mean is shift t within 5 standard errors (sigma / sqrt(20,000) = 3.5 urad) on each side."""
    p = with_statistical("planar2r", mean_shift=shift)
    c = p.capability({"q1": "1.5 mrad", "q2": "1.5 mrad"}, max_draws=BATCH)
    assert c.mean == pytest.approx([shift * 1.5e-3] * 2, rel=1e-15)
    row = c.envelopes[1].rows[0]
    assert row.mean_error_at_worst == pytest.approx(2 * shift * 1.5e-3, rel=1e-12)
    assert c.to_dict()["envelopes"][1]["rows"][0]["mean_error_at_worst"] == \
        row.mean_error_at_worst
    errors = p.allocation.joint_errors
    mu, sigma = errors.moments(np.array([1.5e-3, 1.5e-3]), ("q1", "q2"))
    drawn = errors.draw(mu, sigma, 20_000, np.random.default_rng(0)).mean(axis=0)
    assert np.all(np.abs(drawn - shift * 1.5e-3) < 5 * 0.5e-3 / math.sqrt(20_000))


def test_a_shifted_sphere_matches_the_noncentral_chi_square():
    """The isotropic sphere of test_an_isotropic_sphere_matches_the_chi_square, shifted:
    ||e||^2 / s^2 is then exactly a noncentral chi-square of 2 degrees, noncentrality
    |m|^2 / s^2 (scipy's ncx2). With R = 3 s and |m| = s the two-moment fit is 0.9564
    against the exact 0.9563; without the variance's 4 m^T S m term it would be 0.9866.
    Held to 0.002 (the fit's own error here is 1e-4); the linearised Monte Carlo interval
    (100,000 draws) holds the exact value."""
    q2 = math.acos(-L2 / L1)
    s = 1e-3 / 3  # m: R = 3 s
    sigma1 = s / math.sqrt(0.07)
    t1 = 4 * sigma1  # shift 0.25 of t1: mu1 = sigma1, |m| = sqrt(0.07) mu1 = s
    p = planar_problem(
        workspace={"configurations": [[0.0, q2]]},
        allocation={"statistical": {
            "sigma": {"q1": sigma1, "q2": sigma1 * math.sqrt(0.07 / 0.09)},
            "mean_shift": {"q1": 0.25}}})
    c = p.capability({"q1": t1, "q2": "6 mrad"}, precision=1e-6, max_draws=100_000, seed=13)
    exact = ncx2.cdf((1e-3 / s) ** 2, 2, 1.0)
    sphere = c.envelopes[0].estimate
    assert sphere.rss == pytest.approx(exact, abs=0.002)
    assert sphere.linear.low <= exact <= sphere.linear.high


def test_all_at_once_is_bonferronis_bound():
    """One configuration, a 2 mrad triangle and a base-frame 1 mm cube, sigma = t / 3 with
    t = 2.5 mrad: the triangle's P1 = 2 Phi(c / s) - 1 (s = sqrt 2 t / 3) and the cube's
    P2 = product over dx, dy of 2 Phi(c / s_i) - 1 (the rows from Siciliano eq. 3.40, dz
    sees nothing), by erf. All at once is 1 - (1 - P1) - (1 - P2) to 1e-12; the product
    P1 P2 differs by (1 - P1)(1 - P2) ~ 4e-3."""
    q = (0.3, 1.1)
    p = planar_problem(workspace={"configurations": [list(q)]},
                       envelopes=[{"type": "triangle", "axis": "z", "angle": "2 mrad"},
                                  {"type": "prism", "frame": "base",
                                   "half_widths": ["1 mm"] * 3}])
    t = 2.5e-3
    c = p.capability({"q1": t, "q2": t}, max_draws=BATCH)
    p1 = 2 * phi(2e-3 / (math.sqrt(2) * t / 3)) - 1
    p2 = math.prod(2 * phi(1e-3 / (np.linalg.norm(row) * t / 3)) - 1 for row in planar_rows(*q))
    assert (1 - p1) * (1 - p2) > 1e-3  # Bonferroni and the product are far apart here
    assert c.envelopes[0].estimate.rss == pytest.approx(p1, abs=1e-12)
    assert c.envelopes[1].estimate.rss == pytest.approx(p2, abs=1e-12)
    assert c.overall.rss == pytest.approx(1 - (1 - p1) - (1 - p2), abs=1e-12)


def test_the_dpm_interval_is_in_order_and_agrees_with_clopper_pearson():
    """DPM = 1e6 (1 - Y) and its 95 % interval [1e6 (1 - high), 1e6 (1 - low)], low end
    first, in the JSON and the table; its ends within 10 % of the Clopper-Pearson ones
    (scipy's beta quantiles) on the same count (Wilson and Clopper-Pearson differ by a few
    per cent at ~1,000 defects)."""
    p = load_problem("planar2r")
    c = p.capability({"q1": "1.5 mrad", "q2": "1.5 mrad"}, precision=1e-6,
                     max_draws=100_000, seed=3)
    entry = c.to_dict()["envelopes"][1]["linear"]
    assert entry["dpm_low"] < entry["dpm"] < entry["dpm_high"]
    inside = round(entry["fraction"] * entry["draws"])
    low, high = clopper_pearson(inside, entry["draws"])
    assert entry["dpm_low"] == pytest.approx(1e6 * (1 - high), rel=0.1)
    assert entry["dpm_high"] == pytest.approx(1e6 * (1 - low), rel=0.1)
    line = next(r for r in capability_text(c).splitlines() if r.startswith("[1]"))
    first, second = line.split("[")[2].split("]")[0].split(", ")
    assert float(first) < float(second)


def capability_text(c) -> str:
    from toldesign.app.capability_report import capability

    return capability(c)


def test_the_fifth_percentile_is_the_quantile_not_the_least():
    """planar2r's 400 grid configurations, a base-frame prism (1, 2, 1 mm), t = (1, 2) mrad
    as 3-sigma normal: Cpk = c / 3 s per row by hand (Siciliano eq. 3.40); the 5th
    percentile of 400 values (inverted CDF) is the 20th smallest, the median the 200th,
    and here both differ from the least by far more than rounding (1e-12)."""
    p = planar_problem(envelopes=[{"type": "prism", "frame": "base",
                                   "half_widths": ["1 mm", "2 mm", "1 mm"]}])
    c = p.capability({"q1": "1 mrad", "q2": "2 mrad"}, max_draws=BATCH)
    t = np.array([1e-3, 2e-3])
    Q = p.configurations
    assert len(Q) == 400
    for i, limit in enumerate((1e-3, 2e-3)):
        cpk = np.sort([limit / (3 * np.linalg.norm(planar_rows(*q)[i] * t / 3)) for q in Q])
        assert cpk[19] > cpk[0] * (1 + 1e-6)
        spread = c.envelopes[0].rows[i].cpk
        assert spread.worst == pytest.approx(cpk[0], rel=1e-12)
        assert spread.p5 == pytest.approx(cpk[19], rel=1e-12)
        assert spread.median == pytest.approx(cpk[199], rel=1e-12)


def test_no_defect_with_a_relative_precision_says_so_and_bounds_the_dpm():
    """At 0.01 mrad nothing leaves the envelopes: with zero defects a precision relative to
    DPM = 0 cannot be met, the draws reach the cap, and the note gives the Wilson bound on
    DPM at zero defects, 1e6 z^2 / (n + z^2) = 192 at n = 20,000, instead of "raise
    --max-draws" (which cannot help)."""
    p = load_problem("planar2r")
    c = p.capability({"q1": "0.01 mrad", "q2": "0.01 mrad"}, relative_precision=0.1,
                     max_draws=20_000)
    assert (c.draws, c.reached) == (20_000, False)
    (note,) = c.notes
    bound = 1e6 * Z95**2 / (20_000 + Z95**2)
    assert "no defect" in note and f"DPM < {bound:.3g}" in note and "max-draws" not in note
    ran = CliRunner().invoke(cli, ["yield", "planar2r", "-t", "q1=0.01mrad", "-t",
                                   "q2=0.01mrad", "--relative-precision", "0.1",
                                   "--max-draws", "20000"])
    assert ran.exit_code == 0 and "no defect" in ran.stderr


def test_an_allocation_built_without_joint_errors_takes_the_defaults():
    """An `Allocation` made directly has no joint errors: the yield takes sigma = t / z_t
    (z_t = 3 by default) and no shift, as the problem file's defaults do."""
    base = load_problem("planar2r")
    bare = dataclasses.replace(base.allocation, joint_errors=None)
    p = Problem(base.robot, base.workspace, base.envelopes, bare)
    c = p.capability({"q1": "1.5 mrad", "q2": "1.5 mrad"}, max_draws=BATCH)
    assert c.sigma == pytest.approx([0.5e-3, 0.5e-3], rel=1e-15) and not c.mean.any()
    defaults = JointErrors.defaults(bare.statistical, 2)
    assert defaults.distribution == "normal" and np.isnan(defaults.sigma).all()
