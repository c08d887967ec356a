"""Certification in the task space: the continuous cell (or path, or trajectory) searched
through its task coordinates, branch by branch, instead of the joint box.

The workspace is a map u -> q(u) from the unit cube of its task coordinates
(`model.task_continuous.Continuous`): a pose T(u) (and the self-motion joint's value) solved by
inverse kinematics on the branch being followed (LM from the configuration before: the
continuation of that branch), or, for a recorded trajectory, the configurations themselves,
linear between the samples. An envelope's utilisation at q(u) is searched as
`certify.worst_in_box` searches the joint box: from the worst samples (each on its own
branch) and random points of the cell on random branches, L-BFGS-B on the worst smooth piece
||(S * (L J(q(u)))) t||^2, re-chosen where another piece overtakes it. Its gradient in u is
the piece's exact gradient in q (CasADi) times dq/du, which the implicit function theorem
gives: J(q) dq = V du (V = dT/du as a twist: the pose's rate, central differences of the
closed-form T(u)), with the held joint's rate and the geometric contributors' zero rows
stacked below, solved in the least-squares sense. A point whose pose IK does not reach
within the joint limits is no configuration of the workspace: the search steps back.

Every configuration found is a configuration of the workspace (its pose within 1e-10 of
T(u), inside the joint limits), so a utilisation above 1 + 1e-6 there is a real overrun.
"""

import numpy as np
from scipy.optimize import minimize

from ..kinematics import ik
from ..model.envelopes import Envelope
from ..model.semantics import Semantics, as_semantics
from .certify import STARTS, SWITCHES, WorstFound, _objective, _piece, _utilisation

__all__ = ["TaskSearch"]

STEP = 1e-6  # unit-cube step of V's central differences (truncation ~1e-12, rounding ~1e-10)


class TaskSearch:
    """`certify.certify`'s search over a task workspace (`Problem.task`), its samples the
    workspace's resolved configurations (rows beyond them: configurations the search added,
    whose unit points it remembers)."""

    def __init__(self, bound):
        self.bound, self.robot = bound, bound.robot
        self.space = bound.continuous
        resolved = bound.resolved
        self.units = self.space.units_of(resolved)
        self.samples = len(resolved.configurations)
        self.found: dict[bytes, np.ndarray] = {}  # configuration -> its unit point
        self.solver = ik.solver(self.robot)
        self.free = self.space.limits[:, 1] > self.space.limits[:, 0]

    def __call__(self, robot, Q, envelope: Envelope, index: int, t, semantics: Semantics,
                 rng: np.random.Generator) -> WorstFound:
        semantics = as_semantics(semantics)
        A = envelope.scaled_rows(robot.jacobian(Q, envelope.frame))
        values = envelope.utilisation(A, t, semantics)[0]
        m = int(np.argmax(values))
        best = WorstFound(index, float(values[m]), Q[m])
        starts = [(self._unit(Q, k), Q[k]) for k in np.argsort(values)[::-1][:STARTS]]
        starts += self._random(rng)
        for u0, q0 in starts:
            if u0 is None:
                continue
            u, q, value = self._climb(envelope, t, semantics, u0, q0)
            if value > best.utilisation:
                best = WorstFound(index, value, q)
                self.found[q.tobytes()] = u
        return best

    def _unit(self, Q, k: int):
        if k < self.samples:
            return self.units[k]
        return self.found.get(Q[k].tobytes())

    def _random(self, rng) -> list:
        """STARTS random points of the workspace, each on one of its branches at random."""
        lo, hi = self.space.limits[:, 0], self.space.limits[:, 1]
        u = lo + (hi - lo) * rng.random((STARTS, len(lo)))
        if self.space.kind == "trajectory":
            return list(zip(u, self.space.configurations(u), strict=True))
        T, held = self.space.poses(u)
        found = self.solver.solve_all(T, held=self.bound.held, held_values=held)
        out = []
        for p in range(len(u)):
            rows = np.flatnonzero(found.pose == p)
            if len(rows):
                out.append((u[p], found.configurations[rng.choice(rows)]))
        return out

    def _at(self, u: np.ndarray, seed: np.ndarray):
        """q(u) on the branch of `seed` (None where IK does not reach the pose)."""
        if self.space.kind == "trajectory":
            return self.space.configurations(u[None])[0]
        T, held = self.space.poses(u[None])
        start = seed.copy()
        if held is not None:
            start[self.bound.held] = held[0]
        q, ok, _ = self.solver.solve_one(T, start[None], held=self.bound.held)
        return q[0] if ok[0] else None

    def _rate(self, u: np.ndarray, q: np.ndarray) -> np.ndarray:
        """dq/du (N, d) at q = q(u)."""
        d = len(u)
        if self.space.kind == "trajectory":
            h = np.where(u + STEP <= 1, STEP, -STEP)
            shifted = u[None] + np.diag(h)
            return ((self.space.configurations(shifted) - q) / h[:, None]).T
        points = np.vstack([u + STEP * np.eye(d), u - STEP * np.eye(d)])
        T, held = self.space.poses(points)
        plus, minus = T[:d], T[d:]
        R = self.robot.fk(q)[:3, :3]
        dp = (plus[:, :3, 3] - minus[:, :3, 3]) / (2 * STEP)  # (d, 3)
        dR = (plus[:, :3, :3] - minus[:, :3, :3]) / (2 * STEP) @ R.T
        w = np.stack([dR[:, 2, 1] - dR[:, 1, 2], dR[:, 0, 2] - dR[:, 2, 0],
                      dR[:, 1, 0] - dR[:, 0, 1]], axis=1) / 2
        rows, rhs = [self.robot.jacobian(q, "base")], [np.hstack([dp, w]).T]
        held_joint = self.bound.held
        fixed = [k for k, j in enumerate(self.robot.joints) if j.geometric]
        if held_joint is not None:
            rows.append(np.eye(self.robot.dof)[[held_joint]])
            rhs.append(((held[:d] - held[d:]) / (2 * STEP))[None])
        if fixed:
            rows.append(np.eye(self.robot.dof)[fixed])
            rhs.append(np.zeros((len(fixed), d)))
        return np.linalg.lstsq(np.vstack(rows), np.vstack(rhs), rcond=None)[0]

    def _climb(self, envelope, t, semantics, u0, q0):
        """Local maximisation from (u0, q0), re-choosing the worst piece until it stays."""
        f = _objective(self.robot, envelope.frame)
        lo, hi = self.space.limits[self.free, 0], self.space.limits[self.free, 1]
        u, q = u0.copy(), q0.copy()
        value = _utilisation(self.robot, envelope, t, semantics, q)
        for _ in range(SWITCHES):
            L, S = _piece(self.robot, envelope, t, semantics, q)
            state = {"q": q}

            def negated(x, L=L, S=S, state=state, base=u):
                point = base.copy()
                point[self.free] = x
                at = self._at(point, state["q"])
                if at is None:  # no configuration of the workspace here: worse than any
                    return 0.0, np.zeros(len(x))
                state["q"] = at
                piece, gradient = f(at, L, S, t)
                rate = self._rate(point, at)[:, self.free]
                return -float(piece), -(rate.T @ np.asarray(gradient).ravel())

            res = minimize(negated, u[self.free], jac=True, method="L-BFGS-B",
                           bounds=list(zip(lo, hi, strict=True)),
                           options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 100})
            point = u.copy()
            point[self.free] = res.x
            at = self._at(point, state["q"])
            if at is None:
                break
            new_value = _utilisation(self.robot, envelope, t, semantics, at)
            if new_value <= value * (1 + 1e-12):
                break
            u, q, value = point, at, new_value
        return u, q, value
