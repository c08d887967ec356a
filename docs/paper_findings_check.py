"""Re-measure the numbers of docs/paper-findings.md that the CLI does not print directly.

    python docs/paper_findings_check.py      (with toldesign installed; about 5 s)

1. the ceiling the absolute-value reading of eq. (17) puts on Table I's dq_R (section 2);
2. the spread of Table I in the paper's reading over 40 seeds of 500 samples, for the
   Z-X-Z wrist of problems/benhabib1987.toml and for a Z-Y-Z wrist (section 4): median,
   min .. max, whether the printed value lies inside min .. max ("inside") and whether
   some seed's value rounds to it at the table's five decimals ("rounds");
3. Table II: the wrist's tilt columns in the tool frame, and the three readings of eq. (26)
   against alpha_e / sqrt(2) and alpha_e / 2 (section 5).
"""

import math
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from toldesign import load_problem
from toldesign.synthesis.inverse import solve_rays

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
# As printed: Table I (c = 1.0 mm) k, dq_P* (m), dq_R* (rad); Table II alpha_e, dq_R* (rad).
TABLE_I = ((100, 0.00058, 0.00001), (10, 0.00058, 0.00006), (1, 0.00057, 0.00057),
           (0.1, 0.00042, 0.00420), (0.01, 0.00007, 0.00694), (0.001, 0.00001, 0.00707))
TABLE_II = ((0.001745, 0.001234), (0.003490, 0.002468), (0.008725, 0.006170))
SEEDS = range(40)
C = 1.0e-3  # pseudocube half-width, m


def with_seed(problem, seed):
    return problem.with_workspace(replace(problem.workspace, seed=seed))


def abs_ceiling(problem):
    print("1. Absolute-value reading of eq. (17): the ceiling on dq_R")
    J = problem.robot.jacobian(problem.configurations, "tool")[:, :3, :]  # dx, dy, dz rows
    prismatic, revolute = np.abs(J[:, :, :3]).sum(axis=2), np.abs(J[:, :, 3:]).sum(axis=2)
    print(f"   prismatic abs-row-sums over the samples: {prismatic.min():.6f} .. "
          f"{prismatic.max():.6f} (between 1 and sqrt 3 = {math.sqrt(3):.6f})")
    print(f"   R_max, largest revolute abs-row-sum: {revolute.max():.6f} m/rad")
    # printed dq_R(0.001) = 0.00707 means at most 0.007075; 0.00694 means at least 0.006935
    r_max = C / 0.007075 - 0.001 * math.sqrt(3)
    print(f"   from the printed k = 0.001 row: R_max >= {C / 0.007075:.6f} - 0.001 sqrt 3 = "
          f"{r_max:.6f}; so dq_R(0.01) <= c / (0.01 + R_max) = {C / (0.01 + r_max):.6f} rad "
          "(printed 0.00694)")
    exact = solve_rays(problem, "worst-case")[4].group_tolerances[1]
    print(f"   this robot, abs reading, 500 samples: dq_R(0.01) = {exact:.6f} rad\n")


def spread(problem, label):
    print(f"2. Table I, paper reading, seeds 0..39 x {problem.size} samples, {label}")
    runs = np.array([[r.group_tolerances for r in solve_rays(with_seed(problem, s), "paper")]
                     for s in SEEDS])  # (seed, k, [dq_P, dq_R])
    print("   k      group  printed  median      min .. max               median/printed-1"
          "  inside  rounds")
    for i, (k, *printed) in enumerate(TABLE_I):
        for g, name in enumerate(("dq_P", "dq_R")):
            v, p = runs[:, i, g], printed[g]
            inside = v.min() <= p <= v.max()
            rounds = v.min() <= p + 5e-6 and p - 5e-6 <= v.max()  # a seed prints as p (5 dp)
            print(f"   {k:<6g} {name}   {p:.5f}  {np.median(v):.8f}  {v.min():.8f} .. "
                  f"{v.max():.8f}  {np.median(v) / p - 1:+7.2%}            {inside!s:<6}  "
                  f"{rounds}")
    print()


def zyz(path):
    """The same problem with a Z-Y-Z wrist: rx(q5) -> ry(q5)."""
    with tempfile.TemporaryDirectory() as tmp:
        variant = Path(tmp) / "benhabib1987-zyz.toml"
        variant.write_text(path.read_text().replace("rx(q5)", "ry(q5)"))
        return load_problem(variant)


def table_two(problem):
    print("3. Table II (revolute joints, k_j = 1), dq_R in rad")
    Q = problem.configurations
    tilt = problem.robot.jacobian(Q, "tool")[:, 3:5, 3:]  # rx, ry rows; q4, q5, q6 columns
    q4, q5, q6 = tilt[:, :, 0], tilt[:, :, 1], tilt[:, :, 2]
    print(f"   tilt columns: |q6| <= {np.abs(q6).max():.1e}, | |q5| - 1 | <= "
          f"{np.abs(np.linalg.norm(q5, axis=1) - 1).max():.1e}, | |q4| - sin q5 | <= "
          f"{np.abs(np.linalg.norm(q4, axis=1) - np.sin(Q[:, 4])).max():.1e}, |q4 . q5| <= "
          f"{np.abs((q4 * q5).sum(axis=1)).max():.1e}; max sin q5 = {np.sin(Q[:, 4]).max():.7f}")
    for (alpha, printed), name in zip(TABLE_II, ("0.1", "0.2", "0.5"), strict=True):
        cone = load_problem(PROBLEMS / f"benhabib1987-cone-{name}deg.toml")
        got = {s: solve_rays(cone, s)[0].group_tolerances[0]
               for s in ("paper", "worst-case", "abs-bound")}
        print(f"   alpha_e {alpha}: printed {printed}, alpha_e/sqrt2 {alpha / math.sqrt(2):.7f}, "
              f"alpha_e/2 {alpha / 2:.7f}; "
              + ", ".join(f"{s} {v:.7f}" for s, v in got.items()))


if __name__ == "__main__":
    path = PROBLEMS / "benhabib1987.toml"
    problem = load_problem(path)
    abs_ceiling(problem)
    spread(problem, "Z-X-Z wrist (problems/benhabib1987.toml)")
    spread(zyz(path), "Z-Y-Z wrist (rx(q5) -> ry(q5))")
    table_two(problem)
