"""CI check against the paper's printed Tables I and II (Benhabib et al. 1987, section V).

Tolerances, and why:
- Table I, 3 %: the paper's 500 configurations are random and unknown, so ours (seed 1987)
  are another draw. Over 40 seeds the median of every entry is within 0.6 % of the printed
  value and the printed values lie inside the seeds' spread (shared/notes/paper-findings.md,
  section 2); the printed values are rounded to 1-2 significant digits (0.00057 is 0.000565
  .. 0.000575, +-0.9 %). 3 % covers both. Only informative entries are held to it: dq_P for
  k >= 1 and dq_R for k < 1; the other is the ratio times it, printed with one digit.
- Table II, 0.1 %: dq_R = alpha_e / sqrt(2) in the paper's reading (the worst sampled
  configuration approaches it), printed to four digits (+-0.04 %).
- The exact worst case is a bound the paper's reading is not, so it is never above it.
- paper_overrun: at 400 000 configurations the printed Table I tolerances reach 1.006, 1.067,
  1.317 and 1.101 at k = 100, 1, 0.1, 0.01 (paper-findings.md, section 3). Sampling can only
  under-estimate a maximum; 20 000 configurations come within 0.001 of it here, so 0.01.
"""

import numpy as np
import pytest

from toldesign.app.reproduce import TABLE_I, TABLE_II, table_one, table_two

FINDINGS_OVERRUN = {100: 1.006, 1: 1.067, 0.1: 1.317, 0.01: 1.101}


@pytest.fixture(scope="module")
def table1(problems):
    return table_one(problems["benhabib1987"], overrun_samples=20_000)


@pytest.fixture(scope="module")
def table2(problems):
    return table_two([problems[f"benhabib1987-cone-{a}deg"] for a in ("0.1", "0.2", "0.5")])


def test_table_one_in_the_papers_reading(table1):
    assert [r.k for r in table1] == [k for k, _, _ in TABLE_I]
    for row in table1:
        informative = 0 if row.k >= 1 else 1
        assert row.paper_reading[informative] == pytest.approx(row.paper[informative], rel=0.03)
        assert row.paper_reading[1 - informative] == pytest.approx(
            row.paper_reading[informative] * (row.k if informative else 1 / row.k), rel=1e-9)


def test_table_two_in_the_papers_reading(table2):
    for row, (alpha_e, printed) in zip(table2, TABLE_II, strict=True):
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
