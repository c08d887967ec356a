"""Where in the workspace an envelope binds: the worst utilisation over two joint coordinates.

For given tolerances t, two joints x and y are laid on a grid (their limits, or a range
within them), and every cell (x_i, y_j) gets

    u(x_i, y_j) = max over envelopes e, max over q in cell(i, j) of g_e(J(q), t),

g_e the envelope's utilisation under the semantics (`model.semantics`: for the worst case
``max_r sum_j |A_rj| t_j`` per component, ``max_s ||A diag(s) t||`` if Euclidean). The other
joints are held at given values, or, unless held, drawn uniformly inside their limits
(`samples_per_cell` draws per cell, from ``default_rng(seed)``): the cell's value is then the
worst over its draws, a lower bound on the worst over the whole slice. Geometric tolerance
contributors stay at 0. All cells are one batch of Jacobians, in chunks of bounded size.
"""

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..model.semantics import Semantics
from ..units import read
from .direct import PASS_SLACK, jacobians

if TYPE_CHECKING:
    from ..model.problem import Problem

__all__ = ["DEFAULT_GRID", "DEFAULT_SAMPLES", "MAX_CONFIGURATIONS", "MAX_GRID",
           "UtilisationMap", "joint_variation", "utilisation_map"]

DEFAULT_GRID = 41  # cells per axis: 1681 cells, a smooth map in a fraction of a second
MAX_GRID = 401
DEFAULT_SAMPLES = 16  # draws of the free joints per cell, when any joint is free
MAX_SAMPLES_PER_CELL = 10_000
MAX_CONFIGURATIONS = 4_000_000  # cells x draws: about 1 s of Jacobians per million on 2 cores
CHUNK = 100_000  # configurations whose Jacobians are held at once
VARIATION_SAMPLES = 20_000  # workspace samples `joint_variation` ranks the joints on
VARIATION_BINS = 10


@dataclass(frozen=True)
class UtilisationMap:
    """The worst utilisation per cell of a grid over joints x and y (`utilisation_map`)."""

    problem: "Problem"
    semantics: Semantics
    tolerances: np.ndarray  # (N,) SI
    x: str
    y: str
    xs: np.ndarray  # (nx,) SI: the grid's x coordinates
    ys: np.ndarray  # (ny,) SI
    held: dict[str, float]  # joints held, SI
    sampled: tuple[str, ...]  # joints drawn per cell
    samples_per_cell: int
    seed: int
    per_envelope: np.ndarray  # (E, ny, nx) each envelope's worst in each cell
    configurations: np.ndarray  # (ny, nx, K, N) SI: every configuration of every cell
    # the axes' and held coordinates' SI units, for a map over a cell's task coordinates
    # (`task_map`), whose unreachable cells are NaN; None: joints
    units: dict[str, str] | None = None

    @property
    def values(self) -> np.ndarray:
        """(ny, nx) the worst utilisation over envelopes in each cell (NaN: unreachable)."""
        return self.per_envelope.max(axis=0)

    @property
    def envelope(self) -> np.ndarray:
        """(ny, nx) which envelope is worst in each cell (the first of equals)."""
        return np.nan_to_num(self.per_envelope, nan=-np.inf).argmax(axis=0)

    @property
    def worst_cell(self) -> tuple[int, int]:
        """(row j along y, column i along x) of the largest value (the first of equals)."""
        values = np.nan_to_num(self.values, nan=-np.inf)
        j, i = np.unravel_index(int(np.argmax(values)), values.shape)
        return int(j), int(i)

    def to_dict(self) -> dict:
        """The map in SI: values[j][i] is the cell at (ys[j], xs[i])."""
        p = self.problem
        j, i = self.worst_cell
        values = self.values
        return {"problem": p.name, "semantics": str(self.semantics),
                "tolerances": dict(zip(p.robot.joint_names, self.tolerances.tolist(),
                                       strict=True)),
                "x": self.x, "y": self.y, "xs": self.xs.tolist(), "ys": self.ys.tolist(),
                "held": self.held, "sampled": list(self.sampled),
                "samples_per_cell": self.samples_per_cell, "seed": self.seed,
                "values": _listed(values), "envelope": self.envelope.tolist(),
                "per_envelope": _listed(self.per_envelope),
                "worst": {"x": float(self.xs[i]), "y": float(self.ys[j]), "row": j,
                          "column": i, "utilisation": float(values[j, i]),
                          "envelope": int(self.envelope[j, i])},
                "passed": self.passed}

    @property
    def passed(self) -> bool:
        """No cell overruns (utilisation <= 1 + PASS_SLACK, as `analyze` judges)."""
        return not bool(np.any(self.values > 1 + PASS_SLACK))

    @property
    def over(self) -> np.ndarray:
        """(E, ny, nx) where each envelope overruns."""
        return self.per_envelope > 1 + PASS_SLACK


def _listed(values: np.ndarray) -> list:
    """An array as nested lists, NaN (an unreachable cell) as None: JSON has no NaN."""
    return np.where(np.isnan(values), None, values).tolist()


def utilisation_map(problem: "Problem", tolerances: np.ndarray, x: str, y: str,
                    grid: int | tuple[int, int] = DEFAULT_GRID, held=None,
                    samples_per_cell: int | None = None, seed: int = 0,
                    semantics: Semantics | str = "worst-case", x_range=None,
                    y_range=None) -> UtilisationMap:
    """The worst utilisation of `tolerances` in each cell of a grid over joints `x`, `y`.

    Parameters
    ----------
    problem : Problem
    tolerances : (N,) array, SI
        As `Problem.tolerances` gives them.
    x, y : str
        Two different joints (not geometric contributors), or two task coordinates of a
        cell workspace (`task_map`: each cell the worst over its poses' branches).
    grid : int or (nx, ny), default 41
        Grid points per axis, 2 to 401; endpoints included.
    held : dict, optional
        {joint: coordinate} (SI or with units, inside its limits) for joints other than
        x and y; the others are drawn.
    samples_per_cell : int, optional
        Draws of the joints not held, per cell (default 16; 1 when none is free).
    seed : int, default 0
    semantics : Semantics or str, default "worst-case"
    x_range, y_range : (lower, upper), optional
        The grid's span on that axis (default: the joint's limits), inside them.

    Returns
    -------
    UtilisationMap
        ``.values`` (ny, nx), ``.envelope`` (which one), ``.per_envelope``,
        ``.configurations`` (ny, nx, K, N) each cell's configurations.

    Raises
    ------
    InputError
        An unknown or geometric joint, x == y, a held joint on an axis or outside its
        limits, a reversed or outside range, a grid or draw count out of bounds, more than
        MAX_CONFIGURATIONS configurations in all.
    """
    robot = problem.robot
    task = (problem.task.names if problem.task is not None
            and problem.workspace.kind == "cell" else ())
    if x in task or y in task:  # a cell's task coordinates
        from .task_map import task_map

        return task_map(problem, tolerances, x, y, grid, held, samples_per_cell, seed,
                        semantics, x_range, y_range)
    index = {axis: _joint(robot, name, axis) for axis, name in (("x", x), ("y", y))}
    if index["x"] == index["y"]:
        raise InputError("y", f"{y!r} is the x axis's joint too: choose another")
    nx, ny = _grid(grid)
    xs = _axis(robot, index["x"], x_range, nx, "x_range")
    ys = _axis(robot, index["y"], y_range, ny, "y_range")
    fixed = _held(robot, held or {}, (index["x"], index["y"]))
    free = [k for k, j in enumerate(robot.joints)
            if k not in fixed and k not in index.values() and not j.geometric]
    samples_per_cell = draws(samples_per_cell, bool(free), DEFAULT_SAMPLES)
    total = nx * ny * samples_per_cell
    if total > MAX_CONFIGURATIONS:
        raise InputError("grid", f"{nx} x {ny} cells x {samples_per_cell} draws is "
                                 f"{total:,} configurations; at most {MAX_CONFIGURATIONS:,}")
    Q = _configurations(robot, index["x"], xs, index["y"], ys, fixed, free,
                        samples_per_cell, seed)
    t = np.asarray(tolerances, dtype=float)
    per_envelope = _worst_per_cell(problem, Q.reshape(-1, robot.dof), t, semantics)
    names = robot.joint_names
    return UtilisationMap(problem, problem.semantics(semantics), t, x, y, xs, ys,
                          {names[k]: float(v) for k, v in fixed.items()},
                          tuple(names[k] for k in free), samples_per_cell, seed,
                          per_envelope.reshape(-1, ny, nx, samples_per_cell).max(axis=-1), Q)


def joint_variation(problem: "Problem", tolerances: np.ndarray,
                    semantics: Semantics | str = "worst-case") -> dict[str, float]:
    """Each moving joint's share of the variance of the worst utilisation u(q) (over the
    envelopes) of `tolerances` across the workspace samples (the first VARIATION_SAMPLES)
    that the joint's coordinate explains on its own: the correlation ratio

        eta_j^2 = Var(E[u | q_j]) / Var(u),

    E[u | q_j] estimated as u's mean in each of VARIATION_BINS equal-count bins of q_j
    (a first-order Sobol index). A joint that leaves u unchanged (a prismatic joint, which
    moves no Jacobian; a base rotation under an envelope that turns with it) explains
    about (bins - 1) / samples, sampling noise; the two largest are the axes along which
    a map shows the most. Largest first; 0 for all when u does not vary.

    >>> from toldesign import load_problem
    >>> p = load_problem("planar2r")  # the sphere's u is sqrt(0.52 + 0.48 cos q2) / 0.7 ...
    >>> shares = joint_variation(p, np.array([1e-3, 1e-6]))  # ... q1 changes nothing
    >>> list(shares), shares["q2"] > 0.9 > 0.05 > shares["q1"]
    (['q2', 'q1'], True)
    """
    robot = problem.robot
    Q = problem.leading(VARIATION_SAMPLES)
    u = _worst_per_cell(problem, Q, np.asarray(tolerances, dtype=float), semantics).max(axis=0)
    total = float(np.var(u))
    shares = {}
    for k, joint in enumerate(robot.joints):
        if joint.geometric or not joint.upper > joint.lower:
            continue
        edges = np.unique(np.quantile(Q[:, k], np.linspace(0, 1, VARIATION_BINS + 1)[1:-1]))
        bins = np.searchsorted(edges, Q[:, k], side="right")
        means = np.bincount(bins, weights=u) / np.maximum(np.bincount(bins), 1)
        explained = float(np.mean((means[bins] - u.mean()) ** 2))
        shares[joint.name] = explained / total if total > 1e-24 * max(u.max(), 1) ** 2 else 0.0
    return dict(sorted(shares.items(), key=lambda kv: -kv[1]))


def draws(samples_per_cell, free: bool, default: int) -> int:
    """The draws per cell: as asked (1 to MAX_SAMPLES_PER_CELL), `default` if not, and 1
    when nothing is free (every draw of a cell would be the same)."""
    if samples_per_cell is None:
        samples_per_cell = default if free else 1
    if (isinstance(samples_per_cell, bool) or not isinstance(samples_per_cell, int)
            or not 1 <= samples_per_cell <= MAX_SAMPLES_PER_CELL):
        raise InputError("samples_per_cell", f"must be an integer from 1 to "
                                             f"{MAX_SAMPLES_PER_CELL:,}, got {samples_per_cell!r}")
    return samples_per_cell if free else 1


def _worst_per_cell(problem, Q: np.ndarray, t: np.ndarray, semantics) -> np.ndarray:
    """(E, M) each envelope's utilisation at each configuration, chunk by chunk."""
    envelopes = problem.envelopes
    out = np.empty((len(envelopes), len(Q)))
    for start in range(0, len(Q), CHUNK):
        part = Q[start:start + CHUNK]
        J = jacobians(problem.robot, part, envelopes)
        for e, envelope in enumerate(envelopes):
            A = envelope.scaled_rows(J[envelope.frame])
            out[e, start:start + len(part)] = envelope.utilisation(A, t, semantics)[0]
    return out


def _configurations(robot, ix, xs, iy, ys, fixed, free, samples, seed) -> np.ndarray:
    """(ny, nx, K, N): x and y from the grid, held joints at their values, free ones drawn
    uniformly in their limits, geometric contributors at 0."""
    Q = np.zeros((len(ys), len(xs), samples, robot.dof))
    Q[..., ix] = xs[None, :, None]
    Q[..., iy] = ys[:, None, None]
    for k, value in fixed.items():
        Q[..., k] = value
    if free:
        limits = robot.limits[free]
        unit = np.random.default_rng(seed).random((len(ys), len(xs), samples, len(free)))
        Q[..., free] = limits[:, 0] + (limits[:, 1] - limits[:, 0]) * unit
    return Q


def _joint(robot, name: str, field: str) -> int:
    if name not in robot.joint_names:
        raise InputError(field, f"the robot has no joint {name!r}; its joints are "
                                f"{', '.join(robot.joint_names)}")
    k = robot.joint_names.index(name)
    joint = robot.joints[k]
    if joint.geometric:
        raise InputError(field, f"{name!r} is a geometric tolerance contributor, held at 0, "
                                "not a joint coordinate")
    if not joint.upper > joint.lower:
        raise InputError(field, f"joint {name!r} has one value, {joint.lower:g}: no axis")
    return k


def _grid(grid) -> tuple[int, int]:
    counts = tuple(grid) if isinstance(grid, tuple | list) else (grid, grid)
    if len(counts) != 2 or any(isinstance(n, bool) or not isinstance(n, int | np.integer)
                               or not 2 <= n <= MAX_GRID for n in counts):
        raise InputError("grid", f"give 2 to {MAX_GRID} points per axis, got {grid!r}")
    return int(counts[0]), int(counts[1])


def _axis(robot, k: int, span, count: int, field: str) -> np.ndarray:
    """`count` points from lower to upper: the joint's limits, or `span` inside them."""
    joint = robot.joints[k]
    lower, upper = joint.lower, joint.upper
    if span is not None:
        if not isinstance(span, tuple | list) or len(span) != 2:
            raise InputError(field, f"give (lower, upper), got {span!r}")
        values = []
        for value in span:
            try:
                values.append(read(value, joint.quantity))
            except InputError as exc:
                raise InputError(field, exc.message) from None
        low, high = values
        lower, upper = low.si, high.si
        if not lower < upper:
            raise InputError(field, f"lower {low.show()} is not below upper {high.show()}")
        if lower < joint.lower or upper > joint.upper:
            raise InputError(field, f"[{low.show()}, {high.show()}] leaves joint "
                                    f"{joint.name}'s limits {joint.limits_shown}")
    return np.linspace(lower, upper, count)


def _held(robot, held: dict, axes: tuple[int, int]) -> dict[int, float]:
    """{joint index: coordinate SI} for the held joints, each named and inside its limits."""
    out = {}
    for name, value in held.items():
        where = f"held {name}"
        if name not in robot.joint_names:
            raise InputError(where, f"the robot has no joint {name!r}; its joints are "
                                    f"{', '.join(robot.joint_names)}")
        k = robot.joint_names.index(name)
        joint = robot.joints[k]
        if k in axes:
            raise InputError(where, "this joint is on an axis of the map")
        if joint.geometric:
            raise InputError(where, "a geometric tolerance contributor stays at 0")
        try:
            v = read(value, joint.quantity)
        except InputError as exc:
            raise InputError(where, exc.message) from None
        if not joint.lower <= v.si <= joint.upper:
            raise InputError(where, f"{v.show()} is outside the joint's limits "
                                    f"{joint.limits_shown}")
        out[k] = float(v.si)
    return out
