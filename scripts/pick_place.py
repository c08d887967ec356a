"""Write problems/data/ur5e-pick-place.csv: a recorded pick-and-place cycle of the UR5e.

A stand-in for a controller's log, made with toldesign's own inverse kinematics: the tool
(ur5e.toml's, its z axis straight down) moves from the ready pose to 150 mm above a part,
down to it, back up, over to 130 mm above the place on an arc through a point above the
middle of the table, turns the part by 90 deg about the vertical on the way, down, up, and
back to the ready pose. The path (lines and one arc, `model.task_path`) is solved a pose
every 2 mm and 1 deg on the branch of the ready pose, each pose continuing from the one
before (branches = "nearest"), and logged at a constant tool speed of 250 mm/s, as a 125 Hz
controller log would be: a time column, then q1 to q6 in degrees.

    python scripts/pick_place.py            # rewrites the CSV (the same bytes every run)
"""

from pathlib import Path

import numpy as np

from toldesign import load_problem
from toldesign.model.task_path import Path as TaskPath
from toldesign.model.task_path import Waypoint
from toldesign.model.task_space import TaskWorkspace

OUT = Path(__file__).resolve().parent.parent / "problems" / "data" / "ur5e-pick-place.csv"
SPEED = 0.25  # m/s along the path
READY = ["-90 deg", "-90 deg", "90 deg", "-90 deg", "-90 deg", "0 deg"]
DOWN = ("180 deg", 0, 0)  # the tool's z axis down
TURNED = ("180 deg", 0, "90 deg")  # ... and the part turned about the vertical


def cycle() -> TaskPath:
    ready = Waypoint.of(["-113.3 mm", "492.2 mm", "387.9 mm"], DOWN)  # fk of READY
    above_pick = Waypoint.of(["250 mm", "400 mm", "250 mm"], DOWN)
    pick = Waypoint.of(["250 mm", "400 mm", "100 mm"], DOWN)
    above_place = Waypoint.of(["-300 mm", "450 mm", "250 mm"], TURNED,
                              via=["0 mm", "550 mm", "320 mm"])
    place = Waypoint.of(["-300 mm", "450 mm", "120 mm"], TURNED)
    up = Waypoint.of(["-300 mm", "450 mm", "250 mm"], TURNED)
    back = Waypoint.of(["-113.3 mm", "492.2 mm", "387.9 mm"], DOWN)
    return TaskPath.of([ready, above_pick, pick, above_pick, above_place, place, up, back],
                       "2 mm", "1 deg")


def main() -> None:
    problem = load_problem("ur5e")
    path = cycle()
    task = problem.with_workspace(TaskWorkspace(path, branches="nearest", near=tuple(READY)))
    resolved = task.task.resolved
    if len(resolved.configurations) != resolved.poses:
        raise SystemExit("a pose of the cycle is unreachable")
    time = resolved.coordinates[:, 0] / SPEED
    degrees = np.degrees(resolved.configurations)
    lines = ["# a pick-and-place cycle of the UR5e, made by scripts/pick_place.py with "
             "toldesign's inverse kinematics",
             "time [s], " + ", ".join(f"{j.name} [deg]" for j in problem.robot.joints)]
    lines += [", ".join([f"{t:.4f}"] + [f"{round(v, 6) + 0.0:.6f}" for v in row])
              for t, row in zip(time, degrees, strict=True)]
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n")
    steps = np.abs(np.diff(resolved.configurations, axis=0)).max()
    print(f"wrote {OUT} ({len(time)} rows, {time[-1]:.2f} s, largest joint step "
          f"{np.degrees(steps):.3f} deg)")


if __name__ == "__main__":
    main()
