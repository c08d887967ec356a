"""Inverse analysis (paper section IV) as a convex program, and its closed form on rays.

The joint tolerances are t = t0 + P k s: `t0` the fixed tolerances of joints outside the
allocated groups, `P` (N, G) the group membership, `k` a direction (the paper's k_j) and `s`
the paper's effective tolerance dq_e. Every envelope piece (a row, or a sign vertex of a
Euclidean limit) must keep ||U s + W|| <= 1, U = piece (P k), W = piece t0, so along a ray
the largest s is the smallest positive root of |U|^2 s^2 + 2 (U.W) s + |W|^2 - 1 = 0 over
all pieces: the paper's eq. (26) "min over rows", exact for every semantics. The cvxpy
program (solved by Clarabel) must agree with it; both are checked against the numeric
utilisation at every configuration. The cross-check is asked for (`ray(cross_check=True)`):
the closed form carries its own check, the utilisation at every configuration (none above
1 + AGREEMENT, the limiting one at 1 - AGREEMENT or more: feasible, and no larger s is).
cvxpy is imported by the programs that use it, not with this module.
"""

import copy
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..analysis.direct import jacobians
from ..analysis.streaming import VIOLATION
from ..errors import InfeasibleError, SolverError, UnboundedError
from ..kinematics.robot import Robot
from ..model.envelopes import ROW_NAMES, Envelope
from ..model.groups import Groups
from ..model.semantics import Semantics, as_semantics

if TYPE_CHECKING:
    import cvxpy as cp

__all__ = ["AGREEMENT", "Active", "Allocator", "Ray", "RayResult", "fixed_overrun", "solve"]

AGREEMENT = 1e-6  # relative: cvxpy vs closed form, and the allowed utilisation overrun
UNBOUNDED_GAIN = 1e-12  # relative to the largest scaled row entry: round-off, not a limit
WORKING_SET_ROUNDS = 50
WORKING_SET_GROWTH = 64  # configurations added per envelope and round, worst first


@dataclass(frozen=True)
class Active:
    """Where an allocation is tight: envelope index, its limiting row, the configuration."""

    envelope: int
    row: str | None  # None: a Euclidean envelope, limited as a whole
    configuration: int

    def to_dict(self, envelopes: list[Envelope]) -> dict:
        """row: the limiting row's index in the envelope (None: Euclidean, as a whole)."""
        names = envelopes[self.envelope].row_names
        return {"envelope": self.envelope,
                "row": None if self.row is None else names.index(self.row),
                "component": self.row, "configuration": self.configuration}


@dataclass(frozen=True)
class RayResult:
    """The allocation along one ray t = t0 + P k s (paper cases 1 and 2)."""

    direction: np.ndarray  # k per group
    ratio: float | None  # k1 / k2 for two groups
    scale: float | None  # s = dq_e from the convex program; None: not cross-checked
    closed_form_scale: float  # the exact root, which the tolerances take
    tolerances: np.ndarray  # (N,) SI
    group_tolerances: np.ndarray  # (G,) SI
    utilisation: float  # the largest over all envelopes and configurations: 1 at the optimum
    active: Active

    def to_dict(self, joint_names, group_names, envelopes) -> dict:
        """scale: the convex program's s (null where it did not run: `cross_checked`
        false); closed_form_scale: the exact root, which the tolerances take."""
        return {"ratio": self.ratio,
                "direction": dict(zip(group_names, self.direction.tolist(), strict=True)),
                "scale": self.scale, "closed_form_scale": self.closed_form_scale,
                "cross_checked": self.scale is not None,
                "active": self.active.to_dict(envelopes),
                "tolerances": dict(zip(joint_names, self.tolerances.tolist(), strict=True)),
                "utilisation": self.utilisation}


@dataclass(frozen=True)
class Ray:
    """A ray to solve, t = t0 + P k s: k per group, and the ratio k1 / k2 it stands for (None:
    the problem's weights). `ray(allocator)` is `allocator.ray(k, ratio)`."""

    k: np.ndarray
    ratio: float | None = None
    cross_check: bool = False  # also solve the convex program, which must agree

    def __call__(self, allocator: "Allocator") -> RayResult:
        return allocator.ray(self.k, ratio=self.ratio, cross_check=self.cross_check)


class Allocator:
    """The envelopes' scaled rows over sampled configurations, built once, solved many times."""

    def __init__(self, robot: Robot, Q: np.ndarray, envelopes: list[Envelope], groups: Groups,
                 semantics: Semantics | str = "worst-case", fixed: np.ndarray | None = None):
        self.robot, self.Q, self.envelopes = robot, Q, envelopes
        self.groups, self.semantics = groups, as_semantics(semantics)
        self.t0 = np.zeros(robot.dof) if fixed is None else np.asarray(fixed, dtype=float)
        self.P = groups.matrix(robot.dof)
        J = jacobians(robot, Q, envelopes)
        self.rows = [e.scaled_rows(J[e.frame]) for e in envelopes]
        # each envelope's rows' magnitude: what "no limit" is judged against, envelope by
        # envelope (scale-free: a 10 m sphere's rows beside a 1e-13 rad triangle's)
        self.gains = [float(np.abs(A).max()) if A.size else 0.0 for A in self.rows]
        self.gain = max(self.gains, default=0.0)
        self._check_fixed()

    def utilisation(self, t: np.ndarray) -> tuple[float, Active]:
        """Largest utilisation of tolerances t over every envelope and configuration."""
        best, where = -1.0, None
        for i, (envelope, A) in enumerate(zip(self.envelopes, self.rows, strict=True)):
            values, rows = envelope.utilisation(A, t, self.semantics)
            m = int(np.argmax(values))
            if where is None or not values[m] <= best:  # NaN wins: it must be seen
                best, where = float(values[m]), (i, int(rows[m]), m)
        i, row, m = where
        return best, self.active(i, row, m)

    def closed_form_ray(self, k: np.ndarray) -> tuple[float, Active]:
        """Largest s with every envelope met by t0 + P k s, and the piece that stops it."""
        direction = self.P @ np.asarray(k, dtype=float)
        best, where = np.inf, None
        for i, (envelope, A) in enumerate(zip(self.envelopes, self.rows, strict=True)):
            moving = np.flatnonzero(((direction != 0) | (self.t0 != 0))
                                    & np.any(A != 0, axis=(0, 1)))  # other joints add nothing
            if not moving.size:
                continue
            step = max(1, 2**16 // envelope.pieces(A[:1, :, moving], self.semantics).shape[1])
            floor = UNBOUNDED_GAIN * self.gains[i] * float(np.abs(direction).max())
            for start in range(0, len(A), step):  # bounded memory: pieces are M x K x r x N
                pieces = envelope.pieces(A[start:start + step, :, moving], self.semantics)
                roots = _roots(pieces @ direction[moving], pieces @ self.t0[moving], floor)
                m, piece = np.unravel_index(np.argmin(roots), roots.shape)
                if roots[m, piece] < best:
                    best = float(roots[m, piece])
                    where = (i, -1 if envelope.euclidean else piece, start + m)
        if not np.isfinite(best):
            names = [self.robot.joint_names[j] for j in np.flatnonzero(direction)]
            raise UnboundedError(f"no envelope limits joints {', '.join(names)} along the "
                                 f"direction k = {np.asarray(k).tolist()}: their tolerances are "
                                 "unbounded there; add an envelope that does, or hold them at "
                                 "fixed tolerances")
        return best, self.active(*where)

    def solve_program(self, objective, x: "cp.Variable", T: np.ndarray, extra: list, what: str,
                      working_set: bool = True, working: list[np.ndarray] | None = None
                      ) -> list[list["cp.Constraint"]]:
        """Solve `objective` subject to every envelope at every configuration, t = t0 + T x.

        With `working_set`, the program holds only a few configurations per envelope (each
        envelope's `seeds`, or `working`, a list of index arrays grown in place: a caller
        solving again over the same configurations starts where this ends): solve, check
        all M with the numeric utilisation, add the violated ones, repeat. Its optimum is
        the all-rows optimum (the rows left out are satisfied). Returns, per envelope, the
        constraints of the final program (their duals are the envelopes' shadow prices).
        """
        import cvxpy as cp

        from .constraints import envelope_constraints

        M = len(self.Q)
        if not working_set:
            working = [np.arange(M) for _ in self.envelopes]
        elif working is None:
            working = [self.seeds(i, T) for i in range(len(self.envelopes))]
        for _ in range(WORKING_SET_ROUNDS):
            per_envelope = [envelope_constraints(e, A[idx], self.semantics, T, self.t0, x)
                            for e, A, idx in zip(self.envelopes, self.rows, working, strict=True)]
            solve(cp.Problem(objective, sum(per_envelope, []) + extra), what)
            if not self.grow(working, self.t0 + T @ np.maximum(x.value, 0.0)):
                return per_envelope
        raise SolverError(f"the {what} program's working set did not settle in "
                          f"{WORKING_SET_ROUNDS} rounds")

    def grow(self, working: list[np.ndarray], t: np.ndarray, slack: float = VIOLATION
             ) -> bool:
        """Add to each envelope's working set (in place) the configurations that tolerances
        t violate (utilisation above 1 + slack), worst first, WORKING_SET_GROWTH at most;
        whether any was added."""
        grown = False
        for i, (envelope, A) in enumerate(zip(self.envelopes, self.rows, strict=True)):
            values = envelope.utilisation(A, t, self.semantics)[0]
            violated = np.setdiff1d(np.flatnonzero(values > 1 + slack), working[i])
            if violated.size:
                worst_first = violated[np.argsort(values[violated])[::-1]]
                working[i] = np.union1d(working[i], worst_first[:WORKING_SET_GROWTH])
                grown = True
        return grown

    def seeds(self, envelope: int, T: np.ndarray) -> np.ndarray:
        """Configurations where envelope `envelope` is worst along each column of T, and all."""
        e, A = self.envelopes[envelope], self.rows[envelope]
        directions = [T[:, c] for c in range(T.shape[1])] + [T.sum(axis=1)]
        return np.unique([int(np.argmax(e.utilisation(A, self.t0 + d, self.semantics)[0]))
                          for d in directions])

    def unconstrained_groups(self) -> list[int]:
        """Groups that no envelope row depends on, at any sampled configuration."""
        moved = np.zeros(self.robot.dof, dtype=bool)  # per joint: some envelope sees it
        for A, gain in zip(self.rows, self.gains, strict=True):
            if A.size:
                moved |= np.abs(A).max(axis=(0, 1)) > UNBOUNDED_GAIN * gain
        return [g for g, joints in enumerate(self.groups.members)
                if not moved[list(joints)].any()]

    def unbounded_error(self, groups: list[int], hint: str) -> UnboundedError:
        joints = ", ".join(self.robot.joint_names[j] for g in groups
                           for j in self.groups.members[g])
        names = ", ".join(repr(self.groups.names[g]) for g in groups)
        return UnboundedError(f"joints {joints} (group {names}) move no envelope at any "
                              f"sampled configuration, so their tolerance is unbounded: {hint}")

    def ray(self, k, ratio: float | None = None, working_set: bool = True,
            cross_check: bool = False) -> RayResult:
        """Paper cases 1 and 2: maximise s with t = t0 + P k s, in closed form; with
        `cross_check` also as a convex program, which must agree with it."""
        k = np.asarray(k, dtype=float)
        free = self.unconstrained_groups()
        if free:
            raise self.unbounded_error(free, "add an envelope they move, or leave them out "
                                             "of allocation.groups (held at allocation.fixed)")
        closed, _ = self.closed_form_ray(k)
        direction = self.P @ k
        scale = self._program_ray(direction, working_set) if cross_check else None
        if scale is not None and abs(scale - closed) > AGREEMENT * closed:
            raise SolverError(f"the convex program gave s = {scale:.9g}, the closed form "
                              f"{closed:.9g}: relative gap above {AGREEMENT:g}")
        # the tolerances from the exact root: the interior-point optimum, which agrees with it,
        # sits within the solver's tolerance (~1e-9 relative on second-order cones) of it
        t = self.t0 + direction * closed
        worst, active = self.utilisation(t)
        if worst > 1 + AGREEMENT:
            raise SolverError(f"the solution overruns envelope {active.envelope} "
                              f"(utilisation {worst:.9g})")
        if worst < 1 - AGREEMENT:  # the root must sit on the boundary: else a larger s fits
            raise SolverError(f"the closed-form ray stops at utilisation {worst:.9g}, short "
                              "of the boundary")
        return RayResult(k, ratio, scale, closed, t, k * closed, worst, active)

    def _program_ray(self, direction: np.ndarray, working_set: bool) -> float:
        """The largest s along `direction` as a convex program (cvxpy, Clarabel)."""
        import cvxpy as cp

        # Scale so that the solver's variable is near 1: s = s_ref * sigma.
        s_ref = 1.0 / max(float(np.abs(A @ direction).max()) for A in self.rows)
        sigma = cp.Variable(1, nonneg=True)
        self.solve_program(cp.Maximize(sigma[0]), sigma, (direction * s_ref)[:, None], [], "ray",
                           working_set)
        return float(sigma.value[0]) * s_ref

    def with_groups(self, groups: Groups, fixed: np.ndarray) -> "Allocator":
        """The same rows (no Jacobian recomputed) allocating `groups`, the other joints held
        at `fixed`; the caller has checked that `fixed` alone meets every envelope."""
        other = copy.copy(self)
        other.groups, other.P = groups, groups.matrix(self.robot.dof)
        other.t0 = np.asarray(fixed, dtype=float)
        return other

    def active(self, envelope: int, row: int, configuration: int) -> Active:
        """Name the limiting row of envelope `envelope` at `configuration`."""
        e = self.envelopes[envelope]
        name = None if e.euclidean or row < 0 else ROW_NAMES[e.rows[row]]
        return Active(envelope, name, int(configuration))

    def _check_fixed(self) -> None:
        if not np.any(self.t0):
            return
        worst, active = self.utilisation(self.t0)
        if worst > 1:
            raise fixed_overrun(self.robot, self.envelopes, self.t0, active.envelope, worst,
                                active.configuration)


def fixed_overrun(robot: Robot, envelopes: list[Envelope], t0: np.ndarray, envelope: int,
                  utilisation: float, sample: int) -> InfeasibleError:
    """The error for fixed tolerances t0 that alone overrun `envelope` at `sample`."""
    names = [robot.joint_names[j] for j in np.flatnonzero(t0)]
    return InfeasibleError(
        f"the fixed tolerances of {', '.join(names)} alone overrun envelope {envelope} "
        f"({envelopes[envelope].label}) with utilisation {utilisation:.4g} at sample "
        f"{sample}: loosen it or tighten them")


def _roots(U: np.ndarray, W: np.ndarray, floor: float) -> np.ndarray:
    """Smallest positive s with ||U s + W|| = 1 per piece (U, W: (..., r)); inf where the
    piece does not grow along the ray (||U|| <= floor: round-off, not a limit).

    With u = U / ||U|| (||U|| computed without overflow), s = (-u.W + sqrt((u.W)^2 - |W|^2
    + 1)) / ||U||: no square of U, so rows of any magnitude (a 1e-200 m sphere) are exact.
    """
    largest = np.abs(U).max(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        size = largest * np.linalg.norm(U / np.where(largest > 0, largest, 1.0)[..., None],
                                        axis=-1)
        u = U / np.where(size > 0, size, 1.0)[..., None]
        uw, ww = (u * W).sum(-1), (W * W).sum(-1)
        root = (-uw + np.sqrt(np.maximum(uw**2 - (ww - 1), 0))) / size
        return np.where(size > floor, root, np.inf)


# Clarabel's default step (0.99 of the way to the cone boundary) can stall ("insufficient
# progress") on mixes of exponential and second-order cones whose optimum sits at a bound;
# shorter steps get through (measured on the Stanford arm with five cost models).
STEP_FRACTIONS = (0.99, 0.8, 0.5)
# Tighter than Clarabel's 1e-8: the scaled programs reach it, and optima that sit on nearly
# flat costs are only located to ~sqrt(tolerance) in the tolerances themselves.
ACCURACY = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


def solve(problem: "cp.Problem", what: str) -> None:
    """Solve with Clarabel, retrying with shorter steps; failure is a ToldesignError."""
    import cvxpy as cp

    for step in STEP_FRACTIONS:
        with warnings.catch_warnings():  # an inaccurate solution is retried, then judged
            warnings.simplefilter("ignore", UserWarning)
            try:
                problem.solve(solver=cp.CLARABEL, max_step_fraction=step, **ACCURACY)
            except cp.error.SolverError:
                continue
            except ValueError as exc:  # cvxpy refuses NaN or infinite data
                raise SolverError(f"the {what} program has unusable data ({exc}); a cost or "
                                  "an envelope overflows at these scales") from None
        if problem.status in (cp.OPTIMAL, cp.INFEASIBLE, cp.UNBOUNDED):
            break
    if problem.status == cp.UNBOUNDED:
        raise UnboundedError(f"the {what} program is unbounded")
    if problem.status == cp.INFEASIBLE:
        raise InfeasibleError(f"the {what} program is infeasible")
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise SolverError(f"Clarabel could not solve the {what} program (status "
                          f"{problem.status}) even with shorter steps")
