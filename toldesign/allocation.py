"""Inverse analysis (paper section IV) as a convex program, and its closed form on rays.

The joint tolerances are t = t0 + P k s: `t0` the fixed tolerances of joints outside the
allocated groups, `P` (N, G) the group membership, `k` a direction (the paper's k_j) and `s`
the paper's effective tolerance dq_e. Every envelope piece (a row, or a sign vertex of a
Euclidean limit) must keep ||U s + W|| <= 1, U = piece (P k), W = piece t0, so along a ray
the largest s is the smallest positive root of |U|^2 s^2 + 2 (U.W) s + |W|^2 - 1 = 0 over
all pieces: the paper's eq. (26) "min over rows", exact for every semantics. The cvxpy
program (solved by Clarabel) must agree with it; both are checked against the numeric
utilisation at every configuration.
"""

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from .direct import jacobians
from .envelopes import ROW_NAMES, Envelope, Semantics
from .errors import InfeasibleError, SolverError, UnboundedError
from .robot import Robot

AGREEMENT = 1e-6  # relative: cvxpy vs closed form, and the allowed utilisation overrun
UNBOUNDED_GAIN = 1e-9  # a joint whose scaled rows stay below this may move 1e9 m or rad


@dataclass(frozen=True)
class Groups:
    """Joints sharing one tolerance: `members[g]` are joint indices of group `names[g]`."""

    names: tuple[str, ...]
    members: tuple[tuple[int, ...], ...]

    def matrix(self, dof: int) -> np.ndarray:
        P = np.zeros((dof, len(self.names)))
        for g, joints in enumerate(self.members):
            P[list(joints), g] = 1.0
        return P

    @classmethod
    def each_joint(cls, robot: Robot) -> "Groups":
        return cls(tuple(robot.joint_names), tuple((j,) for j in range(robot.dof)))


@dataclass(frozen=True)
class Active:
    """Where an allocation is tight: envelope index, its limiting row, the configuration."""

    envelope: int
    row: str | None  # None: a Euclidean envelope, limited as a whole
    configuration: int


@dataclass(frozen=True)
class RayResult:
    direction: np.ndarray  # k per group
    ratio: float | None  # k1 / k2 for two groups
    scale: float  # s = dq_e from the convex program
    closed_form_scale: float
    tolerances: np.ndarray  # (N,) SI
    group_tolerances: np.ndarray  # (G,) SI
    utilisation: float  # the largest over all envelopes and configurations: 1 at the optimum
    active: Active


class Allocator:
    """The envelopes' scaled rows over sampled configurations, built once, solved many times."""

    def __init__(self, robot: Robot, Q: np.ndarray, envelopes: list[Envelope], groups: Groups,
                 semantics: Semantics = "worst-case", fixed: np.ndarray | None = None):
        self.robot, self.Q, self.envelopes = robot, Q, envelopes
        self.groups, self.semantics = groups, semantics
        self.t0 = np.zeros(robot.dof) if fixed is None else np.asarray(fixed, dtype=float)
        self.P = groups.matrix(robot.dof)
        J = jacobians(robot, Q, envelopes)
        self.rows = [e.scaled_rows(J[e.frame]) for e in envelopes]
        self._check_bounded()
        self._check_fixed()

    def utilisation(self, t: np.ndarray) -> tuple[float, Active]:
        """Largest utilisation of tolerances t over every envelope and configuration."""
        best, where = -1.0, None
        for i, (envelope, A) in enumerate(zip(self.envelopes, self.rows, strict=True)):
            values, rows = envelope.utilisation(A, t, self.semantics)
            m = int(np.argmax(values))
            if values[m] > best:
                best, where = float(values[m]), (i, int(rows[m]), m)
        i, row, m = where
        return best, self._active(i, row, m)

    def closed_form_ray(self, k: np.ndarray) -> tuple[float, Active]:
        """Largest s with every envelope met by t0 + P k s, and the piece that stops it."""
        direction = self.P @ np.asarray(k, dtype=float)
        best, where = np.inf, None
        for i, (envelope, A) in enumerate(zip(self.envelopes, self.rows, strict=True)):
            pieces = envelope.pieces(A, self.semantics)  # (M, K, r, N)
            U, W = pieces @ direction, pieces @ self.t0  # (M, K, r)
            uu, uw, ww = (U * U).sum(-1), (U * W).sum(-1), (W * W).sum(-1)
            with np.errstate(divide="ignore", invalid="ignore"):
                roots = np.where(uu > 0, (-uw + np.sqrt(np.maximum(uw**2 - uu * (ww - 1), 0)))
                                 / uu, np.inf)
            m, piece = np.unravel_index(np.argmin(roots), roots.shape)
            if roots[m, piece] < best:
                best, where = float(roots[m, piece]), (i, -1 if envelope.euclidean else piece, m)
        if not np.isfinite(best):
            names = [self.robot.joint_names[j] for j in np.flatnonzero(direction)]
            raise UnboundedError(f"no envelope depends on joints {', '.join(names)}: their "
                                 "tolerance is unbounded; add an envelope they move, or give "
                                 "them fixed tolerances instead")
        return best, self._active(*where)

    def ray(self, k, ratio: float | None = None) -> RayResult:
        """Paper cases 1 and 2: maximise s with t = t0 + P k s, as a convex program."""
        k = np.asarray(k, dtype=float)
        closed, _ = self.closed_form_ray(k)
        direction = self.P @ k
        # Scale so that the solver's variable is near 1: s = s_ref * sigma.
        s_ref = 1.0 / max(float(np.abs(A @ direction).max()) for A in self.rows)
        sigma = cp.Variable(1, nonneg=True)
        T = (direction * s_ref)[:, None]
        constraints = [c for envelope, A in zip(self.envelopes, self.rows, strict=True)
                       for c in envelope.constraints(A, self.semantics, T, self.t0, sigma)]
        _solve(cp.Problem(cp.Maximize(sigma[0]), constraints), "ray")
        scale = float(sigma.value[0]) * s_ref
        if abs(scale - closed) > AGREEMENT * closed:
            raise SolverError(f"the convex program gave s = {scale:.9g}, the closed form "
                              f"{closed:.9g}: relative gap above {AGREEMENT:g}")
        t = self.t0 + direction * scale
        worst, active = self.utilisation(t)
        if worst > 1 + AGREEMENT:
            raise SolverError(f"the solution overruns envelope {active.envelope} "
                              f"(utilisation {worst:.9g})")
        return RayResult(k, ratio, scale, closed, t, k * scale, worst, active)

    def _active(self, envelope: int, row: int, configuration: int) -> Active:
        e = self.envelopes[envelope]
        name = None if e.euclidean or row < 0 else ROW_NAMES[e.rows[row]]
        return Active(envelope, name, int(configuration))

    def _check_bounded(self) -> None:
        gain = np.max([np.abs(A).max(axis=(0, 1)) for A in self.rows], axis=0)  # per joint
        for name, joints in zip(self.groups.names, self.groups.members, strict=True):
            if gain[list(joints)].max() < UNBOUNDED_GAIN:
                joint_names = ", ".join(self.robot.joint_names[j] for j in joints)
                raise UnboundedError(
                    f"joints {joint_names} (group {name!r}) move no envelope at any sampled "
                    "configuration, so their tolerance is unbounded: add an envelope they "
                    "move, or leave them out of allocation.groups (held at allocation.fixed)")

    def _check_fixed(self) -> None:
        if not np.any(self.t0):
            return
        worst, active = self.utilisation(self.t0)
        if worst > 1:
            names = [self.robot.joint_names[j] for j in np.flatnonzero(self.t0)]
            raise InfeasibleError(
                f"the fixed tolerances of {', '.join(names)} alone overrun envelope "
                f"{active.envelope} ({self.envelopes[active.envelope].label}) with utilisation "
                f"{worst:.4g} at sample {active.configuration}: loosen it or tighten them")


def _solve(problem: cp.Problem, what: str) -> None:
    try:
        problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        raise SolverError(f"Clarabel failed on the {what} program: {exc}") from None
    if problem.status == cp.UNBOUNDED:
        raise UnboundedError(f"the {what} program is unbounded")
    if problem.status == cp.INFEASIBLE:
        raise InfeasibleError(f"the {what} program is infeasible")
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise SolverError(f"Clarabel ended the {what} program with status {problem.status}")
