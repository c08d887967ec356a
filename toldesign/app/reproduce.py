"""The paper's Tables I and II, recomputed in its reading and in the exact worst case.

The numerics are imported where the tables are computed: the command line reads this
module's constants (its --help) at every start."""

from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..errors import InputError

if TYPE_CHECKING:
    from ..model.problem import Problem

__all__ = ["OVERRUN_SAMPLES", "TABLE_I", "TABLE_II", "Reproduction", "TableOneRow",
           "TableTwoRow", "reproduce", "table_one", "table_two"]

# Table I (c = 1.0 mm pseudocube): k = k1/k2, dq_P* (m), dq_R* (rad), as printed.
TABLE_I = ((100, 0.00058, 0.00001), (10, 0.00058, 0.00006), (1, 0.00057, 0.00057),
           (0.1, 0.00042, 0.00420), (0.01, 0.00007, 0.00694), (0.001, 0.00001, 0.00707))
# Table II (pseudocone on z_t, revolute joints, k_j = 1): alpha_e (rad), dq_R* (rad).
TABLE_II = ((0.001745, 0.001234), (0.003490, 0.002468), (0.008725, 0.006170))
OVERRUN_SAMPLES = 400_000
PROBLEMS = ("benhabib1987", "benhabib1987-cone-0.1deg", "benhabib1987-cone-0.2deg",
            "benhabib1987-cone-0.5deg")  # whose expectations hold the tables as printed
OVERRUN_SEED = 20261213


@dataclass(frozen=True)
class TableOneRow:
    k: float
    paper: tuple[float, float]  # (dq_P, dq_R) as printed
    paper_reading: tuple[float, float]
    worst_case: tuple[float, float]
    paper_overrun: float  # largest worst-case utilisation of the printed tolerances


@dataclass(frozen=True)
class TableTwoRow:
    alpha_e: float
    paper: float
    paper_reading: float
    worst_case: float


def table_one(problem: "Problem", overrun_samples: int = OVERRUN_SAMPLES) -> list[TableOneRow]:
    """Table I from `problem` (its groups: prismatic, revolute; its ratios: the table's k)."""
    import numpy as np

    from ..analysis.streaming import verify
    from ..kinematics import workspace

    ratios = [k for k, _, _ in TABLE_I]
    if problem.allocation.ratios != tuple(ratios):
        raise InputError("problem", f"{problem.name} does not sweep Table I's ratios {ratios}")
    paper = problem.solve("paper").results
    exact = problem.solve("worst-case").results
    fresh = workspace.Sampler(problem.robot.limits, overrun_samples, "random", OVERRUN_SEED)
    P = problem.allocation.groups.matrix(problem.robot.dof)
    rows = []
    for (k, dq_p, dq_r), ours, worst in zip(TABLE_I, paper, exact, strict=True):
        per_envelope, _, _ = verify(problem.robot, fresh, problem.envelopes,
                                    P @ np.array([dq_p, dq_r]), "worst-case")
        overrun = max(w.utilisation for w in per_envelope)
        rows.append(TableOneRow(k, (dq_p, dq_r), _pair(ours.group_tolerances),
                                _pair(worst.group_tolerances), overrun))
    return rows


def table_two(cones: list["Problem"]) -> list[TableTwoRow]:
    """Table II from one pseudocone problem per printed alpha_e, in the table's order."""
    import numpy as np

    rows = []
    for (alpha_e, dq_r), problem in zip(TABLE_II, cones, strict=True):
        if [e.kind for e in problem.envelopes] != ["cone"] or not np.isclose(
                problem.envelopes[0].limits[0], alpha_e, rtol=1e-12):
            raise InputError("problem", f"{problem.name} is not Table II's cone "
                                        f"alpha_e = {alpha_e}")
        (ours,), (worst,) = problem.solve("paper").results, problem.solve("worst-case").results
        rows.append(TableTwoRow(alpha_e, dq_r, float(ours.group_tolerances[0]),
                                float(worst.group_tolerances[0])))
    return rows


def _pair(values) -> tuple[float, float]:
    return float(values[0]), float(values[1])


@dataclass(frozen=True)
class Reproduction:
    """Tables I and II side by side with the paper: printed, its reading, exact."""

    table_one: list[TableOneRow]
    table_two: list[TableTwoRow]
    overrun_samples: int

    def to_dict(self) -> dict:
        pair = ("dq_p", "dq_r")
        return {
            "overrun_samples": self.overrun_samples,
            "table1": [{"k": r.k, "paper": dict(zip(pair, r.paper, strict=True)),
                        "paper_reading": dict(zip(pair, r.paper_reading, strict=True)),
                        "worst_case": dict(zip(pair, r.worst_case, strict=True)),
                        "paper_overrun": r.paper_overrun} for r in self.table_one],
            "table2": [{"alpha_e": r.alpha_e, "paper": {"dq_r": r.paper},
                        "paper_reading": {"dq_r": r.paper_reading},
                        "worst_case": {"dq_r": r.worst_case}} for r in self.table_two]}


def reproduce(overrun_samples: int = OVERRUN_SAMPLES) -> Reproduction:
    """Tables I and II on the bundled paper problems."""
    from ..model.loader import load_problem

    one = table_one(load_problem(PROBLEMS[0]), overrun_samples)
    two = table_two([load_problem(name) for name in PROBLEMS[1:]])
    return Reproduction(one, two, overrun_samples)
