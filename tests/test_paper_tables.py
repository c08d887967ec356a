"""CI check against the paper's printed Tables I and II (Benhabib et al. 1987, section V).

Tolerances, and why:
- Table I, 3 %: the paper's 500 configurations are random and unknown, so ours (seed 1987)
  are another draw. Over 40 seeds the median of every entry is within 0.6 % of the printed
  value and the printed values lie inside the seeds' spread (shared/notes/paper-findings.md,
  section 2); the printed values are rounded to 1-2 significant digits (0.00057 is 0.000565
  .. 0.000575, +-0.9 %). 3 % covers both. Entries printed with one digit (dq_R for k >= 10,
  dq_P for k = 0.001: the ratio times the other) are held to their printed precision
  instead, half a unit of the last printed digit, 0.5e-5 (measured worst 4.2e-6, k = 100).
- Table II, 0.1 %: dq_R = alpha_e / sqrt(2) in the paper's reading (the worst sampled
  configuration approaches it), printed to four digits (+-0.04 %).
- The exact worst case is a bound the paper's reading is not, so it is never above it.
- paper_overrun: at 400 000 configurations the printed Table I tolerances reach 1.006, 1.067,
  1.317 and 1.101 at k = 100, 1, 0.1, 0.01 (paper-findings.md, section 3). Sampling can only
  under-estimate a maximum; 20 000 configurations come within 0.001 of it here, so 0.01. It
  is also recomputed here: by brute-force vertex enumeration on the same 20 000 samples
  (rounding only, 1e-12), and on 20 000 fresh ones with finite-difference Jacobians (another
  draw of the same maximum: within 2.1e-4 measured, so 0.01 as above).
"""

import numpy as np
import pytest
from helpers import brute_force, fd_jacobian, reference_sample

from toldesign.app.reproduce import OVERRUN_SEED, table_one, table_two

# As printed in the paper (section V), in SI: k = k1/k2, dq_P (m), dq_R (rad) ...
PRINTED_TABLE_I = ((100, 0.00058, 0.00001), (10, 0.00058, 0.00006), (1, 0.00057, 0.00057),
                   (0.1, 0.00042, 0.00420), (0.01, 0.00007, 0.00694),
                   (0.001, 0.00001, 0.00707))
# ... and alpha_e (rad), dq_R (rad)
PRINTED_TABLE_II = ((0.001745, 0.001234), (0.003490, 0.002468), (0.008725, 0.006170))
FINDINGS_OVERRUN = {100: 1.006, 1: 1.067, 0.1: 1.317, 0.01: 1.101}


@pytest.fixture(scope="module")
def table1(problems):
    return table_one(problems["benhabib1987"], overrun_samples=20_000)


@pytest.fixture(scope="module")
def table2(problems):
    return table_two([problems[f"benhabib1987-cone-{a}deg"] for a in ("0.1", "0.2", "0.5")])


def test_table_one_in_the_papers_reading(table1):
    assert len(table1) == len(PRINTED_TABLE_I)
    for row, (k, dq_p, dq_r) in zip(table1, PRINTED_TABLE_I, strict=True):
        assert row.k == k and row.paper == (dq_p, dq_r)  # the module's copy of the table
        for got, printed in zip(row.paper_reading, (dq_p, dq_r), strict=True):
            assert got == pytest.approx(printed, rel=0.03, abs=0.5e-5)


def test_table_two_in_the_papers_reading(table2):
    assert len(table2) == len(PRINTED_TABLE_II)
    for row, (alpha_e, printed) in zip(table2, PRINTED_TABLE_II, strict=True):
        assert (row.alpha_e, row.paper) == (alpha_e, printed)  # the module's copy
        assert row.paper_reading == pytest.approx(printed, rel=1e-3)
        assert row.paper_reading == pytest.approx(alpha_e / np.sqrt(2), rel=1e-3)


def test_worst_case_never_above_the_papers_reading(table1, table2):
    for row in table1:
        assert row.worst_case[0] <= row.paper_reading[0] * (1 + 1e-9)
        assert row.worst_case[1] <= row.paper_reading[1] * (1 + 1e-9)
    assert any(r.worst_case[0] < 0.8 * r.paper_reading[0] for r in table1)  # k = 0.1: -23 %
    for row in table2:
        assert row.worst_case <= row.paper_reading * (1 + 1e-9)


def test_paper_overrun(table1):
    by_k = {r.k: r.paper_overrun for r in table1}
    for k, expected in FINDINGS_OVERRUN.items():
        assert by_k[k] == pytest.approx(expected, abs=0.01)


def test_paper_overrun_by_brute_force(problems, table1):
    # Measured at k = 0.1: 1.316508 (code), 1.316508 (brute force, same samples), 1.316480
    # (fresh samples, FD Jacobians).
    problem = problems["benhabib1987"]
    robot, (cube,) = problem.robot, problem.envelopes
    same = reference_sample(robot.limits, 20_000, "random", OVERRUN_SEED)
    fresh = reference_sample(robot.limits, 20_000, "random", 4242)
    J_same, J_fresh = robot.jacobian(same, "tool"), fd_jacobian(robot, fresh, "tool")
    for row, (k, dq_p, dq_r) in zip(table1, PRINTED_TABLE_I, strict=True):
        assert row.k == k
        t = np.array([dq_p] * 3 + [dq_r] * 3)
        assert row.paper_overrun == pytest.approx(brute_force(cube, J_same, t).max(), rel=1e-12)
        assert brute_force(cube, J_fresh, t).max() == pytest.approx(row.paper_overrun, abs=0.01)
