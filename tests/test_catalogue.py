"""Catalogue choices in min-cost allocation: the optimum against brute-force enumeration.

Every combination of options is analysed independently: Jacobians by central differences
of fk (helpers.fd_jacobian) and the worst case by enumerating every sign vertex of the
joint-error box (helpers.brute_force), or the statistical closed form from its definition.
The cheapest feasible combination must be the one toldesign chooses; the relaxation's cost
must never be above it.
"""

import itertools
import json

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import brute_force, fd_jacobian
from scipy.optimize import brentq

from toldesign import load_problem
from toldesign.app.cli import cli
from toldesign.errors import InfeasibleError, InputError
from toldesign.model.allocation import build_allocation
from toldesign.model.loader import problem_from_dict, read_problem_file
from toldesign.model.responses import RESPONSES

# no combination's utilisation may lie within this of 1: FD Jacobians are good to ~1e-9
# relative, HiGHS and the search decide feasibility at 1 + 1e-9; a margin 1000x wider keeps
# the brute-force verdict and toldesign's identical, so the test is well posed
MARGIN = 1e-6
# the relaxation is solved by Clarabel to a relative gap of 1e-10; where it equals the
# optimum (a choice at the convex hull's vertices) it may exceed it by about that
RELAXATION_SLACK = 1e-8


def options(pairs, unit):
    return {"options": [{"name": f"{t} {unit}", "tolerance": f"{t} {unit}", "price": p}
                        for t, p in pairs]}


def with_catalogues(name, samples, groups, catalogues, semantics="worst-case", costs=None):
    problem = load_problem(name).with_samples(samples)
    allocation = build_allocation(problem.robot, semantics=semantics, objective="min-cost",
                                  groups=groups, catalogues=catalogues, costs=costs)
    return problem.with_allocation(allocation)


def utilisation(problem, t, semantics="worst-case"):
    """Largest utilisation over every envelope and configuration, computed independently."""
    worst = 0.0
    for envelope in problem.envelopes:
        J = fd_jacobian(problem.robot, problem.configurations, envelope.frame)
        if semantics == "worst-case":
            value = brute_force(envelope, J, t).max()
        else:  # statistical, normal, z_t = z_e = 3: sigma = t / 3, 3 sigma of each component
            sigma = np.asarray(t) / 3.0
            std = np.sqrt(((J[:, list(envelope.rows), :] * sigma) ** 2).sum(axis=2))
            value = (3.0 * std / np.asarray(envelope.limits)).max()
        worst = max(worst, float(value))
    return worst


def enumerate_all(problem, semantics="worst-case"):
    """(price, choice per group) of every feasible combination, and every utilisation."""
    setup = problem.allocation
    names, catalogues = setup.groups.names, setup.catalogues
    feasible, utilisations = [], []
    for picks in itertools.product(*(range(len(c.options)) for c in catalogues)):
        t = np.zeros(problem.robot.dof)
        price = 0.0
        for g, k in enumerate(picks):
            option = catalogues[g].options[k]
            t[list(setup.groups.members[g])] = option.tolerance
            price += len(setup.groups.members[g]) * option.price
        u = utilisation(problem, t, semantics)
        utilisations.append(u)
        if u <= 1:
            feasible.append((price, {n: catalogues[g].options[k].name
                                     for g, (n, k) in enumerate(zip(names, picks, strict=True))}))
    return sorted(feasible, key=lambda f: f[0]), np.array(utilisations)


# Benhabib's robot, the paper's 1 mm pseudocube (per component: a MILP); 3 groups of 4
# options, one of them dominated (1.0 mrad at 90: 0.6 mrad costs less and is tighter);
# prices chosen so that no two combinations tie. Statistical errors add in quadrature, so
# there the options are `scale` times looser, to keep some combinations infeasible.
BENHABIB = {"xy": ["q1", "q2"], "z": ["q3"], "wrist": ["q4", "q5", "q6"]}


def benhabib_options(scale):
    return {"xy": options([(0.2 * scale, 310), (0.3 * scale, 205), (0.45 * scale, 142),
                           (0.6 * scale, 101)], "mm"),
            "z": options([(0.2 * scale, 253), (0.35 * scale, 161), (0.5 * scale, 113),
                          (0.7 * scale, 79)], "mm"),
            "wrist": options([(0.3 * scale, 121), (0.6 * scale, 83), (1.0 * scale, 90),
                              (2.4 * scale, 31)], "mrad")}


def assert_unique_trade_off(feasible, utilisations):
    assert np.abs(utilisations - 1).min() > MARGIN  # well posed (see MARGIN)
    assert 1 < len(feasible) < len(utilisations)  # neither every choice nor only one fits
    assert feasible[1][0] > feasible[0][0]  # one cheapest, not a tie


@pytest.mark.parametrize("semantics, scale, method", [("worst-case", 1.0, "milp"),
                                                      ("statistical", 2.5, "search")])
def test_optimum_is_the_cheapest_feasible_combination(semantics, scale, method):
    problem = with_catalogues("benhabib1987", 120, BENHABIB, benhabib_options(scale),
                              semantics)
    feasible, utilisations = enumerate_all(problem, semantics)
    assert_unique_trade_off(feasible, utilisations)
    (result,) = problem.solve().results
    best_price, best_choice = feasible[0]
    assert result.method == method
    assert result.total_cost == pytest.approx(best_price, rel=1e-12)  # sums of the prices
    assert {g: c.name for g, c in result.choices.items()} == best_choice
    assert result.relaxation_cost <= result.total_cost * (1 + RELAXATION_SLACK)
    assert result.utilisation <= 1
    # the choice's own check is the independent analysis (to FD accuracy, 1e-9 relative)
    assert result.utilisation == pytest.approx(utilisation(problem, result.tolerances,
                                                           semantics), rel=1e-7)


def test_euclidean_envelopes_are_searched_exactly():
    """planar2r: a 1 mm sphere (Euclidean) and a 2 mrad triangle, two groups of 4 options."""
    catalogues = {"q1": options([(0.45, 61), (0.75, 43), (1.05, 27), (1.25, 19)], "mrad"),
                  "q2": options([(0.52, 52), (0.83, 36), (1.12, 23), (1.41, 16)], "mrad")}
    problem = with_catalogues("planar2r", 400, None, catalogues)
    feasible, utilisations = enumerate_all(problem)
    assert_unique_trade_off(feasible, utilisations)
    (result,) = problem.solve().results
    assert result.method == "search"
    assert result.total_cost == pytest.approx(feasible[0][0], rel=1e-12)
    assert {g: c.name for g, c in result.choices.items()} == feasible[0][1]
    assert result.relaxation_cost <= result.total_cost * (1 + RELAXATION_SLACK)


def test_mixed_catalogue_and_cost_model_against_brute_force():
    """q1 from a catalogue, q2 priced by 1e-3 / t (reciprocal): for each q1 option the best
    q2 is the largest one that fits (the cost falls as t2 loosens), found by bisection on
    the brute-force utilisation; the cheapest total over the options is the optimum."""
    catalogue = {"q1": options([(0.4, 9), (0.7, 5), (1.0, 3), (1.3, 2)], "mrad")}
    costs = {"q2": {"model": "reciprocal", "a": 0.0, "b": 1e-3}}
    problem = with_catalogues("planar2r", 400, None, catalogue, costs=costs)
    totals = []
    for option in problem.allocation.catalogues[0].options:
        def overrun(t2, t1=option.tolerance):
            return utilisation(problem, [t1, t2]) - 1

        if overrun(1e-9) > 0:
            continue
        t2 = brentq(overrun, 1e-9, 0.1, xtol=1e-15, rtol=1e-13)
        totals.append((option.price + 1e-3 / t2, option.name, t2))
    best = min(totals)
    assert len(totals) > 1 and best != min(totals, key=lambda x: x[2])  # a trade-off
    (result,) = problem.solve().results
    assert result.choices["q1"].name == best[1]
    # the continuous program's KKT certificate holds to 1e-6 of its slope: t2 to ~1e-6,
    # the total to about as much
    assert result.group_tolerances[1] == pytest.approx(best[2], rel=1e-5)
    assert result.total_cost == pytest.approx(best[0], rel=1e-6)
    assert result.relaxation_cost <= result.total_cost * (1 + 1e-6)
    assert result.certificate is not None and result.certificate.passed


def test_no_option_tight_enough_is_infeasible_and_says_where():
    catalogues = {"q1": options([(3.0, 5), (4.0, 3)], "mrad"),
                  "q2": options([(0.1, 9)], "mrad")}
    problem = with_catalogues("planar2r", 100, None, catalogues)
    with pytest.raises(InfeasibleError, match=r"tightest options.*q1.*Add tighter options"):
        problem.solve()


def problem_with(catalogues, **allocation):
    data = read_problem_file(load_problem("planar2r").path)
    data["allocation"] = {"objective": "min-cost", "catalogues": catalogues, **allocation}
    return problem_from_dict(data)


GOOD = {"options": [{"bits": 11, "price": 5}]}


@pytest.mark.parametrize("catalogues, extra, field, message", [
    ({"q1": {"options": [{"bits": 10, "price": 1}, {"bits": 11, "price": 2},
                         {"bits": 12, "price": 0}]}, "q2": GOOD}, {},
     "allocation.catalogues.q1.options[2].price", "greater than 0"),
    ({"q1": {"options": []}, "q2": GOOD}, {}, "allocation.catalogues.q1.options", "at least 1"),
    ({"q1": {"options": [{"price": 3}]}, "q2": GOOD}, {}, "allocation.catalogues.q1.options[0]",
     "`tolerance`"),
    ({"q1": {"options": [{"tolerance": "nan mrad", "price": 3}]}, "q2": GOOD}, {},
     "allocation.catalogues.q1.options[0].tolerance", "finite"),
    ({"q1": {"options": [{"tolerance": "-1 mrad", "price": 3}]}, "q2": GOOD}, {},
     "allocation.catalogues.q1.options[0].tolerance", "positive"),
    ({"q1": {"options": [{"tolerance": "1 mm", "price": 3}]}, "q2": GOOD}, {},
     "allocation.catalogues.q1.options[0].tolerance", "angle"),
    ({"q1": {"options": [{"bits": 11, "price": 3, "colour": "red"}]}, "q2": GOOD}, {},
     "allocation.catalogues.q1.options[0].colour", "unknown key"),
    ({"q1": {"options": [{"bits": 11, "price": 3}, {"bits": 11, "price": 4}]}, "q2": GOOD}, {},
     "allocation.catalogues.q1.options[1].name", "earlier option"),
    ({"q1": {"options": [{"bits": 99, "price": 3}]}, "q2": GOOD}, {},
     "allocation.catalogues.q1.options[0].bits", "64"),
    ({"q1": {"options": [{"bits": 11, "price": k + 1} for k in range(65)]}, "q2": GOOD}, {},
     "allocation.catalogues.q1.options", "at most 64"),
    ({"q9": GOOD}, {}, "allocation.catalogues.q9", "no group 'q9'"),
    ({"q1": GOOD}, {"costs": {"q1": {"model": "reciprocal", "b": 1.0},
                              "q2": {"model": "reciprocal", "b": 1.0}}},
     "allocation.catalogues.q1", "also has a cost model"),
    ({"q1": GOOD}, {}, "allocation.costs", "or a catalogue"),
    ({"q1": GOOD, "q2": GOOD}, {"semantics": "paper"}, "allocation.catalogues", "not monotone"),
    ({"q1": GOOD, "q2": GOOD}, {"objective": "ray"}, "allocation.catalogues", "'min-cost'"),
    ({"q1": GOOD, "q2": GOOD}, {"bounds": {"q1": {"max": "1 mrad"}}}, "allocation.bounds.q1",
     "drop its bounds"),
])
def test_bad_catalogues_name_the_field(catalogues, extra, field, message):
    with pytest.raises(InputError, match=message) as info:
        problem_with(catalogues, **extra)
    assert info.value.field == field


def test_bits_belong_to_revolute_groups():
    data = read_problem_file(load_problem("benhabib1987").path)
    data["allocation"] = {"objective": "min-cost", "groups": {"p": ["q1"], "r": ["q4"]},
                          "catalogues": {"p": GOOD, "r": GOOD}}
    with pytest.raises(InputError, match="prismatic") as info:
        problem_from_dict(data)
    assert info.value.field == "allocation.catalogues.p.options[0].bits"


def test_paper_semantics_is_refused_at_solve_time():
    problem = with_catalogues("planar2r", 50, None, {"q1": GOOD, "q2": GOOD})
    with pytest.raises(InputError, match="monotone") as info:
        problem.solve("paper")
    assert info.value.field == "semantics"


def test_an_encoder_option_is_one_count():
    problem = with_catalogues("planar2r", 50, None, {"q1": GOOD, "q2": {"options": [
        {"bits": 12, "tolerance": "4.5 mrad", "price": 2}]}})
    q1, q2 = problem.allocation.catalogues
    assert q1.options[0].tolerance == 2 * np.pi / 2**11  # the definition
    assert q2.options[0].tolerance == pytest.approx(4.5e-3, rel=1e-15)  # the catalogue's own


def test_the_cli_prints_the_bundled_choice():
    runner = CliRunner()
    text = runner.invoke(cli, ["solve", "benhabib1987-catalogue"])
    assert text.exit_code == 0, text.output
    data = runner.invoke(cli, ["solve", "benhabib1987-catalogue", "--json"])
    solution = json.loads(data.output)
    RESPONSES["solve"].model_validate(solution)
    choices = solution["catalogue"]["choices"]
    for group, choice in choices.items():
        assert group in text.output and choice["name"] in text.output
    assert f"total cost: {solution['total_cost']:.6g}" in text.output
    assert f"relaxation bound: {solution['catalogue']['relaxation_cost']:.6g}" in text.output
    assert solution["catalogue"]["relaxation_cost"] <= solution["total_cost"]
    assert solution["catalogue"]["passed"] and solution["utilisation"] <= 1
    shown = runner.invoke(cli, ["show", "benhabib1987-catalogue", "--json"])
    RESPONSES["show"].model_validate(json.loads(shown.output))


# ---- the per-component closed form, for many choices at once ------------------------------

def component_worst(problem, T):
    """Largest worst-case utilisation of each row of T (K, N) of tolerances, over the
    problem's per-component envelopes: max over configurations and rows of
    sum_j |J_rj| t_j / c_r, the closed form of the worst sign vertex of a linear row, with
    Jacobians by central differences (helpers.fd_jacobian)."""
    T = np.atleast_2d(T)
    worst = np.zeros(len(T))
    for envelope in problem.envelopes:
        assert not envelope.euclidean
        J = fd_jacobian(problem.robot, problem.configurations, envelope.frame)
        A = np.abs(J[:, list(envelope.rows), :]) / np.asarray(envelope.limits)[:, None]
        worst = np.maximum(worst, (A @ T.T).max(axis=(0, 1)))
    return worst


def every_choice(problem):
    """(prices (K,), tolerances (K, N), picks (K, G)) of every combination of options, the
    fixed tolerances included."""
    setup = problem.allocation
    picks = np.array(list(itertools.product(*(range(len(c.options))
                                              for c in setup.catalogues))))
    T = np.tile(setup.fixed, (len(picks), 1))
    prices = np.zeros(len(picks))
    for g, (catalogue, joints) in enumerate(zip(setup.catalogues, setup.groups.members,
                                                strict=True)):
        tau = np.array([o.tolerance for o in catalogue.options])[picks[:, g]]
        T[:, list(joints)] += tau[:, None]
        prices += len(joints) * np.array([o.price for o in catalogue.options])[picks[:, g]]
    return prices, T, picks


def cheapest(problem):
    """The brute-force optimum: (price, picks) of the cheapest feasible combination, and
    the smallest distance of any combination's utilisation from 1 (to check MARGIN)."""
    prices, T, picks = every_choice(problem)
    u = component_worst(problem, T)
    feasible = np.flatnonzero(u <= 1)
    best = feasible[np.argmin(prices[feasible])]
    return prices[best], picks[best], float(np.abs(u - 1).min())


def chosen(problem, result):
    """The option index per group of a result, in the groups' order."""
    return [result.choices[g].option for g in problem.allocation.groups.names]


def test_the_milp_checks_every_configuration_but_holds_few():
    """The bundled catalogue problem at 20,000 samples: the MILP keeps a working set of a
    few configurations, and its choice is still the cheapest of the 25 combinations, each
    checked at all 20,000 (the closed form |J| t, FD Jacobians)."""
    problem = load_problem("benhabib1987-catalogue").with_samples(20_000)
    price, picks, margin = cheapest(problem)
    assert margin > MARGIN
    (result,) = problem.solve().results
    assert result.method == "milp" and result.working_set < 100
    assert result.total_cost == price and chosen(problem, result) == list(picks)
    # the choice's own check is over all 20,000: against the closed form, FD accuracy
    assert result.utilisation == pytest.approx(component_worst(problem, result.tolerances)[0],
                                               rel=1e-7)


def offset_catalogues(rng):
    """Five groups of six options priced 1e6 + cumulative steps of 0.01 to 0.4 (a large
    offset common to every option, as a list price plus small surcharges)."""
    catalogues = {}
    for g in ("a", "b", "c", "d", "e"):
        ts = np.sort(rng.uniform(0.05, 0.6, 6))[::-1]
        ps = 1e6 + np.cumsum(rng.uniform(0.01, 0.4, 6))  # the loosest cheapest
        unit = "mrad" if g in "de" else "mm"
        catalogues[g] = {"options": [{"name": f"o{k}", "tolerance": f"{t} {unit}",
                                      "price": float(p)}
                                     for k, (t, p) in enumerate(zip(ts, ps, strict=True))]}
    return catalogues


def test_the_milp_is_exact_with_prices_sharing_a_large_offset():
    """With HiGHS's default absolute gap (1e-6 of an objective scaled by the largest price,
    1e6) a choice up to ~1 dearer was accepted; the brute force over all 7,776 combinations
    is the reference, to the sums' rounding (1e-6 of 6e6 is ~1e-9 relative)."""
    rng = np.random.default_rng(5)
    base = load_problem("benhabib1987").with_samples(60)
    groups = {"a": ["q1"], "b": ["q2"], "c": ["q3"], "d": ["q4", "q5"], "e": ["q6"]}
    for _ in range(6):
        allocation = build_allocation(base.robot, objective="min-cost", groups=groups,
                                      catalogues=offset_catalogues(rng))
        problem = base.with_allocation(allocation)
        price, picks, margin = cheapest(problem)
        if margin <= MARGIN:  # a combination on the boundary: the verdicts could differ
            continue
        (result,) = problem.solve().results
        assert result.method == "milp"
        assert result.total_cost == pytest.approx(price, rel=1e-12, abs=1e-6)
        assert chosen(problem, result) == list(picks)


def test_the_milp_counts_the_fixed_joints():
    """q3 held at 0.3 mm takes part of the cube: the optimum differs from the one that
    ignores it (checked here), and equals the brute force with it."""
    base = load_problem("benhabib1987").with_samples(120)
    catalogues = {g: c for g, c in benhabib_options(1.0).items() if g != "z"}
    groups = {"xy": ["q1", "q2"], "wrist": ["q4", "q5", "q6"]}
    held = build_allocation(base.robot, objective="min-cost", groups=groups,
                            catalogues=catalogues, fixed={"q3": "0.3 mm"})
    free = build_allocation(base.robot, objective="min-cost", groups=groups,
                            catalogues=catalogues)
    problem = base.with_allocation(held)
    price, picks, margin = cheapest(problem)
    ignoring, _, _ = cheapest(base.with_allocation(free))
    assert margin > MARGIN and ignoring < price  # the fixed joint changes the answer
    (result,) = problem.solve().results
    assert result.method == "milp"
    assert result.total_cost == price and chosen(problem, result) == list(picks)
    assert result.tolerances[2] == pytest.approx(0.3e-3, rel=1e-15)


# options given out of order, with dominated ones: 0.5 mm at 150 (0.45 mm costs 142),
# 0.3 mm at 230 (0.3 mm costs 205), 0.25 mm at 400 (0.2 mm costs 310), 0.45 mm at 142
# given twice (the first is kept)
UNSORTED = [(0.45, 142), (0.2, 310), (0.5, 150), (0.6, 101), (0.3, 230), (0.3, 205),
            (0.25, 400), (0.45, 142.0)]


def unsorted(scale):
    """UNSORTED in mm, `scale` times looser, each option named by its position."""
    return {"options": [{"name": f"xy{k}", "tolerance": f"{t * scale} mm", "price": p}
                        for k, (t, p) in enumerate(UNSORTED)]}


def dominance_frontier(pairs):
    """Indices of the options no other dominates (<= in both, < in one; of equal ones the
    first), loosest first: by definition, pair by pair."""
    kept = []
    for k, (t, p) in enumerate(pairs):
        beaten = any((u <= t and q <= p and (u < t or q < p)) or ((u, q) == (t, p) and j < k)
                     for j, (u, q) in enumerate(pairs) if j != k)
        if not beaten:
            kept.append(k)
    return tuple(sorted(kept, key=lambda k: -pairs[k][0]))


def test_the_frontier_drops_exactly_the_dominated_options():
    problem = with_catalogues("benhabib1987", 20, BENHABIB,
                              {**benhabib_options(1.0), "xy": unsorted(1.0)})
    xy = problem.allocation.catalogues[0]
    assert xy.frontier() == dominance_frontier(UNSORTED) == (3, 0, 5, 1)


@pytest.mark.parametrize("semantics, scale, method", [("worst-case", 1.0, "milp"),
                                                      ("statistical", 2.5, "search")])
def test_an_unsorted_catalogue_with_dominated_options(semantics, scale, method):
    """The search bisects along the frontier; given out of order with dominated options,
    the answer is still the brute force's over every option."""
    problem = with_catalogues("benhabib1987", 120, BENHABIB,
                              {**benhabib_options(scale), "xy": unsorted(scale)}, semantics)
    feasible, utilisations = enumerate_all(problem, semantics)
    assert_unique_trade_off(feasible, utilisations)
    (result,) = problem.solve().results
    assert result.method == method
    assert result.total_cost == pytest.approx(feasible[0][0], rel=1e-12)
    assert {g: c.name for g, c in result.choices.items()} == feasible[0][1]


def test_the_relaxation_is_the_convex_hull_lp():
    """Per component, worst case: the relaxation is the LP min sum n_g p_gk l_gk over
    l_gk >= 0, sum_k l_gk = 1, rows sum_gk l_gk tau_gk sum_{j in g} |A_rj| <= 1 at every
    configuration (A = J / c, FD Jacobians), solved by scipy's linprog over every option
    (dominated ones included: they never help a convex combination)."""
    from scipy.optimize import linprog

    problem = with_catalogues("benhabib1987", 120, BENHABIB, benhabib_options(1.0))
    setup = problem.allocation
    (envelope,) = problem.envelopes
    J = fd_jacobian(problem.robot, problem.configurations, envelope.frame)
    A = (np.abs(J[:, list(envelope.rows), :]) / np.asarray(envelope.limits)[:, None])
    A = A.reshape(-1, problem.robot.dof)
    columns, prices, equal = [], [], []
    for catalogue, joints in zip(setup.catalogues, setup.groups.members, strict=True):
        row = np.zeros(sum(len(c.options) for c in setup.catalogues))
        for option in catalogue.options:
            row[len(columns)] = 1.0
            columns.append(A[:, list(joints)].sum(axis=1) * option.tolerance)
            prices.append(len(joints) * option.price)
        equal.append(row)
    lp = linprog(prices, A_ub=np.array(columns).T, b_ub=np.ones(len(A)), A_eq=equal,
                 b_eq=np.ones(len(equal)), bounds=(0, None), method="highs")
    assert lp.status == 0
    (result,) = problem.solve().results
    # 1e-6: HiGHS and Clarabel each solve to ~1e-9 relative; FD Jacobians are good to 1e-9
    assert result.relaxation_cost == pytest.approx(lp.fun, rel=1e-6)
    assert result.relaxation_cost < result.total_cost * (1 - 1e-3)  # a real gap here


def test_pruning_keeps_an_optimum_whose_bound_is_tight():
    """planar2r, catalogues only (searched): the first choice found, loose q1 with tight q2,
    costs 22.022; the optimum, tight q1 with the cheapest q2, costs 22, exactly its pruning
    bound (its price plus the cheapest of the rest, 20). A bound inflated by 0.1 % loses
    it. Feasibility by the brute-force vertex enumeration (helpers.brute_force)."""
    catalogues = {"q1": options([(1.2, 1), (0.5, 2)], "mrad"),
                  "q2": options([(1.3, 20), (0.45, 21.022)], "mrad")}
    problem = with_catalogues("planar2r", 400, None, catalogues)
    feasible, utilisations = enumerate_all(problem)
    assert_unique_trade_off(feasible, utilisations)
    assert [f[0] for f in feasible] == pytest.approx([22.0, 22.022, 23.022])
    (result,) = problem.solve().results
    assert result.method == "search"
    assert result.total_cost == 22.0
    assert {g: c.name for g, c in result.choices.items()} == feasible[0][1]


def largest_q2(problem, t1):
    """The largest q2 tolerance that fits beside q1 at t1 (bisection on the brute-force
    utilisation), or 0 if none does."""
    def overrun(t2):
        return utilisation(problem, [t1, t2]) - 1

    if overrun(1e-12) > 0:
        return 0.0
    return brentq(overrun, 1e-12, 0.1, xtol=1e-15, rtol=1e-13)


def test_pruning_keeps_a_mixed_optimum_at_the_cost_floor():
    """q1 from a catalogue, q2 priced 1e-3 / t: the floor of the pruning bound is V at the
    tightest q1 option, which here is the optimum, so its bound is tight; the loose option
    is priced to cost 0.1 % more, and V is over half the total, so a floor inflated by
    0.2 % loses the optimum. V(t1) = 1e-3 / t2*(t1), t2* by bisection."""
    costs = {"q2": {"model": "reciprocal", "a": 0.0, "b": 1e-3}}
    probe = with_catalogues("planar2r", 400, None, {"q1": options([(1.0, 1)], "mrad")},
                            costs=costs)
    v_tight, v_loose = (1e-3 / largest_q2(probe, t) for t in (0.5e-3, 1.0e-3))
    p_tight = 0.5
    p_loose = p_tight + v_tight - v_loose + 1e-3 * (p_tight + v_tight)
    assert v_tight > 0.5 * (p_tight + v_tight)
    assert 0 < p_loose < p_tight  # a real trade-off: the loose option is the cheaper one
    problem = with_catalogues("planar2r", 400, None,
                              {"q1": options([(1.0, p_loose), (0.5, p_tight)], "mrad")},
                              costs=costs)
    (result,) = problem.solve().results
    assert result.choices["q1"].tolerance == pytest.approx(0.5e-3, rel=1e-15)
    # the continuous optimum is certified to ~1e-6 of its slope (as above)
    assert result.total_cost == pytest.approx(p_tight + v_tight, rel=1e-6)


@pytest.mark.parametrize("model, held_cost", [
    ({"model": "reciprocal", "a": 0.0, "b": 1e-3}, None),  # infinite at t2 = 0: dropped
    ({"model": "exponential", "a": 1.0, "b": 2.0, "c": 1e3}, 3.0),  # a + b at t2 = 0
])
def test_an_option_on_the_boundary_leaves_no_room(model, held_cost):
    """q1's loose option is exactly the largest q1 alone admits (utilisation 1 at q2 = 0),
    so q2 cannot move: under a + b/t that choice has no finite cost and the tight option
    wins; under a + b exp(-c t) it costs its price plus a + b, and wins. The tight option's
    q2 is the largest that fits (costs fall as t loosens), by bisection on the brute-force
    utilisation."""
    robot = load_problem("planar2r").with_samples(400)
    probe = with_catalogues("planar2r", 400, None, {"q1": options([(1.0, 1)], "mrad")},
                            costs={"q2": model})
    from toldesign.synthesis.inverse import allocator

    edge = 1.0 / allocator(probe).utilisation(np.array([1.0, 0.0]))[0]  # exactly at 1
    assert utilisation(robot, [edge, 0.0]) == pytest.approx(1.0, rel=1e-9)  # FD's accuracy
    catalogue = {"q1": {"options": [{"name": "edge", "tolerance": edge, "price": 1.0},
                                    {"name": "half", "tolerance": edge / 2, "price": 3.0}]}}
    problem = with_catalogues("planar2r", 400, None, catalogue, costs={"q2": model})
    cost_model = problem.allocation.costs[1]
    half = 3.0 + float(cost_model.value(largest_q2(problem, edge / 2)))
    (result,) = problem.solve().results
    if held_cost is None:
        assert result.choices["q1"].name == "half"
        assert result.total_cost == pytest.approx(half, rel=1e-6)  # the certificate's 1e-6
    else:
        assert half > 1.0 + held_cost + 0.1  # the held choice is the cheaper, clearly
        assert result.choices["q1"].name == "edge"
        assert result.total_cost == pytest.approx(1.0 + held_cost, rel=1e-12)
        assert result.group_tolerances[1] == 0.0


def test_the_passed_flag_is_the_acceptance_threshold():
    """A result is returned only at utilisation <= 1 + ACCEPTED, and says it passed up to
    exactly there (the continuous groups' certificate admits 1e-6)."""
    from dataclasses import replace

    from toldesign.synthesis.catalogue import ACCEPTED

    fits = options([(0.5, 3)], "mrad")
    problem = with_catalogues("planar2r", 50, None, {"q1": fits, "q2": fits})
    (result,) = problem.solve().results
    names, envelopes = problem.robot.joint_names, problem.envelopes
    for u, passed in ((1 + 0.5 * ACCEPTED, True), (1 + 2 * ACCEPTED, False)):
        shown = replace(result, utilisation=u).to_dict(names, envelopes)
        assert shown["catalogue"]["passed"] is passed


def test_the_infeasibility_names_the_fixed_joints_share():
    """q2 held at 1.5 mrad: planar2r's triangle |dq1 + dq2| <= 2 mrad gets 1.5 / 2 = 0.75
    from it alone at every configuration, and 1 / 2 from q1's only option."""
    problem = load_problem("planar2r").with_samples(100)
    allocation = build_allocation(problem.robot, objective="min-cost", groups={"q1": ["q1"]},
                                  catalogues={"q1": options([(1.0, 3)], "mrad")},
                                  fixed={"q2": "1.5 mrad"})
    with pytest.raises(InfeasibleError, match=r"envelope 1 .*q2 \(fixed\) \(0\.75\), "
                                              r"q1 \(0\.5\)"):
        problem.with_allocation(allocation).solve()
