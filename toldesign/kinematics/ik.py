"""Inverse kinematics in batches: damped least squares (Levenberg-Marquardt) in compiled C.

For a target pose T* = [[R*, p*], [0, 1]] the residual of a configuration q is

    e(q) = [p* - p(q); log(R* R(q)^T)]   (m and rad, base frame),

and each iteration solves the damped normal equations in the 6-dimensional task space,

    dq = J^T (J J^T + lambda I)^-1 e,      J the geometric Jacobian at the tool point,

accepted when it lowers |e|^2 (lambda then shrinks, else grows by 10: Levenberg's rule,
Marquardt's scaling left out since J's columns are all of the order of the arm; from a start
anywhere lambda begins at 1e-2 and shrinks by 3, from a seed next to the solution at 1e-3,
shrinking by 30: 6 evaluations of fk and J per pose from 0.1 rad off, where 1e-2 and 3 took
10, and still back on the seed's branch as often). Near the solution lambda falls to 1e-12
and the step is Gauss-Newton's: quadratic convergence, down to |e_p|, |e_r| <= 1e-14 (from
a seed: 1e-12) or to the rounding floor (a step within `TOLERANCE` that no longer lowers
the residual). A start converges when both are <= `TOLERANCE` (1e-10 m and
rad); a pose no start reaches is unreachable. Revolute joints are kept within pi of the
middle of their limits while iterating (fk cannot tell q from q + 2 pi), prismatic ones
clamped to their limits; a result outside the joint limits is no solution.

Every branch: `solve_all` runs one start after another from a shared list (a scrambled
Sobol set in the joint box), keeps each converged configuration that is new, and stops when
`PATIENCE` starts in a row found nothing new (or after all `STARTS`). A branch whose basin
draws a share p of the starts is then missed with probability (1 - p)^PATIENCE: 3e-6 for
p = 1/8 (the UR5e's eight branches draw about equal shares away from singularities; near one,
a branch's basin shrinks, and it is missed more often). A branch is counted
modulo 2 pi on revolute joints (the kinematics cannot tell the copies apart): two results are
the same branch when every joint differs by less than `SAME` (rad or m) modulo 2 pi, and each
branch is reported once, its revolute joints within pi of the middle of their limits (then
shifted by 2 pi into the limits where needed). A general 6-joint arm has at most 16 branches
(Lee and Liang, 1988); a redundant arm has a continuum, so its self-motion is fixed first:
`held` names one joint whose value each pose gives (`model.task_space`'s self-motion
coordinate), and the others solve the six equations. A UR arm's branches come in closed form
instead (`ik_analytic`), each polished and checked by LM.

One compiled library per robot (`compiled.load`), the loop over poses in C (the GIL
released, poses split over the cores by `parallel.split`): per start and iteration one
evaluation of fk and the Jacobian, a 6 x 6 Cholesky solve. Without a C compiler the same
iteration runs in numpy over the whole batch (`_numpy_solve`): the same algorithm, slower.
"""

import ctypes
import threading
import weakref
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import InputError
from . import compiled, ik_analytic, ik_kernel, parallel, sobol
from .robot import Robot, rotation

__all__ = ["MAX_BRANCHES", "PATIENCE", "SAME", "STARTS", "TOLERANCE", "Branches", "Solver",
           "manipulability", "solver", "start_set"]

TOLERANCE = 1e-10  # m and rad: a start converged when both residuals are at most this
TIGHT = 1e-14  # where the iteration stops, or where a step within TOLERANCE no longer helps
MAX_ITERATIONS = 100
DAMPING = 1e-2  # lambda from a start anywhere (m^2, rad^2: J J^T's scale for a 1 m arm)
SHRINK = 3.0  # lambda's factor down on an accepted step (up: 10 on a rejected one)
# from a seed next to the solution: soon Gauss-Newton's steps, and done at 1e-12 (the many
# starts of `solve_all` go on to 1e-14, where the branches are told apart)
SEEDED = (1e-3, 30.0, 1e-12)
MAX_BRANCHES = 16  # a general 6R arm's most (Lee & Liang 1988); more: a singular continuum
STARTS = 256  # the shared starts of `solve_all`
PATIENCE = 96  # ...which stops after this many in a row found no new branch
SAME = 1e-6  # rad or m: closer results (modulo 2 pi on revolute joints) are one branch
INSTEAD = "solving inverse kinematics in numpy instead (the same iteration, slower)"
_SOLVERS: "weakref.WeakKeyDictionary[Robot, Solver]" = weakref.WeakKeyDictionary()
_BUILDING = threading.Lock()


@dataclass(frozen=True)
class Branches:
    """Every branch found per pose: `configurations` (K, N) pose by pose, `pose` (K,) the
    pose each reaches, `branch` (K,) its number there; `counts` (M,) branches per pose (0:
    unreachable); `residual` (M, 2) the smallest position (m) and rotation (rad) residual
    any start reached (above TOLERANCE where unreachable)."""

    configurations: np.ndarray
    pose: np.ndarray
    branch: np.ndarray
    counts: np.ndarray
    residual: np.ndarray

    @property
    def unreachable(self) -> np.ndarray:
        """Indices of the poses no start reached."""
        return np.flatnonzero(self.counts == 0)


class Solver:
    """The batched IK of one robot: `solve_one` (a start per pose) and `solve_all` (every
    branch from shared starts). Configurations and poses in SI; targets (M, 4, 4)."""

    def __init__(self, robot: Robot):
        self.robot = robot
        N = robot.dof
        limits = robot.limits
        self.revolute = np.array([not j.prismatic for j in robot.joints], dtype=np.int32)
        self.lower = np.ascontiguousarray(limits[:, 0])
        self.upper = np.ascontiguousarray(limits[:, 1])
        self.middle = np.ascontiguousarray(limits.mean(axis=1))
        self.geometric = np.array([j.geometric for j in robot.joints], dtype=np.int32)
        self.closed_form = ik_analytic.ur_arm(robot)  # a UR arm's branches in closed form
        self._parts = _parts(robot)
        library = compiled.load([self._parts], ik_kernel.source(
            self._parts, N, TOLERANCE, MAX_ITERATIONS, SAME), instead=INSTEAD)
        self._entry = None if library is None else library.handle.td_ik
        if self._entry is not None:
            self._entry.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_longlong] * 3 + [
                ctypes.c_void_p] * 5 + [ctypes.c_longlong] * 2 + [ctypes.c_void_p] + [
                ctypes.c_double] * 3
            self._entry.restype = ctypes.c_int
            self._library = library  # keeps the handle loaded

    @property
    def backend(self) -> str:
        return "numpy" if self._entry is None else "compiled"

    def solve_one(self, targets, seeds, held: np.ndarray | None = None):
        """LM from `seeds` (M, N), one per pose: (configurations (M, N), converged (M,),
        residual (M, 2)). A joint `held` (index, with its values (M,) in the seeds) stays."""
        T, seeds = self._targets(targets), np.ascontiguousarray(seeds, dtype=float)
        if seeds.shape != (len(T), self.robot.dof):
            raise InputError("seeds", f"give one seed per pose, ({len(T)}, {self.robot.dof}), "
                                      f"got {seeds.shape}")
        Q, counts, residual = self._run(T, seeds, per_pose=True, branches=1, patience=1,
                                        held=held)
        return Q[:, 0], counts > 0, residual

    def solve_all(self, targets, starts: np.ndarray | None = None, held_values=None,
                  held: int | None = None, patience: int = PATIENCE,
                  numeric: bool = False) -> Branches:
        """Every branch within the joint limits of each pose, from the shared `starts`
        (S, N; default `start_set`); `held` a joint fixed at `held_values` (M,) per pose.

        A robot with a closed form (`ik_analytic`: a UR arm) takes its branches from it,
        each polished by LM from itself (which must stay within `SAME` of it: the closed
        form checked against the numeric iteration), unless `numeric` or `starts` asks for
        the multi-start; poses where the closed form is degenerate, or a branch fails its
        check, are solved by the multi-start."""
        if self.closed_form is not None and held is None and starts is None and not numeric:
            return self._closed_form(targets, patience)
        T = self._targets(targets)
        starts = start_set(self.robot) if starts is None else np.asarray(starts, dtype=float)
        if held is not None:  # each pose's starts carry its value of the held joint
            seeds = np.repeat(starts[None], len(T), axis=0)
            seeds[:, :, held] = np.asarray(held_values, dtype=float)[:, None]
            seeds, per_pose = seeds.reshape(len(T), -1), True
        else:
            seeds, per_pose = starts, False
        Q, counts, residual = self._run(T, np.ascontiguousarray(seeds), per_pose,
                                        MAX_BRANCHES, patience, held, len(starts))
        keep = np.arange(MAX_BRANCHES)[None, :] < counts[:, None]
        pose, branch = np.nonzero(keep)
        return Branches(Q[keep], pose, branch, counts, residual)

    def _closed_form(self, targets, patience: int) -> Branches:
        T = np.asarray(targets, dtype=float).reshape(-1, 4, 4)
        M, N = len(T), self.robot.dof
        self._targets(T)  # refuses a pose that is not finite
        exact, degenerate = self.closed_form.branches(T)
        pose, slot = np.nonzero(~np.isnan(exact).any(axis=2) & ~degenerate[:, None])
        q0 = _wrapped(self, exact[pose, slot], np.ones(N, dtype=bool))
        Q, ok, residual = self.solve_one(T[pose], q0)
        d = np.where(self.revolute.astype(bool),
                     np.remainder(Q - q0 + np.pi, 2 * np.pi) - np.pi, Q - q0)
        checked = ok & (np.abs(d).max(axis=1) < SAME)
        redo = degenerate.copy()
        redo[pose[~checked & ok]] = True  # polished onto another branch: not trusted
        inside = np.all((Q >= self.lower - 1e-12) & (Q <= self.upper + 1e-12), axis=1)
        keep = checked & inside & ~redo[pose]
        Q, pose, res = Q[keep], pose[keep], residual[keep]
        best = np.full((M, 2), np.inf)
        np.minimum.at(best, pose, res)
        if redo.any():  # the multi-start for the degenerate poses
            rows = np.flatnonzero(redo)
            numeric = self.solve_all(T[rows], patience=patience, numeric=True)
            Q = np.vstack([Q, numeric.configurations])
            pose = np.concatenate([pose, rows[numeric.pose]])
            best[rows] = numeric.residual
        order = np.argsort(pose, kind="stable")
        Q, pose = Q[order], pose[order]
        counts = np.bincount(pose, minlength=M)
        branch = np.arange(len(pose)) - np.repeat(np.cumsum(counts) - counts, counts)
        return Branches(Q, pose, branch, counts, best)

    def _targets(self, targets) -> np.ndarray:
        T = np.asarray(targets, dtype=float).reshape(-1, 4, 4)
        if not np.all(np.isfinite(T)):
            raise InputError("poses", "a target pose is not finite")
        packed = np.concatenate([T[:, :3, :3].reshape(-1, 9), T[:, :3, 3]], axis=1)
        return np.ascontiguousarray(packed)

    def _run(self, T, seeds, per_pose, branches, patience, held, starts=1):
        M, N = len(T), self.robot.dof
        Q = np.zeros((M, branches, N))
        counts = np.zeros(M, dtype=np.int64)
        residual = np.full((M, 2), np.inf)
        mask = self.geometric.copy()
        if held is not None:
            mask[held] = 1
        if self._entry is None:
            _numpy_solve(self, T, seeds, per_pose, starts, branches, patience, mask, Q,
                         counts, residual)
            return Q, counts, residual
        starts_per_pose = starts if per_pose and branches > 1 else (1 if per_pose else
                                                                     len(seeds))
        damping = SEEDED if branches == 1 else (DAMPING, SHRINK, TIGHT)

        def run(a, b):
            seed = seeds[a:] if per_pose else seeds
            if self._entry(T[a:].ctypes.data, seed.ctypes.data, self.lower.ctypes.data,
                           self.upper.ctypes.data, b - a, starts_per_pose, int(per_pose),
                           self.middle.ctypes.data, self.revolute.ctypes.data,
                           mask.ctypes.data, Q[a:].ctypes.data, counts[a:].ctypes.data,
                           branches, patience, residual[a:].ctypes.data, *damping):
                raise MemoryError("the IK kernel found no memory for its work arrays")

        # a pose costs one LM run (~10 us) or up to STARTS of them: split finer than fk
        parallel.split(M, run, grain=256 if branches == 1 else 8)
        return Q, counts, residual


def _parts(robot: Robot) -> ca.Function:
    """q -> (R row-major, p, J row-major): fk and the base-frame geometric Jacobian at the
    tool point, built from the chain's frames (a revolute joint's column [w x (p - o); w],
    w its axis and o a point of it; a prismatic one's [w; 0]), which needs about half the
    operations of differentiating p (`Robot.jacobian`'s form; the same values, tested)."""
    N = robot.dof
    q = ca.SX.sym("q", N)
    R, p = ca.SX.eye(3), ca.SX.zeros(3)
    axes: list = [None] * N  # (w, o, revolute) per variable
    for e in robot.chain:
        value = e.offset + (q[e.joint] if e.joint is not None else 0)
        if e.kind == "t":
            if e.joint is not None:
                axes[e.joint] = (ca.mtimes(R, ca.DM(e.axis)), None, False)
            p = p + ca.mtimes(R, ca.DM(e.axis)) * value
        else:
            if e.joint is not None:
                axes[e.joint] = (ca.mtimes(R, ca.DM(e.axis)), p, True)
            R = ca.mtimes(R, rotation(e.axis, value))
    columns = [ca.vertcat(ca.cross(w, p - o), w) if revolute else ca.vertcat(w, ca.SX.zeros(3))
               for w, o, revolute in axes]
    J = ca.horzcat(*columns)
    return ca.Function("td_ik_parts", [q], [ca.densify(ca.vertcat(
        ca.reshape(R.T, 9, 1), p, ca.reshape(J.T, 6 * N, 1)))])


def solver(robot: Robot) -> Solver:
    """The robot's IK solver, built once per robot (its library once per machine)."""
    with _BUILDING:
        if robot not in _SOLVERS:
            _SOLVERS[robot] = Solver(robot)
        return _SOLVERS[robot]


def start_set(robot: Robot, count: int = STARTS, seed: int = 0) -> np.ndarray:
    """`count` starts spread over the joint box (scrambled Sobol, `seed`), revolute joints
    over one turn about the middle of their limits (every copy is the same branch); the
    geometric contributors at 0."""
    N = robot.dof
    unit = sobol.draw(N, count, seed)
    lo, hi = robot.limits[:, 0].copy(), robot.limits[:, 1].copy()
    for j, joint in enumerate(robot.joints):
        if not joint.prismatic and hi[j] - lo[j] > 2 * np.pi:
            middle = (lo[j] + hi[j]) / 2
            lo[j], hi[j] = middle - np.pi, middle + np.pi
    return lo + (hi - lo) * unit


def manipulability(J: np.ndarray) -> np.ndarray:
    """Yoshikawa's measure sqrt(det(J J^T)) of Jacobians (M, 6, N), N >= 6 (N < 6:
    sqrt(det(J^T J))): zero at a singularity, the volume of the velocity ellipsoid."""
    J = np.asarray(J, dtype=float)
    G = J @ np.swapaxes(J, 1, 2) if J.shape[2] >= J.shape[1] else np.swapaxes(J, 1, 2) @ J
    return np.sqrt(np.maximum(np.linalg.det(G), 0.0))


def _numpy_solve(s: Solver, T, seeds, per_pose, starts, branches, patience, mask, Q, counts,
                 residual):
    """The C loop's algorithm over the whole batch in numpy (no compiler): each start in
    turn for every pose still looking, the same acceptance, wrapping and deduplication."""
    M, N = len(T), s.robot.dof
    target_R, target_p = T[:, :9].reshape(M, 3, 3), T[:, 9:]
    free = ~mask.astype(bool)
    seeds = seeds.reshape(M, -1, N) if per_pose else np.broadcast_to(seeds, (M,) + seeds.shape)
    since = np.zeros(M, dtype=int)
    for k in range(seeds.shape[1] if branches > 1 or not per_pose else 1):
        looking = since < patience if branches > 1 else counts == 0
        if not looking.any():
            break
        rows = np.flatnonzero(looking)
        q = _wrapped(s, seeds[rows, k].copy(), free)
        e, J = _residual(s, q, target_R[rows], target_p[rows])
        lam0, shrink, tight = SEEDED if branches == 1 else (DAMPING, SHRINK, TIGHT)
        lam = np.full(len(rows), lam0)
        for _ in range(MAX_ITERATIONS):
            done = ((np.linalg.norm(e[:, :3], axis=1) <= tight) & (
                np.linalg.norm(e[:, 3:], axis=1) <= tight)) | ~(lam <= 1e10)
            if done.all():
                break
            damping = np.where(done, 1.0, lam)[:, None, None] * np.eye(6)
            A = J[:, :, free] @ np.swapaxes(J[:, :, free], 1, 2) + damping
            step = np.zeros_like(q)
            step[:, free] = np.einsum("mij,mi->mj", J[:, :, free],
                                      np.linalg.solve(A, e[:, :, None])[..., 0])
            trial = _wrapped(s, q + np.where(done[:, None], 0.0, step), free)
            e_t, J_t = _residual(s, trial, target_R[rows], target_p[rows])
            better = (e_t ** 2).sum(1) < (e ** 2).sum(1)
            q[better], e[better], J[better] = trial[better], e_t[better], J_t[better]
            lam = np.where(better, np.maximum(lam / shrink, 1e-12), lam * 10)
            floor = ~better & (np.linalg.norm(e[:, :3], axis=1) <= TOLERANCE) & (
                np.linalg.norm(e[:, 3:], axis=1) <= TOLERANCE)
            lam[floor] = np.inf  # at the rounding floor: stays put
            done |= floor
        position, rotation = np.linalg.norm(e[:, :3], axis=1), np.linalg.norm(e[:, 3:], axis=1)
        for m, i in enumerate(rows):
            if position[m] + rotation[m] < residual[i].sum():
                residual[i] = position[m], rotation[m]
            inside = np.all((q[m] >= s.lower - 1e-12) & (q[m] <= s.upper + 1e-12))
            if position[m] <= TOLERANCE and rotation[m] <= TOLERANCE and inside:
                known = Q[i, :counts[i]]
                d = q[m] - known
                d = np.where(s.revolute.astype(bool), np.remainder(d + np.pi, 2 * np.pi) - np.pi,
                             d)
                if not (len(known) and np.any(np.all(np.abs(d) < SAME, axis=1))) and (
                        counts[i] < branches):
                    Q[i, counts[i]] = q[m]
                    counts[i] += 1
                    since[i] = 0
                    continue
            since[i] += 1


def _wrapped(s: Solver, q: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Free revolute joints within pi of their limits' middle (shifted by 2 pi into the
    limits where that helps), free prismatic ones clamped; held ones as they are."""
    rev = s.revolute.astype(bool)
    far = np.abs(q - s.middle) > np.pi  # a turn away: back within pi of the middle
    out = np.where(rev, np.where(far, s.middle + np.remainder(q - s.middle + np.pi, 2 * np.pi)
                                 - np.pi, q), np.clip(q, s.lower, s.upper))
    out = np.where(rev & (out < s.lower) & (out + 2 * np.pi <= s.upper), out + 2 * np.pi, out)
    out = np.where(rev & (out > s.upper) & (out - 2 * np.pi >= s.lower), out - 2 * np.pi, out)
    return np.where(free, out, q)


def _residual(s: Solver, q, target_R, target_p):
    from .poses import rotation_log

    T = s.robot.fk(q)
    J = s.robot.jacobian(q, "base")
    e = np.concatenate([target_p - T[:, :3, 3],
                        rotation_log(target_R @ np.swapaxes(T[:, :3, :3], 1, 2))], axis=1)
    return e, J
