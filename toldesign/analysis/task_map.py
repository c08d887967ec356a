"""The utilisation map over two task coordinates of a cell: where on the cell it binds.

For a cell workspace (`model.task_cell`), `--x` and `--y` may name two of its task
coordinates (x and y of a box, r and azimuth of a cylinder, the roll, the self-motion
joint, ...). Each map cell (x_i, y_j) is then

    u(x_i, y_j) = max over draws d, max over the branches q of the pose T(x_i, y_j, d),
                  max over envelopes of g_e(J(q), t),

the cell's other coordinates held at given values or drawn uniformly (in its unit cube, as
the cell samples them) `samples_per_cell` times, every branch within the joint limits
(`kinematics.ik.Solver.solve_all`; the nearest one where the workspace asks for that). A map
cell none of whose poses is reachable is NaN (drawn blank). Geometric contributors stay at 0.
"""

import numpy as np

from ..errors import InputError
from ..kinematics import ik
from ..units import to_si
from .utilisation_map import _grid, _worst_per_cell, draws

__all__ = ["DEFAULT_TASK_SAMPLES", "MAX_POSES", "task_map"]

DEFAULT_TASK_SAMPLES = 4  # draws per map cell: each is a pose of up to 16 branches
MAX_POSES = 250_000


def task_map(problem, t, x: str, y: str, grid, held, samples_per_cell, seed, semantics,
             x_range, y_range):
    """The map of `utilisation_map.utilisation_map` over task coordinates `x`, `y` of the
    problem's cell (see the module's docstring); the same `UtilisationMap`, its
    `configurations` (ny, nx, K x 16, N) padded with NaN where a pose has fewer branches."""
    from .utilisation_map import UtilisationMap

    bound = problem.task
    if bound.spec.kind != "cell":
        raise InputError("x", f"a map over task coordinates needs a cell; this workspace is a "
                              f"{bound.spec.kind}: map two joints instead")
    names, units = list(bound.names), list(bound.units)
    limits = bound.unit_limits
    axes = {}
    for axis, name in (("x", x), ("y", y)):
        if name not in names:
            raise InputError(axis, f"the cell has no task coordinate {name!r}; its coordinates "
                                   f"are {', '.join(names)} (or name two joints)")
        k = names.index(name)
        if not limits[k, 1] > limits[k, 0]:
            raise InputError(axis, f"task coordinate {name!r} is held by the cell: no axis")
        axes[axis] = k
    if axes["x"] == axes["y"]:
        raise InputError("y", f"{y!r} is the x axis's coordinate too: choose another")
    nx, ny = _grid(grid)
    ux = _axis(bound, axes["x"], x_range, nx, "x_range")
    uy = _axis(bound, axes["y"], y_range, ny, "y_range")
    fixed = _held(bound, held or {}, axes.values())
    free = [k for k in range(len(names)) if limits[k, 1] > limits[k, 0]
            and k not in fixed and k not in axes.values()]
    K = draws(samples_per_cell, bool(free), DEFAULT_TASK_SAMPLES)
    if nx * ny * K > MAX_POSES:
        raise InputError("grid", f"{nx} x {ny} cells x {K} draws is {nx * ny * K:,} poses; "
                                 f"at most {MAX_POSES:,}")
    u = np.tile(limits[:, 0], (ny, nx, K, 1))
    u[..., axes["x"]] = ux[None, :, None]
    u[..., axes["y"]] = uy[:, None, None]
    for k, value in fixed.items():
        u[..., k] = value
    if free:
        u[..., free] = np.random.default_rng(seed).random((ny, nx, K, len(free)))
    points = u.reshape(-1, len(names))
    T, held_values, coordinates, _ = bound.of_unit(points)
    found = ik.solver(problem.robot).solve_all(T, held=bound.held, held_values=held_values)
    Q, pose = found.configurations, found.pose
    if bound.spec.branches == "nearest":
        from ..model.task_space import nearest

        Q, pose = nearest(Q, pose, bound.near, problem.robot)
    E = len(problem.envelopes)
    per_pose = np.full((E, len(points)), -np.inf)
    values = _worst_per_cell(problem, Q, np.asarray(t, dtype=float), semantics)  # (E, len(Q))
    for e in range(E):
        np.maximum.at(per_pose[e], pose, values[e])
    per_pose[np.isinf(per_pose)] = np.nan  # an unreachable pose
    with np.errstate(all="ignore"):
        per_cell = _nanmax(per_pose.reshape(E, ny, nx, K))
    configurations = np.full((len(points), ik.MAX_BRANCHES, problem.robot.dof), np.nan)
    slot = np.zeros(len(points), dtype=int)
    for q, p in zip(Q, pose, strict=True):
        configurations[p, slot[p]] = q
        slot[p] += 1
    xs = coordinates.reshape(ny, nx, K, -1)[0, :, 0, axes["x"]]
    ys = coordinates.reshape(ny, nx, K, -1)[:, 0, 0, axes["y"]]
    return UtilisationMap(problem, problem.semantics(semantics), np.asarray(t, dtype=float),
                          x, y, xs, ys,
                          {names[k]: float(coordinates[0, k]) for k in fixed},
                          tuple(names[k] for k in free), K, seed, per_cell,
                          configurations.reshape(ny, nx, K * ik.MAX_BRANCHES, -1),
                          units=dict(zip(names, units, strict=True)))


def _nanmax(values: np.ndarray) -> np.ndarray:
    """The largest over the last axis, NaN only where every value is NaN."""
    out = np.where(np.isnan(values), -np.inf, values).max(axis=-1)
    return np.where(np.isinf(out), np.nan, out)


def _axis(bound, k: int, span, count: int, field: str) -> np.ndarray:
    """`count` unit points of coordinate k evenly spaced in its value: its whole range, or
    `span` (lower, upper; SI or with units) inside it."""
    cell, unit = bound.spec.source, bound.units[k]
    lo, hi = _values(bound, k, np.array([0.0, 1.0]))
    if span is not None:
        if not isinstance(span, tuple | list) or len(span) != 2:
            raise InputError(field, f"give (lower, upper), got {span!r}")
        try:
            a, b = (to_si(v, "length" if unit == "m" else "angle") for v in span)
        except InputError as exc:
            raise InputError(field, exc.message) from None
        if not a < b or a < min(lo, hi) - 1e-12 or b > max(lo, hi) + 1e-12:
            raise InputError(field, f"[{a:g}, {b:g}] must be increasing and inside "
                                    f"[{min(lo, hi):g}, {max(lo, hi):g}] {unit}")
        lo, hi = a, b
    wanted = np.linspace(lo, hi, count)
    if k < len(cell.names):
        return cell.unit_of(k, wanted)
    low, high = bound.held_range  # the self-motion joint
    return (wanted - low) / (high - low)


def _values(bound, k: int, u: np.ndarray) -> np.ndarray:
    """Coordinate k's values at unit values u of it."""
    points = np.tile(bound.unit_limits[:, 0], (len(u), 1))
    points[:, k] = u
    if k < len(bound.spec.source.names):
        return bound.spec.source.values(points[:, :len(bound.spec.source.names)])[:, k]
    low, high = bound.held_range
    return low + (high - low) * u


def _held(bound, held: dict, axes) -> dict[int, float]:
    """{coordinate index: unit value} of the coordinates `held` names (SI or with units)."""
    names, units = list(bound.names), list(bound.units)
    out = {}
    for name, value in held.items():
        where = f"held {name}"
        if name not in names:
            raise InputError(where, f"the cell has no task coordinate {name!r}; its "
                                    f"coordinates are {', '.join(names)}")
        k = names.index(name)
        if k in axes:
            raise InputError(where, "this coordinate is on an axis of the map")
        try:
            v = to_si(value, "length" if units[k] == "m" else "angle")
        except InputError as exc:
            raise InputError(where, exc.message) from None
        lo, hi = sorted(_values(bound, k, np.array([0.0, 1.0])))
        if not lo - 1e-12 <= v <= hi + 1e-12:
            raise InputError(where, f"{v:g} {units[k]} is outside the cell's [{lo:g}, {hi:g}]")
        out[k] = float(np.clip(bound.spec.source.unit_of(k, np.array([v]))[0]
                               if k < len(bound.spec.source.names) else
                               (v - bound.held_range[0]) / (bound.held_range[1]
                                                            - bound.held_range[0]), 0, 1))
    return out
