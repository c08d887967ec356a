"""Contributor shares over the whole workspace (`analyze --contributions`), against
references of the test's own.

References, none of them the module's formulas or code paths:
- the planar 2R arm's Jacobian in closed form (l1 = 0.4 m, l2 = 0.3 m, problems/planar2r.toml),
  the limiting row and the worst sign vertex found by hand (max over the rows, over the two
  sign vectors), and the shares from those: rounding only separates them (1e-12);
- a Monte Carlo variance decomposition of normal joint errors, through the linearised
  error J dq and through the closed-form fk(q + dq): a share is the drop in the mean square
  error when that joint's error is set to zero, over the total, with a delta-method
  standard error; held to 4 of them;
- a plain loop over the configurations calling the single-configuration
  `contributions.shares` (itself tested against enumeration in test_contributions.py).
"""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import ALL_TYPES

from toldesign import InputError, load_problem, prism, sphere, triangle
from toldesign.analysis.contributions import shares
from toldesign.analysis.workspace_contributions import share_matrix, tighten_first, workspace_shares
from toldesign.app.cli import cli
from toldesign.model.responses import AnalysisResponse
from toldesign.model.semantics import AbsBound, Paper, Statistical, WorstCase

L1, L2 = 0.4, 0.3  # problems/planar2r.toml: rz(q1) tx(0.4 m) rz(q2) tx(0.3 m)
T2 = np.array([1e-3, 2.5e-3])  # rad
# configurations chosen so that no sign vertex or row ties (the hand computation picks one)
CONFIGURATIONS = np.array([[0.3, 1.1], [-1.2, 2.4], [2.0, -0.7], [0.0, 2.6]])
SEMANTICS = [WorstCase(), Paper(), AbsBound(), Statistical(), Statistical("uniform")]


def jacobian_2r(q):
    """Base-frame position rows (dx, dy) of the 2R arm, closed form: (2, 2)."""
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    return np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])


def position_2r(Q):
    """Tool point of the 2R arm, closed form: Q (n, 2) -> (n, 2)."""
    return np.stack([L1 * np.cos(Q[:, 0]) + L2 * np.cos(Q[:, 0] + Q[:, 1]),
                     L1 * np.sin(Q[:, 0]) + L2 * np.sin(Q[:, 0] + Q[:, 1])], axis=1)


@pytest.fixture(scope="module")
def arm():
    return load_problem("planar2r").robot


def scaled(robot, envelope, Q):
    return envelope.scaled_rows(robot.jacobian(Q, envelope.frame))



def euclidean_shares_by_hand(q) -> np.ndarray:
    """The sphere's shares at q: the worse of the sign vertices (+, +) and (+, -) (s and -s
    agree), each column's projection on the error there, (e . c_j) / ||e||^2."""
    J = jacobian_2r(q)
    columns = max((J * [1.0, sign] * T2 for sign in (1.0, -1.0)),
                  key=lambda c: np.linalg.norm(c.sum(axis=1)))
    e = columns.sum(axis=1)
    return (e @ columns) / (e @ e)

def test_the_arm_jacobian_is_the_closed_form(arm):
    """The hand computations below are of the code's own rows (1e-12: rounding of sin/cos)."""
    J = arm.jacobian(CONFIGURATIONS, "base")
    for q, Jm in zip(CONFIGURATIONS, J, strict=True):
        np.testing.assert_allclose(Jm[:2], jacobian_2r(q), rtol=0, atol=1e-12)


def test_per_component_worst_case_by_hand(arm):
    """Base-frame box 1 mm x 2 mm: the limiting row maximises sum_j |J_ij| t_j / c_i; its
    shares are |J_ij| t_j / sum_j |J_ij| t_j, at every configuration in one call."""
    box = prism(("1 mm", "2 mm", "1 mm"), frame="base")
    S, nonzero = share_matrix(box, scaled(arm, box, CONFIGURATIONS), T2, WorstCase())
    assert nonzero.all()
    for q, s in zip(CONFIGURATIONS, S, strict=True):
        terms = np.abs(jacobian_2r(q)) * T2  # (row, joint)
        i = int(np.argmax(terms.sum(axis=1) / [1e-3, 2e-3]))
        np.testing.assert_allclose(s, terms[i] / terms[i].sum(), rtol=0, atol=1e-12)
        assert abs(s.sum() - 1) <= 1e-12


def test_euclidean_worst_case_by_hand(arm):
    """Base-frame sphere: of the sign vectors (+, +) and (+, -) (s and -s alike) the one
    with the larger ||J diag(s) t||; the shares are (e . c_j) / ||e||^2, c_j = J_j s_j t_j."""
    ball = sphere("1 mm", frame="base")
    S, _ = share_matrix(ball, scaled(arm, ball, CONFIGURATIONS), T2, WorstCase())
    for q, s in zip(CONFIGURATIONS, S, strict=True):
        J = jacobian_2r(q)
        columns = max((J * [1.0, sign] * T2 for sign in (1.0, -1.0)),
                      key=lambda c: np.linalg.norm(c.sum(axis=1)))
        e = columns.sum(axis=1)
        np.testing.assert_allclose(s, (e @ columns) / (e @ e), rtol=0, atol=1e-12)
        assert abs(s.sum() - 1) <= 1e-12


def test_statistical_shares_by_hand(arm):
    """(J_ij t_j)^2 / sum_j on the row of largest variance per component; ||J_j||^2 t_j^2 /
    ||J diag(t)||_F^2 for the sphere (sigma_j = t_j / z_t: the factor cancels)."""
    box, ball = prism(("1 mm", "2 mm", "1 mm"), frame="base"), sphere("1 mm", frame="base")
    per_row, _ = share_matrix(box, scaled(arm, box, CONFIGURATIONS), T2, Statistical())
    whole, _ = share_matrix(ball, scaled(arm, ball, CONFIGURATIONS), T2, Statistical())
    for q, s_row, s_ball in zip(CONFIGURATIONS, per_row, whole, strict=True):
        terms = (jacobian_2r(q) * T2) ** 2
        i = int(np.argmax(terms.sum(axis=1) / np.array([1e-3, 2e-3]) ** 2))
        np.testing.assert_allclose(s_row, terms[i] / terms[i].sum(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(s_ball, terms.sum(axis=0) / terms.sum(), rtol=0,
                                   atol=1e-12)


def test_the_analysis_summarises_the_hand_shares(arm):
    """Over the four configurations, median and largest of the hand shares (numpy's median
    of 4 values: the mean of the middle two); tighten_first is the worst configuration's
    largest share."""
    from toldesign.analysis.direct import direct_analysis

    ball = sphere("1 mm", frame="base")
    hand = [euclidean_shares_by_hand(q) for q in CONFIGURATIONS]
    hand = np.array(hand)
    (r,) = direct_analysis(arm, CONFIGURATIONS, [ball], T2, contributions=True)
    ordered = np.sort(hand, axis=0)
    np.testing.assert_allclose(r.workspace.median, (ordered[1] + ordered[2]) / 2, rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(r.workspace.largest, ordered[3], rtol=0, atol=1e-12)
    assert r.workspace.configurations == 4
    worst = hand[r.configuration_index]
    assert r.workspace.tighten_first == ("q1", "q2")[int(np.argmax(worst))]


def _variance_decomposition(y, without):
    """share_j = (MS_all - MS_without_j) / MS_all over the draws, MS the mean squared norm
    (the errors have mean zero, or O(t^2) through fk), and its delta-method standard error:
    the ratio of the means of d = ||y||^2 - ||y_without_j||^2 and ||y||^2 has standard
    error std(d - ratio ||y||^2) / (sqrt(n) mean ||y||^2)."""
    total = (y**2).sum(axis=1)
    out = []
    for y_without in without:
        d = total - (y_without**2).sum(axis=1)
        ratio = d.mean() / total.mean()
        out.append((ratio, (d - ratio * total).std() / (math.sqrt(len(d)) * total.mean())))
    return out


@pytest.mark.parametrize("through", ["linearised", "fk"])
def test_statistical_shares_against_a_monte_carlo_variance_decomposition(arm, through):
    """2e4 normal joint errors (sigma = t / 3) at each configuration, through J dq or through
    the closed-form fk(q + dq) - fk(q) at t = 1 urad (second-order terms l t^2 ~ 1e-13 m,
    1e-7 of the error: far below the Monte Carlo's ~1 % standard error); the base-frame
    sphere's whole position error, and the box's limiting row (the one of largest variance,
    found by hand). Each share within 4 standard errors (a chance of ~6e-5 per check to fail
    by bad luck; the seed is fixed)."""
    t = T2 * (1e-3 if through == "fk" else 1.0)
    box, ball = prism(("1 mm", "2 mm", "1 mm"), frame="base"), sphere("1 mm", frame="base")
    per_row, _ = share_matrix(box, scaled(arm, box, CONFIGURATIONS), t, Statistical())
    whole, _ = share_matrix(ball, scaled(arm, ball, CONFIGURATIONS), t, Statistical())
    rng = np.random.default_rng(2024)
    n = 20_000
    for q, s_row, s_ball in zip(CONFIGURATIONS, per_row, whole, strict=True):
        dq = rng.normal(0.0, 1.0, (n, 2)) * t / 3
        kept = [dq * (np.arange(2) != j) for j in range(2)]  # joint j's error set to zero
        if through == "fk":
            y, without = (position_2r(q + dq) - position_2r(q[None]),
                          [position_2r(q + k) - position_2r(q[None]) for k in kept])
        else:
            J = jacobian_2r(q)
            y, without = dq @ J.T, [k @ J.T for k in kept]
        i = int(np.argmax(((jacobian_2r(q) * t) ** 2).sum(axis=1) / np.array([1e-3, 2e-3]) ** 2))
        checks = [(s_ball, _variance_decomposition(y, without)),
                  (s_row, _variance_decomposition(y[:, [i]], [w[:, [i]] for w in without]))]
        for computed, measured in checks:
            for j, (ratio, error) in enumerate(measured):
                assert 0 < error < 0.02  # the interval is informative
                assert abs(computed[j] - ratio) <= 4 * error, (q, j, computed[j], ratio, error)


def _looped(robot, Q, envelope, t, semantics):
    """The single-configuration `shares` at each configuration: (M, N)."""
    A = scaled(robot, envelope, Q)
    return np.array([shares(envelope, A[m], t, semantics) for m in range(len(Q))])


@pytest.mark.parametrize("semantics", SEMANTICS, ids=str)
def test_every_configuration_against_a_loop_of_single_shares(semantics):
    """benhabib1987 (6 joints), 120 random configurations, every kind of envelope: each
    configuration's shares as the single-configuration function gives them, and the median
    and largest of those over the configurations with an error. 1e-12: only rounding
    separates the two (the vectorised pass scales each configuration once, `shares` twice;
    measured at most 1.3e-15, on the paper's signed sums, where the terms partly cancel)."""
    p = load_problem("benhabib1987").with_samples(120)
    t = np.array([0.5e-3, 0.3e-3, 0.2e-3, 0.4e-3, 0.0, 0.6e-3])  # q5 exact: a zero share
    analysis = p.analyze(t, semantics, contributions=True)
    Q = p.configurations
    for envelope in ALL_TYPES:
        S, nonzero = share_matrix(envelope, scaled(p.robot, envelope, Q), t, semantics)
        loop = _looped(p.robot, Q, envelope, t, semantics)
        np.testing.assert_allclose(S, loop, rtol=0, atol=1e-12, err_msg=envelope.label)
        np.testing.assert_array_equal(nonzero, np.any(loop != 0, axis=1))
        assert np.all(S[:, 4] == 0)
    for r in analysis.envelopes:
        loop = _looped(p.robot, Q, r.envelope, t, semantics)
        kept = loop[np.any(loop != 0, axis=1)]
        np.testing.assert_allclose(r.workspace.median, np.median(kept, axis=0), rtol=0,
                                   atol=1e-12)
        np.testing.assert_allclose(r.workspace.largest, kept.max(axis=0), rtol=0,
                                   atol=1e-12)
        assert r.workspace.configurations == len(kept)


def test_zero_errors_have_no_split(arm):
    """No tolerance: no configuration has an error; the statistics are 0, nothing to
    tighten. A triangle about x sees no rotation of the planar arm: likewise."""
    from toldesign.analysis.direct import direct_analysis

    envelopes = [sphere("1 mm"), triangle("x", "1 mrad")]
    for t, zero in (([0.0, 0.0], (True, True)), (T2, (False, True))):
        results = direct_analysis(arm, CONFIGURATIONS, envelopes, t, contributions=True)
        for r, empty in zip(results, zero, strict=True):
            assert (r.workspace.configurations == 0) == empty
            if empty:
                assert np.all(r.workspace.median == 0) and np.all(r.workspace.largest == 0)
                assert r.workspace.tighten_first is None
    assert tighten_first(("a", "b"), np.array([0.0, 0.0])) is None
    assert tighten_first(("a", "b"), np.array([-0.5, 1.5])) == "b"


def test_configurations_without_error_are_left_out_of_the_statistics(arm):
    """The four hand configurations and three where the rows are zero (no error there):
    the median and largest are those of the four hand shares alone (the median of four:
    the mean of the middle two), the count 4 of 7. Kept, the three zero rows would make
    each median the 4th of 7 sorted values (3 of them 0), the smallest hand share, and
    count 7."""
    ball = sphere("1 mm", frame="base")
    A = scaled(arm, ball, CONFIGURATIONS)
    mixed = np.concatenate([A[:2], np.zeros((2, *A.shape[1:])), A[2:], np.zeros_like(A[:1])])
    hand = [euclidean_shares_by_hand(q) for q in CONFIGURATIONS]
    ordered = np.sort(hand, axis=0)
    w = workspace_shares(ball, mixed, T2, WorstCase(), ("q1", "q2"), np.asarray(hand[0]))
    assert w.configurations == 4
    np.testing.assert_allclose(w.median, (ordered[1] + ordered[2]) / 2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(w.largest, ordered[3], rtol=0, atol=1e-12)
    assert np.all(np.abs(w.median - ordered[0]) > 0.01)  # far from what kept zeros give


def test_a_plain_analysis_does_not_compute_them():
    p = load_problem("planar2r")
    plain = p.analyze([1e-3, 1e-3])
    assert all(r.workspace is None for r in plain.envelopes)
    assert "tighten_first" not in json.dumps(plain.to_dict())


def test_a_streamed_workspace_is_refused():
    p = load_problem("planar2r").with_samples(250_000)
    with pytest.raises(InputError, match="held at once") as caught:
        p.analyze([1e-3, 1e-3], contributions=True)
    assert caught.value.field == "samples"


ARGS = ["analyze", "planar2r", "-t", "q1=1mrad", "-t", "q2=2.5mrad", "--samples", "100"]


def test_the_cli_table_is_the_api():
    """Per envelope, the rows sorted by the share at the worst configuration, each number the
    API's to the table's 0.1 %; the line naming the largest."""
    ran = CliRunner().invoke(cli, [*ARGS, "--contributions"])
    assert ran.exit_code == 1, ran.output  # both envelopes overrun at these tolerances
    api = load_problem("planar2r").with_samples(100).analyze(
        {"q1": "1mrad", "q2": "2.5mrad"}, contributions=True)
    blocks = ran.output.split("\n\n")[1:]
    assert len(blocks) == len(api.envelopes)
    for block, r in zip(blocks, api.envelopes, strict=True):
        lines = block.splitlines()
        assert lines[0].startswith(f"[{r.index}] {r.envelope.label}: ")
        rows = [line.split() for line in lines[3:3 + 2]]
        names = [row[0] for row in rows]
        worst = dict(zip(("q1", "q2"), r.contributions.shares, strict=True))
        assert names == sorted(worst, key=lambda k: -worst[k])
        for row in rows:
            j = ("q1", "q2").index(row[0])
            assert [row[1], row[3], row[5]] == [
                f"{100 * v:.1f}" for v in (r.contributions.shares[j], r.workspace.median[j],
                                           r.workspace.largest[j])]
        assert lines[-1].startswith(f"tighten first: {names[0]} (")


def test_the_cli_json_states_them_and_validates():
    ran = CliRunner().invoke(cli, [*ARGS, "--contributions", "--json"])
    data = json.loads(ran.stdout)
    AnalysisResponse.model_validate(data, strict=False)
    api = load_problem("planar2r").with_samples(100).analyze(
        {"q1": "1mrad", "q2": "2.5mrad"}, contributions=True)
    for entry, r in zip(data["envelopes"], api.envelopes, strict=True):
        assert list(entry["contributions_median"].values()) == r.workspace.median.tolist()
        assert list(entry["contributions_largest"].values()) == r.workspace.largest.tolist()
        assert entry["contributions_configurations"] == r.workspace.configurations
        assert entry["tighten_first"] == r.workspace.tighten_first
    plain = json.loads(CliRunner().invoke(cli, [*ARGS, "--json"]).stdout)
    assert not any(k.startswith("contributions_") or k == "tighten_first"
                   for e in plain["envelopes"] for k in e)


@pytest.mark.parametrize("suffix", [".png", ".svg"])
def test_the_cli_draws_the_bar_chart(tmp_path, suffix):
    out = tmp_path / f"contributions{suffix}"
    ran = CliRunner().invoke(cli, [*ARGS, "--contributions", "--out", str(out)])
    assert ran.exit_code == 1, ran.output
    head = out.read_bytes()[:400]
    assert head.startswith(b"\x89PNG") if suffix == ".png" else b"<svg" in head


@pytest.mark.parametrize("extra, field", [
    (["--out", "chart.png"], "--out"),  # no --contributions
    (["--contributions", "--out", "chart.pdf"], "--out"),
    (["--contributions", "--out", "/no/such/folder/chart.png"], "--out"),
    (["--contributions", "--samples", "250000"], "--samples"),
])
def test_the_cli_refuses_naming_the_option(extra, field):
    args = [a for a in ARGS if a not in ("--samples", "100")]
    ran = CliRunner().invoke(cli, [*args, *extra])
    assert ran.exit_code == 2, ran.output
    assert f"error: {field}:" in ran.output
