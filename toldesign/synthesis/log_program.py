"""The same program solved by IPOPT (through CasADi): the second and third forms.

When the cone program's answer fails its certificate (costs or weights spanning many orders
of magnitude, optima that sit near t = 0), the program is solved again with the groups'
tolerances x = d * exp(u), where every group is resolved to relative precision however
small; and, if that fails too, with x = d * u, the convex program itself, where t = 0 is
reachable (a cost finite at t = 0 may want it, and in log variables its slope vanishes
there). The envelope pieces enter as smooth constraints ||U_i x + W_i||^2 <= 1 over a
working set of configurations (grown from the start's worst by the numeric check of every
configuration until none is violated).
"""

import casadi as ca
import numpy as np

from ..errors import SolverError
from ..model.groups import Bounds
from .allocator import Allocator

__all__ = ["solve_in_logs"]

FLOOR = 1e-300  # the smallest tolerance relative to d the program resolves
ROUNDS = 20
OPTIONS = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
           "show_eval_warnings": False,
           "ipopt.tol": 1e-12, "ipopt.acceptable_tol": 1e-9, "ipopt.max_iter": 3000,
           "ipopt.mu_strategy": "adaptive", "ipopt.nlp_scaling_method": "none",
           "ipopt.bound_relax_factor": 0.0}  # no overrun: its answers pass analyze as solved


def solve_in_logs(allocator: Allocator, objective, d: np.ndarray, bounds: Bounds,
                  start: np.ndarray, logs: bool = True):
    """Group tolerances x minimising objective(x) (a CasADi expression builder, already
    scaled to be near 1) subject to every envelope at every configuration and the bounds,
    from x = start; and per envelope the sum of its constraints' multipliers (in the
    objective's units, per unit of ||.||^2: loosening an envelope by 1 % raises that bound
    by 2 %, to first order)."""
    G = len(d)
    u = ca.SX.sym("u", G)
    if logs:  # x = d exp(u): every group resolved to relative precision, however small
        x = d * ca.exp(u)
        lower = np.log(np.maximum(bounds.lower / d, FLOOR))
        upper = np.log(bounds.upper / d)  # +inf without a limit: the envelopes bound it
        u0 = np.clip(np.log(np.maximum(start / d, FLOOR)), lower, upper)
    else:  # x = d u: convex, and t = 0 reachable (a cost finite there may want it)
        x = d * u
        lower, upper = bounds.lower / d, bounds.upper / d
        u0 = np.clip(start / d, np.maximum(lower, 1e-6), np.minimum(upper, 1.0))
    M = len(allocator.Q)
    working = [np.array([int(np.argmax(e.utilisation(A, allocator.t0 + allocator.P @ start,
                                                      allocator.semantics)[0]))])
               for e, A in zip(allocator.envelopes, allocator.rows, strict=True)]
    f = objective(x)
    for _ in range(ROUNDS):
        blocks = [_pieces(allocator, i, idx, x) for i, idx in enumerate(working)]
        g = ca.vertcat(*blocks)
        solver = ca.nlpsol("log_program", "ipopt", {"x": u, "f": f, "g": g}, OPTIONS)
        found = solver(x0=u0, lbx=lower, ubx=upper, ubg=0.0)
        status = solver.stats()["return_status"]
        if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            raise SolverError(f"IPOPT could not solve the program ({status})")
        u0 = np.asarray(found["x"]).ravel()
        x_value = d * np.exp(u0) if logs else d * np.maximum(u0, 0.0)
        if not allocator.grow(working, allocator.t0 + allocator.P @ x_value):
            multipliers = np.asarray(found["lam_g"]).ravel()
            ends = np.cumsum([b.numel() for b in blocks])
            return x_value, np.array([chunk.sum() for chunk in np.split(multipliers, ends[:-1])])
    raise SolverError(f"the IPOPT program's working set did not settle in {ROUNDS} "
                      f"rounds over {M:,} configurations")


def _pieces(allocator: Allocator, envelope: int, configurations: np.ndarray, x) -> ca.SX:
    """||U_i x + W_i||^2 - 1 for every piece of `envelope` at `configurations`."""
    e, A = allocator.envelopes[envelope], allocator.rows[envelope][configurations]
    P = e.pieces(A, allocator.semantics)  # (m, K, r, N)
    m, K, r, _ = P.shape
    U, W = P @ allocator.P, P @ allocator.t0  # (m, K, r, G), (m, K, r)
    G = U.shape[-1]
    # the same piece at many configurations (a joint axis that the envelope sees alike
    # everywhere) is one constraint: repeated ones leave IPOPT's step equations singular
    pieces = np.unique(np.concatenate([U.reshape(m * K, r * G), W.reshape(m * K, r)], axis=1),
                       axis=0)
    count = len(pieces)
    U, W = pieces[:, :r * G].reshape(count * r, G), pieces[:, r * G:].reshape(count * r)
    values = ca.mtimes(ca.DM(U), x) + ca.DM(W)
    squares = ca.reshape(values * values, r, count)  # column j: piece j's r squares
    return ca.sum1(squares).T - 1
