"""A validated `[workspace]` table of the task space -> `task_space.TaskWorkspace`.

The loader's part for cells, paths, poses and trajectories (`schema.WorkspaceSpec`): the
specs are in SI already; a CSV file is read here, through the loader's `read_text_file` (a
regular file of at most `MAX_CSV_BYTES`, UTF-8), and only for a problem read from a file: a
problem given as data (an HTTP body) names no file and gives the table inline instead.
"""

from pathlib import Path as FilePath

from ..errors import InputError
from .schema import CellSpec, PathSpec, PoseSpec, TableSpec, WorkspaceSpec
from .task_cell import Cell, Orientation, frame_pose
from .task_path import Path, Waypoint
from .task_space import SelfMotion, TaskWorkspace
from .task_tables import PoseList, Trajectory, read_table

__all__ = ["MAX_CSV_BYTES", "at_most", "task_workspace"]

MAX_CSV_BYTES = 64 * 2**20


def task_workspace(spec: WorkspaceSpec, files: bool, read_text) -> TaskWorkspace:
    """The task workspace of `spec` (its `task` is given); `read_text(path, limit, what)`
    reads a CSV file (the loader's `read_text_file`), allowed where `files` is set."""
    kind = spec.task
    if kind == "cell":
        source = _cell(spec.cell)
    elif kind == "path":
        source = _path(spec.path)
    else:
        table = _table(getattr(spec, kind), f"workspace.{kind}", files, read_text)
        source = (Trajectory(table) if kind == "trajectory" else
                  PoseList.from_table(table, _frame(spec.poses.frame)))
    motion = spec.self_motion
    return TaskWorkspace(
        source, samples=spec.samples or 500, method=spec.method, seed=spec.seed,
        branches=spec.branches or "all", near=None if spec.near is None else tuple(spec.near),
        unreachable=spec.unreachable or "refuse",
        self_motion=None if motion is None else SelfMotion(
            motion.joint, None if motion.range is None else tuple(motion.range), motion.count))


def at_most(spec: WorkspaceSpec, samples: int | None = None) -> tuple[str, int, str]:
    """The most configurations a task workspace may resolve to, without solving it: a
    cell's samples (or `samples`), a path's poses or a table's rows, times the self-motion's
    values and the branches a pose may have (`ik.MAX_BRANCHES` with every branch): the
    field that sets it, the count, and what it counts. What a service holds to its cap."""
    from ..kinematics.ik import MAX_BRANCHES

    kind = spec.task
    if kind == "cell":
        field, poses = ("samples", samples) if samples is not None else (
            "workspace.samples", spec.samples or 500)
    elif kind == "path":
        field, poses = "workspace.path.step", _path(spec.path).count
    else:
        table = getattr(spec, kind)
        field = f"workspace.{kind}"
        poses = (len(table.rows) if table.rows is not None else
                 sum(1 for line in (table.csv or "").splitlines()
                     if line.strip() and not line.lstrip().startswith("#")) - 1)
    if kind == "trajectory":
        return field, poses, "configurations (recorded rows)"
    values = spec.self_motion.count if spec.self_motion is not None else 1
    branches = 1 if spec.branches == "nearest" else MAX_BRANCHES
    what = (f"configurations ({poses:,} poses" + (f" x {values} self-motion values"
                                                   if values > 1 else "")
            + (f" x up to {branches} branches each)" if branches > 1 else ")"))
    return field, poses * values * branches, what


def _frame(frame: PoseSpec | None):
    return None if frame is None else frame_pose((frame.xyz, frame.rpy))


def _cell(spec: CellSpec) -> Cell:
    o = spec.orientation
    if o.kind == "fixed":
        orientation = Orientation.fixed(o.rpy or (0.0, 0.0, 0.0))
    elif o.kind == "axis":
        orientation = Orientation.axis(o.axis, o.roll)
    elif o.kind == "cone":
        orientation = Orientation.cone(o.axis, o.angle, o.roll)
    else:
        orientation = Orientation.rpy(o.roll, o.pitch, o.yaw)
    frame = (spec.frame.xyz, spec.frame.rpy)
    try:
        if spec.shape == "box":
            return Cell.box(spec.size, orientation, frame)
        if spec.shape == "cylinder":
            return Cell.cylinder(spec.radius, spec.height, orientation, frame)
        return Cell.sphere(spec.radius, orientation, frame)
    except InputError as exc:
        raise InputError("workspace." + exc.field, exc.message) from None


def _path(spec: PathSpec) -> Path:
    waypoints = [Waypoint.of(w.xyz, w.rpy, w.via, f"workspace.path.waypoints[{k}]")
                 for k, w in enumerate(spec.waypoints)]
    try:
        return Path.of(waypoints, spec.step, spec.angle_step,
                       (spec.frame.xyz, spec.frame.rpy))
    except InputError as exc:
        raise InputError("workspace." + exc.field.removeprefix("workspace."),
                         exc.message) from None


def _table(spec: TableSpec, where: str, files: bool, read_text):
    if spec.file is not None:
        if not files:
            raise InputError(f"{where}.file", "a problem given as data, not read from a file, "
                                              "can name no file: give the table inline, as "
                                              "`csv` text or `columns` and `rows`")
        try:
            text = read_text(FilePath(spec.file), MAX_CSV_BYTES, "CSV file")
        except InputError as exc:
            raise InputError(f"{where}.file ({exc.field})", exc.message) from None
        return read_table(text, where=f"{where}.file ({spec.file})")
    if spec.csv is not None:
        return read_table(spec.csv, where=f"{where}.csv")
    return read_table(columns=spec.columns, rows=spec.rows, where=where)
