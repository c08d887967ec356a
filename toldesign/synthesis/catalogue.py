"""Min-cost allocation with catalogues: the cheapest choice of discrete options, exactly.

Some groups take one option of a catalogue (tolerance tau_gk, price p_gk per joint), the
others (if any) a continuous cost model C_g. The optimum is

    min  sum_{g discrete} n_g p_g,k(g)  +  V(t_D),   V(t_D) = min_{t_C} sum_{g cont.} n_g C_g(t_g)

over the choices k(g), with every envelope met at every sampled configuration (n_g: the
group's joints; V: the existing convex min-cost program with the chosen tolerances held).

Why it can be found exactly: under worst-case, abs-bound and statistical semantics the
utilisation is nondecreasing in every t_j (a norm of |A| t, or the largest ||A dq|| over a
box that grows with t), so the feasible set is a down-set: tightening never breaks an
envelope. (The paper's reading |A t| is not: signed errors cancel; it is refused.) Hence

1. an option that another dominates (at least as tight, at most as dear) is never needed
   (`Catalogue.frontier`): swapping it for the dominating one keeps feasibility, and V does
   not rise, since tighter t_D leave the continuous groups a larger feasible set;
2. a partial choice that fails with every unchosen catalogue group at its tightest option
   and every continuous group at its lower bound fails for every completion, all of which
   are looser: that subtree is pruned, and along a frontier (loosest first) the feasible
   options of a group are a suffix, found by bisection;
3. every completion of a partial choice costs at least its prices, plus the cheapest
   option of each unchosen group, plus V at every catalogue group's tightest option (V is
   nonincreasing as t_D tightens); options of a group are visited cheapest first, so once
   that bound exceeds the best found, no later option can beat it.

Nothing pruned can therefore be cheaper than the answer: the search is exhaustive. Each of
its feasibility checks is one vectorised pass over every row of every configuration, and
each continuous program holds a working set of configurations (`objectives.min_cost`).

A choice that leaves a continuous group no room (the catalogue options with every
continuous group at its lower bound already reach utilisation 1 on a row that group moves)
holds that group at its lower bound: by monotonicity no larger tolerance of it fits. Under
a cost model infinite there (a + b/t and the other power laws at t = 0) the choice has no
finite cost and is dropped; otherwise the group is held and priced at that bound.

With per-component envelopes only (linear pieces, worst-case or abs-bound) and no continuous
group it is also a mixed-integer linear program, solved by HiGHS with zero gaps (relative
and absolute): binary x_gk, sum_k x_gk = 1, t = t0 + sum_gk x_gk tau_gk P_g, every row at
every configuration <= 1, minimising sum_gk n_g (p_gk - min_k p_gk) x_gk: each group's
cheapest price is subtracted (it is paid whatever the choice, as sum_k x_gk = 1), so prices
sharing a large offset do not drown their differences in HiGHS's tolerances. The MILP is
solved as a cutting-plane loop: it holds the rows of a working set of configurations (each
envelope's worst at the tightest and the loosest options, and at each group's loosest with
the others tightest), its choice is checked against every row in one vectorised pass, the
violated configurations (worst first) join the set, and it is solved again. The MILP over a
subset of the rows is a relaxation of the one over all of them, so its optimum, once
feasible on every row, is the optimum over all: the loop is exact, and ends, since each
round cuts off the previous choice and there are finitely many.

The bound beside it, the continuous relaxation: each catalogue group may take any convex
combination of its options, t_g = sum_k l_gk tau_gk at price sum_k l_gk p_gk (l_gk >= 0,
sum_k l_gk = 1; for a given t_g the cheapest such price is the lower convex envelope of the
options' (tolerance, price) points), with the continuous groups free as before: a convex
program. Every catalogue choice is one of its points, at its own cost, so its optimum is
at most the catalogue optimum.
"""

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from ..errors import InfeasibleError, InputError, SolverError, UnboundedError
from ..model.catalogues import Catalogue
from ..model.costs import CostModel
from ..model.groups import Bounds, Groups
from ..model.semantics import Paper
from .allocator import AGREEMENT, WORKING_SET_ROUNDS, Active, Allocator
from .certificate import Certificate
from .constraints import envelope_constraints
from .cost_expressions import cost_expression
from .objectives import min_cost

__all__ = ["ACCEPTED", "FEASIBLE", "CatalogueResult", "Choice", "catalogue_min_cost"]

FEASIBLE = 1e-9  # a catalogue choice is feasible when its utilisation is at most 1 + FEASIBLE
# the answer is returned, and `passed`, at most this far above 1: the catalogue groups meet
# FEASIBLE, the continuous groups their certificate's feasibility tolerance (1e-6)
ACCEPTED = AGREEMENT
NO_ROOM = 1e-9  # relative to its tolerance alone: a continuous group with less cannot move
MAX_CHECKS = 100_000  # feasibility checks the search may make (each one pass over the rows)
MAX_SUBPROBLEMS = 1_000  # continuous programs the search may solve (one per full choice)
BOUND_SLACK = 1e-7  # relative: the continuous programs' accuracy, below which costs tie
# HiGHS: no optimality gap, relative or absolute (its default absolute gap, 1e-6, would
# accept a choice that much dearer in the scaled objective), and feasibility at FEASIBLE
HIGHS = {"mip_rel_gap": 0.0, "mip_abs_gap": 0.0, "primal_feasibility_tolerance": FEASIBLE,
         "mip_feasibility_tolerance": FEASIBLE,
         "time_limit": 600.0}  # seconds: past it, a SolverError, never a choice unproven


@dataclass(frozen=True)
class Choice:
    """The option a catalogue group takes: its index in the catalogue, name, tolerance, price."""

    option: int
    name: str
    tolerance: float
    price: float  # per joint

    def to_dict(self) -> dict:
        return {"option": self.option, "name": self.name, "tolerance": self.tolerance,
                "price": self.price}


@dataclass(frozen=True)
class EnvelopeCheck:
    """An envelope's largest utilisation at the chosen tolerances, and where."""

    envelope: int
    utilisation: float
    where: Active

    def to_dict(self, envelopes) -> dict:
        return {"index": self.envelope, "utilisation": self.utilisation,
                "active": self.where.to_dict(envelopes)}


@dataclass(frozen=True)
class CatalogueResult:
    """The cheapest catalogue choice (and continuous tolerances), with its own check."""

    objective: str
    tolerances: np.ndarray  # (N,) SI
    group_tolerances: np.ndarray  # (G,) SI
    joint_costs: np.ndarray  # (N,)
    total_cost: float
    utilisation: float  # the chosen tolerances analysed directly: <= 1 + ACCEPTED
    choices: dict[str, Choice]  # catalogue groups
    relaxation_cost: float | None  # the convex relaxation's optimum, a lower bound
    method: str  # "milp" or "search"
    combinations: int  # the product of the catalogues' sizes
    checks: int  # feasibility checks (search) or 0 (milp)
    working_set: int  # configurations the final MILP held (milp), or 0 (search)
    subproblems: int  # continuous programs solved (search with continuous groups)
    envelopes: list[EnvelopeCheck]
    at_bound: dict[str, str]  # continuous groups at a process limit
    certificate: Certificate | None  # the continuous program's, with continuous groups

    def to_dict(self, joint_names, envelopes) -> dict:
        def by_joint(values):
            return dict(zip(joint_names, np.asarray(values).tolist(), strict=True))

        return {"objective": self.objective, "costs": by_joint(self.joint_costs),
                "total_cost": self.total_cost, "at_bound": self.at_bound,
                "tolerances": by_joint(self.tolerances), "utilisation": self.utilisation,
                "certificate": None if self.certificate is None else self.certificate.to_dict(),
                "catalogue": {
                    "choices": {g: c.to_dict() for g, c in self.choices.items()},
                    "relaxation_cost": self.relaxation_cost, "method": self.method,
                    "combinations": self.combinations, "checks": self.checks,
                    "subproblems": self.subproblems, "working_set": self.working_set,
                    "passed": self.utilisation <= 1 + ACCEPTED,
                    "envelopes": [e.to_dict(envelopes) for e in self.envelopes]}}


@dataclass(frozen=True)
class _Continuous:
    """The continuous groups' optimum at one full choice (in the continuous groups' order)."""

    group_tolerances: np.ndarray  # (C,) SI
    joint_costs: np.ndarray  # (N,): the continuous groups' joints, 0 elsewhere
    total_cost: float
    at_bound: dict[str, str]
    certificate: Certificate | None  # None when no group could move (nothing was solved)


@dataclass(frozen=True)
class _Setup:
    """The problem split: catalogue groups (their frontiers) and continuous ones."""

    allocator: Allocator
    discrete: list[int]  # group indices with a catalogue
    continuous: list[int]
    frontiers: list[tuple[int, ...]]  # per discrete group, option indices, loosest first
    catalogues: list[Catalogue]  # per discrete group
    costs: list[CostModel]  # per continuous group
    bounds: Bounds  # the continuous groups'
    sizes: np.ndarray  # joints per group (all groups)

    def tau(self, d: int, k: int) -> float:
        return self.catalogues[d].options[self.frontiers[d][k]].tolerance

    def price(self, d: int, k: int) -> float:
        return self.sizes[self.discrete[d]] * self.catalogues[d].options[self.frontiers[d][k]].price

    def t(self, picks: list[int]) -> np.ndarray:
        """Joint tolerances with discrete groups 0.. at `picks`, the others at their tightest
        option (frontier's last), continuous groups at their lower bounds."""
        a = self.allocator
        t = a.t0.copy()
        for d, g in enumerate(self.discrete):
            k = picks[d] if d < len(picks) else len(self.frontiers[d]) - 1
            t += a.P[:, g] * self.tau(d, k)
        for c, g in enumerate(self.continuous):
            t += a.P[:, g] * self.bounds.lower[c]
        return t

    def continuous_allocator(self, picks: list[int]) -> Allocator:
        a = self.allocator
        groups = Groups(tuple(a.groups.names[g] for g in self.continuous),
                        tuple(a.groups.members[g] for g in self.continuous))
        held = self.t(picks) - a.P[:, self.continuous] @ self.bounds.lower
        return a.with_groups(groups, held)


def catalogue_min_cost(allocator: Allocator, costs: list[CostModel | None],
                       catalogues: list[Catalogue | None], bounds: Bounds) -> CatalogueResult:
    """The cheapest catalogue choice meeting every envelope at every configuration, exactly.

    Per group a catalogue (costs[g] None) or a cost model (catalogues[g] None). With
    per-component envelopes under worst-case or abs-bound and catalogues only: a MILP
    (HiGHS, zero gaps) grown over a working set of configurations; otherwise the exhaustive
    search with monotone pruning of the module docstring, each full choice's continuous
    groups solved by `min_cost`. The answer is analysed directly (utilisation <= 1 +
    ACCEPTED at every sample), and the convex relaxation's cost is reported beside it as a
    lower bound.

    Raises
    ------
    InputError
        The paper's semantics (not monotone).
    InfeasibleError
        Not even the tightest option of every catalogue meets the envelopes (names them).
    SolverError
        The search would take more than MAX_CHECKS checks or MAX_SUBPROBLEMS programs.
    """
    if isinstance(allocator.semantics, Paper):
        raise InputError("semantics", "catalogue choices need a monotone semantics "
                                      "(worst-case, abs-bound, statistical); the paper's "
                                      "reading lets signed errors cancel")
    discrete = [g for g, c in enumerate(catalogues) if c is not None]
    continuous = [g for g, c in enumerate(catalogues) if c is None]
    setup = _Setup(allocator, discrete, continuous,
                   [catalogues[g].frontier() for g in discrete],
                   [catalogues[g] for g in discrete], [costs[g] for g in continuous],
                   Bounds(bounds.lower[continuous], bounds.upper[continuous]),
                   np.array([len(m) for m in allocator.groups.members]))
    _check_tightest(setup)
    linear = all(allocator.semantics.linear_pieces(e) for e in allocator.envelopes)
    if not continuous and linear:
        (picks, working), checks, subproblems, inner = _milp(setup), 0, 0, None
        method = "milp"
    else:
        picks, checks, subproblems, inner = _search(setup)
        method, working = "search", 0
    return _result(setup, picks, inner, method, checks, subproblems, working,
                   _relaxation(setup))


def _feasible(setup: _Setup, t: np.ndarray) -> bool:
    return setup.allocator.utilisation(t)[0] <= 1 + FEASIBLE


def _check_tightest(setup: _Setup) -> None:
    """InfeasibleError, naming the envelope and the largest shares (groups and fixed joints),
    if even the tightest options (and the continuous groups' lower bounds) overrun it."""
    a = setup.allocator
    t = setup.t([])
    worst, active = a.utilisation(t)
    if worst <= 1 + FEASIBLE:
        return
    envelope = a.envelopes[active.envelope]
    A = a.rows[active.envelope][[active.configuration]]
    parts = [(a.P[:, g] * t, name) for g, name in enumerate(a.groups.names)]
    parts += [(np.eye(a.robot.dof)[j] * a.t0, f"{a.robot.joint_names[j]} (fixed)")
              for j in np.flatnonzero(a.t0)]
    shares = [(float(envelope.utilisation(A, alone, a.semantics)[0][0]), name)
              for alone, name in parts]
    largest = ", ".join(f"{name} ({share:.3g})" for share, name in sorted(shares, reverse=True)
                        if share > 0)
    tightest = ", ".join(f"{a.groups.names[g]}: {setup.catalogues[d].tightest:.4g}"
                         for d, g in enumerate(setup.discrete))
    raise InfeasibleError(
        f"no catalogue choice meets envelope {active.envelope} ({envelope.label}): even the "
        f"tightest options ({tightest}, SI) leave utilisation {worst:.4g} at sample "
        f"{active.configuration}; the shares there are {largest}. Add tighter options to "
        "those catalogues, loosen the fixed tolerances, or loosen the envelope")


def _option_columns(setup: _Setup) -> tuple[list, list, list[range]]:
    """One column per frontier option, P_g tau_gk (the tolerances it gives its joints), its
    price, and each discrete group's block of columns."""
    a = setup.allocator
    columns, prices, blocks = [], [], []
    for d, g in enumerate(setup.discrete):
        start = len(columns)
        for k in range(len(setup.frontiers[d])):
            columns.append(a.P[:, g] * setup.tau(d, k))
            prices.append(setup.price(d, k))
        blocks.append(range(start, len(columns)))
    return columns, prices, blocks


def _milp(setup: _Setup) -> tuple[list[int], int]:
    """Frontier positions per discrete group from the MILP (HiGHS, zero gaps), grown over a
    working set of configurations as the module docstring proves exact; and the number of
    configurations its final round held.

    A round ends the loop when no configuration outside the set overruns 1 + FEASIBLE;
    those inside it hold to HiGHS's feasibility tolerance (FEASIBLE), and the answer's own
    check (`_result`, ACCEPTED) measures every row again. Each round that grows the set cuts
    off the choice before it, so the loop would end within the finitely many choices; it is
    cut at WORKING_SET_ROUNDS with a SolverError (2 to 8 rounds were seen)."""
    a = setup.allocator
    columns, prices, blocks = _option_columns(setup)
    T, prices = np.array(columns).T, np.array(prices)
    # each group's cheapest price is paid whatever the choice (sum_k x_gk = 1): subtract it
    extra = np.concatenate([prices[b.start:b.stop] - prices[b.start:b.stop].min()
                            for b in blocks])
    weights = extra / (extra.max() if extra.max() > 0 else 1.0)
    x = cp.Variable(len(prices), boolean=True)
    one_each = [cp.sum(x[b.start:b.stop]) == 1 for b in blocks]
    working = _milp_seeds(setup)
    for _ in range(WORKING_SET_ROUNDS):
        rows = [envelope_constraints(e, A[w], a.semantics, T, a.t0, x)
                for e, A, w in zip(a.envelopes, a.rows, working, strict=True)]
        problem = cp.Problem(cp.Minimize(weights @ x), one_each + sum(rows, []))
        problem.solve(solver=cp.HIGHS, **HIGHS)
        if problem.status != cp.OPTIMAL:  # _check_tightest found a feasible choice
            raise SolverError(f"HiGHS could not solve the catalogue MILP (status "
                              f"{problem.status}; its time limit is "
                              f"{HIGHS['time_limit']:g} s): fewer options or samples help")
        picks = [int(np.argmax(x.value[b.start:b.stop])) for b in blocks]
        if not setup.allocator.grow(working, setup.t(picks), FEASIBLE):
            return picks, int(sum(len(w) for w in working))
    raise SolverError(f"the catalogue MILP's working set did not settle in "
                      f"{WORKING_SET_ROUNDS} rounds")


def _milp_seeds(setup: _Setup) -> list[np.ndarray]:
    """Per envelope, its worst configurations at the tightest options, at the loosest, and
    at each group's loosest with the others at their tightest."""
    a = setup.allocator
    loosest = [0] * len(setup.discrete)
    tightest = [len(f) - 1 for f in setup.frontiers]
    choices = [tightest, loosest] + [tightest[:d] + [0] + tightest[d + 1:]
                                     for d in range(len(setup.discrete))]
    ts = [setup.t(c) for c in choices]
    return [np.unique([int(np.argmax(e.utilisation(A, t, a.semantics)[0])) for t in ts])
            for e, A in zip(a.envelopes, a.rows, strict=True)]


def _continuous_optimum(setup: _Setup, picks: list[int]) -> _Continuous | None:
    """The continuous groups' cheapest tolerances at the full choice `picks` (None: no
    finite cost: a group with no room and an infinite cost at its lower bound, or no
    feasible tolerances at all).

    A group with no room (module docstring) is held at its lower bound; the others are
    solved by `min_cost` with it held. Handled apart because the cone program cannot be
    certified on a feasible set with no interior."""
    a = setup.allocator
    start = setup.t(picks)  # the choice, every continuous group at its lower bound
    stuck = _without_room(setup, start)
    lower = setup.bounds.lower
    with np.errstate(divide="ignore", over="ignore"):  # b / 0: infinite, as it should be
        held_costs = [float(setup.costs[c].value(lower[c])) for c in stuck]
    if not np.all(np.isfinite(held_costs)):
        return None  # held at its lower bound (t = 0) by a model infinite there
    free = [c for c in range(len(setup.continuous)) if c not in stuck]
    group_t = np.array(lower, dtype=float)
    joint_costs = np.zeros(a.robot.dof)
    for c, cost in zip(stuck, held_costs, strict=True):
        joint_costs[list(a.groups.members[setup.continuous[c]])] = cost
    if not free:
        return _Continuous(group_t, joint_costs, float(joint_costs.sum()),
                           {a.groups.names[setup.continuous[c]]: "lower" for c in stuck
                            if lower[c] > 0}, None)
    groups = [setup.continuous[c] for c in free]
    held = start - a.P[:, groups] @ lower[free]
    sub = a.with_groups(Groups(tuple(a.groups.names[g] for g in groups),
                               tuple(a.groups.members[g] for g in groups)), held)
    try:
        found = min_cost(sub, [setup.costs[c] for c in free],
                         Bounds(lower[free], setup.bounds.upper[free]))
    except InfeasibleError:
        return None
    group_t[free] = found.group_tolerances
    members = [j for g in groups for j in a.groups.members[g]]
    joint_costs[members] = found.joint_costs[members]
    return _Continuous(group_t, joint_costs, float(joint_costs.sum()), found.at_bound,
                       found.certificate)


def _without_room(setup: _Setup, start: np.ndarray) -> list[int]:
    """The continuous groups (their positions) that cannot loosen from `start` at all: the
    largest step along the group alone is below NO_ROOM of its largest tolerance alone.
    Only looked at where `start` is within NO_ROOM of an envelope's limit."""
    a = setup.allocator
    if a.utilisation(start)[0] < 1 - NO_ROOM:
        return []
    stuck = []
    for c, g in enumerate(setup.continuous):
        one = Groups((a.groups.names[g],), (a.groups.members[g],))
        try:
            room = a.with_groups(one, start).closed_form_ray(np.ones(1))[0]
            alone = a.with_groups(one, np.zeros(a.robot.dof)).closed_form_ray(np.ones(1))[0]
        except UnboundedError:  # no envelope limits this group: it has room
            continue
        if room <= NO_ROOM * alone:
            stuck.append(c)
    return stuck


def _search(setup: _Setup):
    """Depth-first over the discrete groups, pruned as the module docstring proves safe."""
    discrete = len(setup.discrete)
    cheapest_rest = np.zeros(discrete + 1)  # the cheapest prices of groups d.. (frontier's 0)
    for d in reversed(range(discrete)):
        cheapest_rest[d] = cheapest_rest[d + 1] + setup.price(d, 0)
    counts = {"checks": 0, "subproblems": 0}

    def inner(picks):  # the continuous groups' optimum at a full choice (None: no groups)
        if not setup.continuous:
            return None
        counts["subproblems"] += 1
        if counts["subproblems"] > MAX_SUBPROBLEMS:
            raise SolverError(f"the catalogue search needs more than {MAX_SUBPROBLEMS} "
                              "continuous programs; give fewer options, or catalogues for "
                              "the continuous groups")
        found = _continuous_optimum(setup, picks)
        return False if found is None else found

    def cost_of(found):
        return 0.0 if found is None else (np.inf if found is False else found.total_cost)

    floor = cost_of(inner([]))  # V at the tightest options: no choice's V is below it
    best = {"cost": np.inf, "picks": None, "inner": None}

    def feasible(picks):
        counts["checks"] += 1
        if counts["checks"] > MAX_CHECKS:
            raise SolverError(f"the catalogue search needs more than {MAX_CHECKS:,} "
                              "feasibility checks; give fewer options per catalogue")
        return _feasible(setup, setup.t(picks))

    def visit(picks, paid):
        d = len(picks)
        if d == discrete:
            found = inner(picks)
            total = paid + cost_of(found)
            if total < best["cost"]:
                best.update(cost=total, picks=list(picks), inner=found)
            return
        size = len(setup.frontiers[d])
        lo, hi = 0, size - 1  # feasible options are a suffix; the last is feasible here
        while lo < hi:
            mid = (lo + hi) // 2
            if feasible([*picks, mid]):
                hi = mid
            else:
                lo = mid + 1
        for k in range(lo, size):  # cheapest feasible first
            bound = paid + setup.price(d, k) + cheapest_rest[d + 1] + floor
            if bound > best["cost"] + BOUND_SLACK * abs(best["cost"]):
                break  # later options are dearer
            visit([*picks, k], paid + setup.price(d, k))

    visit([], 0.0)
    if best["picks"] is None:  # V has no finite value even at the tightest options
        raise InfeasibleError("no catalogue choice leaves the continuous groups a tolerance "
                              "of finite cost: even at the tightest options their lower "
                              "bounds sit on an envelope's limit")
    return best["picks"], counts["checks"], counts["subproblems"], best["inner"]


def _relaxation(setup: _Setup) -> float | None:
    """The convex relaxation's optimum (module docstring); None if its program fails."""
    a = setup.allocator
    columns, prices, blocks = _option_columns(setup)
    n = len(columns)
    scales = []
    if setup.continuous:
        held = setup.continuous_allocator([])
        for c in range(len(setup.continuous)):
            try:
                alone = held.closed_form_ray(np.eye(len(setup.continuous))[c])[0]
            except UnboundedError:  # bounded above only by its process limit
                alone = np.inf
            scales.append(min(alone, setup.bounds.upper[c]))
        columns += [a.P[:, g] * s for g, s in zip(setup.continuous, scales, strict=True)]
    x = cp.Variable(len(columns), nonneg=True)
    extra = [cp.sum(x[b.start:b.stop]) == 1 for b in blocks]
    terms = [np.array(prices) @ x[:n]] if n else []
    for c, (model, s) in enumerate(zip(setup.costs, scales, strict=True)):
        g = setup.continuous[c]
        terms.append(setup.sizes[g] * cost_expression(model, x[n + c], s))
        if setup.bounds.lower[c] > 0:
            extra.append(x[n + c] >= setup.bounds.lower[c] / s)
        if np.isfinite(setup.bounds.upper[c]):
            extra.append(x[n + c] <= setup.bounds.upper[c] / s)
    scale = max(prices, default=1.0)
    try:
        a.solve_program(cp.Minimize(cp.sum(cp.hstack(terms)) / scale), x,
                        np.array(columns).T, extra, "catalogue relaxation")
    except (SolverError, InfeasibleError):
        return None
    return float(sum(float(np.ravel(t.value)[0]) for t in terms))


def _result(setup: _Setup, picks: list[int], inner: _Continuous | None, method: str,
            checks: int, subproblems: int, working: int,
            relaxation: float | None) -> CatalogueResult:
    a = setup.allocator
    group_t = np.zeros(len(a.groups.names))
    joint_costs = np.zeros(a.robot.dof)
    choices = {}
    for d, g in enumerate(setup.discrete):
        k = setup.frontiers[d][picks[d]]
        option = setup.catalogues[d].options[k]
        group_t[g] = option.tolerance
        joint_costs[list(a.groups.members[g])] = option.price
        choices[a.groups.names[g]] = Choice(k, option.name, option.tolerance, option.price)
    if inner is not None:
        group_t[setup.continuous] = inner.group_tolerances
        members = [j for g in setup.continuous for j in a.groups.members[g]]
        joint_costs[members] = inner.joint_costs[members]
    t = a.t0 + a.P @ group_t
    checks_by_envelope, worst = [], -np.inf
    for i, (envelope, A) in enumerate(zip(a.envelopes, a.rows, strict=True)):
        values, rows = envelope.utilisation(A, t, a.semantics)
        m = int(np.argmax(values))
        worst = max(worst, float(values[m]))
        checks_by_envelope.append(EnvelopeCheck(i, float(values[m]),
                                                a.active(i, int(rows[m]), m)))
    if not worst <= 1 + ACCEPTED:
        raise SolverError(f"the catalogue choice overruns an envelope (utilisation "
                          f"{worst:.9g}): a solver accepted what it should not have")
    combinations = int(np.prod([len(c.options) for c in setup.catalogues]))
    return CatalogueResult("min-cost", t, group_t, joint_costs, float(joint_costs.sum()),
                           worst, choices, relaxation, method, combinations, checks,
                           working, subproblems, checks_by_envelope,
                           {} if inner is None else inner.at_bound,
                           None if inner is None else inner.certificate)
