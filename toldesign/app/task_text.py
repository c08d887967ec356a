"""Text for task-space workspaces: what a workspace is, and where a configuration of it lies.

`workspace` says the cell, path, poses or trajectory and what inverse kinematics made of it;
`located` names a configuration by its pose, branch and task coordinates (lengths in mm,
angles in degrees), which is what a designer can find on the cell.
"""

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..model.problem import Problem

__all__ = ["coordinate", "located", "workspace"]


def coordinate(value: float, unit: str) -> str:
    """A task coordinate: mm, deg, or an index."""
    if unit == "m":
        return f"{value * 1e3:.4g} mm"
    if unit == "rad":
        return f"{math.degrees(value):.4g} deg"
    return f"{value:g}"


def located(p: "Problem", index: int) -> str | None:
    """Configuration `index` of a task workspace: "pose 12, branch 3 (x = 10 mm, ...)";
    None for a joint workspace, or beyond the resolved configurations (added ones)."""
    task = p.task
    if task is None or task.streamed or task.spec.kind == "trajectory":
        return None  # a trajectory's sample is all there is to say
    resolved = task.resolved
    if not 0 <= index < len(resolved.configurations):
        return None
    values = ", ".join(f"{n} = {coordinate(v, u)}" for n, v, u in
                       zip(resolved.names, resolved.coordinates[index], task.units, strict=True)
                       if n not in ("pose", "sample"))
    return (f"pose {resolved.pose[index]}, branch {resolved.branch[index]}"
            + (f" ({values})" if values else ""))


def workspace(p: "Problem") -> str:
    """One paragraph: the source, how it was sampled, and its configurations."""
    task, w = p.task, p.workspace
    source = w.source.to_dict()
    if w.kind == "cell":
        cell = w.source
        size = " x ".join(f"{v * 1e3:g}" for v in cell.dimensions) + " mm"
        origin = ", ".join(f"{v * 1e3:g}" for v in cell.frame[:3, 3])
        text = (f"a {cell.shape} cell of {size} centred at ({origin}) mm, orientation "
                f"{cell.orientation.kind}; {w.samples:,} {w.method} samples, seed {w.seed}")
    elif w.kind == "path":
        text = (f"a path of {source['waypoints']} waypoints ({source['arcs']} arcs), "
                f"{source['length'] * 1e3:.4g} mm long, a pose every "
                f"{w.source.step * 1e3:g} mm and {math.degrees(w.source.angle_step):g} deg")
    elif w.kind == "poses":
        text = f"{source['poses']:,} listed poses"
    else:
        return f"workspace: a trajectory of {source['rows']:,} recorded configurations"
    text += f"; task coordinates {', '.join(task.names)}"
    if task.held is not None:
        text += f" (self-motion: {w.self_motion.joint})"
    if task.streamed:
        return f"workspace: {text}; {task.poses:,} poses, solved chunk by chunk (streamed)"
    d = task.resolved.to_dict()
    branches = ", ".join(f"{n:,} poses with {b}" for b, n in d["branches"].items())
    how = "every branch" if w.branches == "all" else "the nearest branch"
    lines = [f"workspace: {text}",
             f"  {d['configurations']:,} configurations of {d['poses']:,} poses ({how}: "
             f"{branches or 'none'})"]
    if d["unreachable"]["count"]:
        lines.append(f"  {d['unreachable']['count']:,} poses unreachable, left out")
    if d["near_singular"]["count"]:
        lines.append(f"  {d['near_singular']['count']:,} configurations near a singularity "
                     f"(manipulability below {d['near_singular']['threshold']:g} of the "
                     "largest)")
    return "\n".join(lines)
