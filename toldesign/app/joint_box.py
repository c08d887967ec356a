"""A task-space allocation beside the joint-box one: how much the task's own workspace gives.

`toldesign solve PROBLEM --versus-joint-box` solves the problem's allocation twice, on its
task workspace and on the robot's joint box (sampled as the cell is, by its samples, method
and seed; else 2000 Sobol samples), and says by how much each group's tolerance is looser on
the task, and where the joint box's allocation is set: the configuration that limits it, its
tool pose and manipulability, and whether that pose is one of the task's at all.
"""

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..kinematics import ik
from ..kinematics.workspace import Workspace
from ..model.problem import Problem
from ..model.task_space import largest_manipulability
from .report import table

__all__ = ["Comparison", "compare", "text"]


@dataclass(frozen=True)
class Comparison:
    """The task workspace's solution and the joint box's, result by result."""

    task: object  # Solution
    box: object  # Solution

    @property
    def looser(self) -> np.ndarray:
        """(results, groups): task-space group tolerance / joint-box group tolerance."""
        return np.array([t.group_tolerances / b.group_tolerances
                         for t, b in zip(self.task.results, self.box.results, strict=True)])

    def limit(self, k: int = 0) -> dict:
        """Where the joint box's result k is set: its configuration, tool pose and
        manipulability, and whether the pose belongs to the task's cell (None: no cell)."""
        p, result = self.box.problem, self.box.results[k]
        index, held = result.active.configuration, len(p.configurations)
        q = (p.configurations[index] if index < held else
             self.box.certified[k].added[index - held])  # one that certification added
        T = p.robot.fk(q)
        w = float(ik.manipulability(p.robot.jacobian(q[None]))[0])
        task = self.task.problem.workspace
        in_cell = (bool(task.source.contains(T[None])[0]) if task.kind == "cell" else None)
        return {"configuration": q.tolist(), "tool_position": T[:3, 3].tolist(),
                "tool_axis": T[:3, 2].tolist(), "manipulability": w,
                "largest_manipulability": largest_manipulability(p.robot),
                "in_the_cell": in_cell, "envelope": result.active.envelope,
                "component": result.active.row}

    def to_dict(self) -> dict:
        return {"task_space": self.task.to_dict(), "joint_box": self.box.to_dict(),
                "looser": self.looser.tolist(),
                "joint_box_limit": [self.limit(k) for k in range(len(self.box.results))]}


def compare(problem: Problem, semantics=None, certify: bool = False) -> Comparison:
    """Solve `problem` (a task workspace) and the same allocation over the joint box."""
    if problem.task is None:
        raise InputError("versus_joint_box", "compares a task-space workspace with the joint "
                                             "box; this problem's workspace is the joint box")
    w = problem.workspace
    box = (Workspace(w.samples, w.method, w.seed) if w.kind == "cell"
           else Workspace.sobol(2000, seed=0))
    task = problem.solve(semantics, certify=certify)
    return Comparison(task, problem.with_workspace(box).solve(semantics, certify=certify))


def text(c: Comparison) -> str:
    """The two allocations side by side, and where the joint box's is set."""
    p, box = c.task.problem, c.box.problem
    names = p.allocation.groups.names
    units = ["mm" if p.robot.joints[m[0]].unit == "m" else "mrad"
             for m in p.allocation.groups.members]
    certified = " (certified)" if c.task.certified else ""
    rows = []
    for k, (t, b) in enumerate(zip(c.task.results, c.box.results, strict=True)):
        for g, name in enumerate(names):
            rows.append([f"{t.ratio:g}" if t.ratio is not None else "-", f"{name} ({units[g]})",
                         f"{t.group_tolerances[g] * 1e3:.6g}",
                         f"{b.group_tolerances[g] * 1e3:.6g}", f"{c.looser[k, g]:.3f}"])
    lines = [p.title,
             f"{p.allocation.objective} allocation{certified}, {c.task.semantics} semantics: "
             f"the {p.workspace.kind} ({p.size:,} configurations) beside the joint box "
             f"({box.size:,} {box.workspace.method} samples, seed {box.workspace.seed})",
             table(["k1/k2", "group", p.workspace.kind, "joint box",
                    f"{p.workspace.kind} / joint box"], rows)]
    limit = c.limit(0)
    position = ", ".join(f"{v * 1e3:.0f}" for v in limit["tool_position"])
    axis = np.array(limit["tool_axis"])
    tilt = np.degrees(np.arccos(np.clip(-axis[2], -1, 1)))
    where = ("" if limit["in_the_cell"] is None else
             " - a pose of the cell" if limit["in_the_cell"] else " - no pose of the cell")
    lines.append(
        f"the joint box's allocation is set by envelope [{limit['envelope']}] "
        f"{limit['component'] or 'norm'} at q = ("
        + ", ".join(f"{np.degrees(v):.1f}" for v in limit["configuration"]) + ") deg: the tool "
        f"at ({position}) mm in the base frame, its axis {tilt:.0f} deg from straight down, "
        f"manipulability {limit['manipulability'] / limit['largest_manipulability']:.2g} of "
        f"the arm's largest{where}")
    return "\n".join(lines)
