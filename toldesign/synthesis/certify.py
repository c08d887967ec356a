"""Continuous-workspace certification: tolerances that hold between the samples too.

After a sampled solve, each envelope's worst configuration over the whole joint box is
sought by local maximisation (L-BFGS-B with exact CasADi gradients) from the worst samples
and a few random starts. The envelope's utilisation is a max of smooth pieces; the search
follows the piece that is worst at its start (a sign vertex, a row) and switches when
another piece overtakes it. Configurations found above 1 + 1e-6 join the samples and the
program is solved again, until none is found. The search runs with the BLAS pools on one
thread (`parallel.one_blas_thread`): its many tiny L-BFGS-B steps gain nothing from more, and
spinning BLAS threads slow it where the other core is busy.
"""

import weakref
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.optimize import fmin_l_bfgs_b

from ..errors import InputError, SolverError
from ..kinematics import compiled, parallel
from ..kinematics.robot import Robot
from ..model.envelopes import Envelope
from ..model.semantics import Semantics, as_semantics

__all__ = ["Certified", "WorstFound", "certify", "worst_at_samples", "worst_in_box"]

TOLERANCE = 1e-6  # a found configuration above 1 + this is a counterexample
STARTS = 8  # worst samples per envelope to start from, and as many random starts
SWITCHES = 6  # re-optimisations when another piece becomes the worst
MAX_ROUNDS = 30
# L-BFGS-B's stopping rules: a relative fall of f below 1e-15 (factr is in units of the
# machine epsilon), a projected gradient below 1e-12, 200 iterations. Called as
# fmin_l_bfgs_b, the same solver `minimize(method="L-BFGS-B")` calls, without its checks of
# the arguments: a third less time per call, and the search makes some 1,000 calls.
_LBFGSB = {"factr": 1e-15 / np.finfo(float).eps, "pgtol": 1e-12, "maxiter": 200}


@dataclass(frozen=True)
class WorstFound:
    envelope: int
    utilisation: float
    configuration: np.ndarray


@dataclass(frozen=True)
class Certified:
    sampled: object  # the result on the samples alone
    certified: object  # the result once no configuration in the box overruns it
    sampled_overrun: list[WorstFound]  # the continuous worst case of the sampled tolerances
    certified_worst: list[WorstFound]  # ... and of the certified ones (<= 1 + TOLERANCE)
    added: np.ndarray  # the configurations the search added, (K, N)
    rounds: int

    def to_dict(self, joint_names) -> dict:
        return {"sampled_tolerances": dict(zip(joint_names, self.sampled.tolerances.tolist(),
                                               strict=True)),
                "sampled_worst_in_box": [f.utilisation for f in self.sampled_overrun],
                "certified_worst_in_box": [f.utilisation for f in self.certified_worst],
                "added_configurations": self.added.tolist(), "rounds": self.rounds}


def certify(robot: Robot, Q: np.ndarray, envelopes: list[Envelope], semantics: Semantics,
            solve: Callable[[np.ndarray], object], seed: int = 0,
            search: Callable | None = None,
            progress: Callable[[str, int, int], None] | None = None) -> Certified:
    """Solve on Q, then on Q plus every counterexample the search finds, until none is;
    `progress("certification round R", envelopes searched, envelopes)` after each
    envelope's search.

    `search(robot, Q, envelope, index, t, semantics, rng) -> WorstFound` looks for the
    worst configuration of the workspace: by default `worst_in_box`, the joint box; a task
    workspace's is `certify_task.TaskSearch`, its cell through IK."""
    search = search or worst_in_box
    semantics = as_semantics(semantics)
    if not semantics.certifiable:
        raise InputError("semantics", f"certification supports worst-case, paper and "
                                      f"abs-bound semantics, not {semantics}")
    with parallel.one_blas_thread():
        return _certify(robot, Q, envelopes, semantics, solve, seed, search, progress)


def _certify(robot, Q, envelopes, semantics, solve, seed, search, progress) -> Certified:
    rng = np.random.default_rng(seed)
    sampled = result = solve(Q)
    sampled_overrun = None
    added = []
    for round_ in range(1, MAX_ROUNDS + 1):
        found = []
        for i, envelope in enumerate(envelopes):
            found.append(search(robot, Q, envelope, i, result.tolerances, semantics, rng))
            if progress is not None:
                progress(f"certification round {round_}", i + 1, len(envelopes))
        if sampled_overrun is None:
            sampled_overrun = found
        new = [f.configuration for f in found if f.utilisation > 1 + TOLERANCE]
        if not new:
            return Certified(sampled, result, sampled_overrun, found,
                             np.array(added).reshape(-1, robot.dof), round_)
        added += new
        Q = np.vstack([Q, new])
        result = solve(Q)
    raise SolverError(f"certification did not settle in {MAX_ROUNDS} rounds")


def worst_at_samples(robot: Robot, Q: np.ndarray, envelope: Envelope, index: int,
                     t: np.ndarray, semantics: Semantics, rng=None) -> WorstFound:
    """The largest utilisation at the configurations Q themselves: the search of a
    workspace that is nothing but them (listed poses)."""
    A = envelope.scaled_rows(robot.jacobian(Q, envelope.frame))
    values = envelope.utilisation(A, t, as_semantics(semantics))[0]
    m = int(np.argmax(values))
    return WorstFound(index, float(values[m]), Q[m])


def worst_in_box(robot: Robot, Q: np.ndarray, envelope: Envelope, index: int, t: np.ndarray,
                 semantics: Semantics, rng: np.random.Generator) -> WorstFound:
    """The largest utilisation of `envelope` at t found in the joint box, and where."""
    semantics = as_semantics(semantics)
    A = envelope.scaled_rows(robot.jacobian(Q, envelope.frame))
    values = envelope.utilisation(A, t, semantics)[0]
    lo, hi = robot.limits[:, 0], robot.limits[:, 1]
    starts = np.vstack([Q[np.argsort(values)[::-1][:STARTS]],
                        lo + (hi - lo) * rng.random((STARTS, robot.dof))])
    best = WorstFound(index, float(values.max()), Q[int(np.argmax(values))])
    for q0 in starts:
        q, u = _climb(robot, envelope, t, semantics, q0)
        if u > best.utilisation:
            best = WorstFound(index, u, q)
    return best


def _climb(robot, envelope, t, semantics, q):
    """Local maximisation from q, re-choosing the worst piece until it stays the same."""
    f = _objective(robot, envelope.frame)
    bounds = list(map(tuple, robot.limits))
    value = _utilisation(robot, envelope, t, semantics, q)
    for _ in range(SWITCHES):
        L, S = _piece(robot, envelope, t, semantics, q)
        found = fmin_l_bfgs_b(_negated, q, args=(f, L, S, t), bounds=bounds, **_LBFGSB)[0]
        new_value = _utilisation(robot, envelope, t, semantics, found)
        if new_value <= value * (1 + 1e-12):
            break
        q, value = found, new_value
    return q, value


def _negated(x, f, L, S, t):
    value, gradient = f(x, L, S, t)
    return -value, -gradient


def _jacobian(robot: Robot, frame: str, q: np.ndarray) -> np.ndarray:
    """J(q) at one configuration, from the robot's compiled kernel (a ctypes call)."""
    return robot.jacobian(q, frame)


def _utilisation(robot, envelope, t, semantics, q) -> float:
    A = envelope.scaled_rows(_jacobian(robot, envelope.frame, q)[None])
    return float(envelope.utilisation(A, t, semantics)[0][0])


def _piece(robot, envelope: Envelope, t, semantics: Semantics, q):
    """(L, S): the smooth piece ||(S * (L J)) t||^2 that is worst at q."""
    J = _jacobian(robot, envelope.frame, q)
    limits = np.array(envelope.limits)
    A = J[list(envelope.rows)] / limits[:, None]  # the envelope's scaled rows at q
    used, signs = semantics.smooth_piece(envelope, A, t)
    rows = [envelope.rows[k] for k in used]
    L = np.zeros((3, 6))
    L[np.arange(len(rows)), rows] = 1.0 / (limits[used] if not envelope.euclidean
                                           else np.full(len(rows), limits[0]))
    S = np.ones((3, robot.dof))
    S[: len(rows)] = signs
    return L, S


_OBJECTIVES: "weakref.WeakKeyDictionary[Robot, dict]" = weakref.WeakKeyDictionary()


class _Piece:
    """(x, L, S, t) -> (value, gradient): `f` of the packed arguments [x, vec L, vec S, t]
    at one point, compiled to C where it can be (a ctypes call, some 20x cheaper than
    CasADi's from Python; the search makes thousands), else in CasADi's VM: the same
    numbers either way (`compiled`: no fused multiply-adds)."""

    def __init__(self, f: ca.Function):
        self.f = f
        library = compiled.load([f], instead="certifying in the CasADi virtual machine "
                                             "instead (the same numbers, slower)")
        self.batch = None if library is None else library.batches[f.name()]

    def __call__(self, x, L, S, t) -> tuple[float, np.ndarray]:
        packed = np.concatenate([x, L.ravel(order="F"), S.ravel(order="F"), t])
        if self.batch is None:
            out = np.asarray(self.f(packed), dtype=float).ravel()
        else:
            out = np.empty((1, self.batch.outputs))
            self.batch(packed[None], out)
            out = out[0]
        return float(out[0]), out[1:]


def _objective(robot: Robot, frame: str) -> _Piece:
    """||(S * (L J(q))) t||^2 and its gradient in q, built once per robot and frame."""
    built = _OBJECTIVES.setdefault(robot, {})
    if frame not in built:
        q = ca.SX.sym("q", robot.dof)
        L, S, t = ca.SX.sym("L", 3, 6), ca.SX.sym("S", 3, robot.dof), ca.SX.sym("t", robot.dof)
        value = ca.sumsqr(ca.mtimes(S * ca.mtimes(L, robot.casadi_jacobian(frame)(q)), t))
        packed = ca.vertcat(q, ca.vec(L), ca.vec(S), t)
        built[frame] = _Piece(ca.Function("piece", [packed], [
            ca.densify(ca.vertcat(value, ca.gradient(value, q)))]))
    return built[frame]
