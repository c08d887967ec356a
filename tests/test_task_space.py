"""Task-space workspaces as a designer states them: cells, paths, poses and trajectories.

Each geometric claim is held by a closed form written here (a pose inside its box,
cylinder or sphere; a tool axis within its cone, whose tilt is uniform on the spherical cap;
a seam's poses on its circle, 2 pi r long); the inverse kinematics by the UR5e's analytic
inverse (`helpers.ur5e_inverse`); tables by the same poses given three ways. Refusals name
their field.
"""

import math
import tomllib
import warnings

import numpy as np
import pytest
from helpers import brute_force, problem_text, same_branches, ur5e_fk, ur5e_inverse

from toldesign import Problem, load_problem
from toldesign.errors import InputError, Note
from toldesign.kinematics.poses import matrix_rpy, rotation_log, rpy_matrix
from toldesign.model.loader import problem_from_dict
from toldesign.model.task_cell import Cell, Orientation
from toldesign.model.task_path import Path, Waypoint
from toldesign.model.task_space import TaskWorkspace
from toldesign.model.task_tables import PoseList, read_table


def unit(cell, count, seed=0):
    u = np.random.default_rng(seed).random((count, len(cell.names)))
    limits = cell.unit_limits()
    return np.where(limits[:, 1] > limits[:, 0], u, limits[:, 0])


FRAME = (["0.4 m", "0.1 m", "0.3 m"], ["10 deg", "-20 deg", "30 deg"])


@pytest.mark.parametrize("cell, inside", [
    (Cell.box(["200 mm", "100 mm", "50 mm"], frame=FRAME),
     lambda p: np.all(np.abs(p) <= np.array([0.1, 0.05, 0.025]) + 1e-12, axis=1)),
    (Cell.cylinder("80 mm", "40 mm", frame=FRAME),
     lambda p: (np.hypot(p[:, 0], p[:, 1]) <= 0.08 + 1e-12) & (np.abs(p[:, 2]) <= 0.02 + 1e-12)),
    (Cell.sphere("60 mm", frame=FRAME), lambda p: np.linalg.norm(p, axis=1) <= 0.06 + 1e-12),
])
def test_every_pose_of_a_cell_lies_in_its_region(cell, inside):
    T = cell.poses(unit(cell, 2000))
    F = cell.frame
    local = (T[:, :3, 3] - F[:3, 3]) @ F[:3, :3]  # back into the cell's frame
    assert inside(local).all()
    # the frame: rpy (10, -20, 30) deg about x, y, z of the base
    np.testing.assert_allclose(F[:3, :3], rpy_matrix(np.radians([10, -20, 30])), atol=1e-15)


def test_a_cylinder_and_a_sphere_are_filled_uniformly():
    """Uniform in volume: the share of points inside half the radius is 1/4 (a cylinder's
    area) and 1/8 (a sphere's volume), to 4 binomial standard deviations."""
    n = 20000
    for cell, share in ((Cell.cylinder("1 m", 0), 0.25), (Cell.sphere("1 m"), 0.125)):
        p = cell.poses(unit(cell, n, seed=1))[:, :3, 3]
        r = np.hypot(p[:, 0], p[:, 1]) if cell.shape == "cylinder" else np.linalg.norm(p, axis=1)
        assert abs((r <= 0.5).mean() - share) <= 4 * math.sqrt(share * (1 - share) / n)


def test_a_cone_of_orientations():
    """The tool axis within alpha of the cone's axis, uniform on the cap: P(tilt <= a) =
    (1 - cos a) / (1 - cos alpha); the roll about the tool axis is the last coordinate."""
    axis = np.array([0.0, 0.6, -0.8])
    alpha = math.radians(20)
    cell = Cell.box([0, 0, 0], Orientation.cone(axis, "20 deg"))
    n = 20000
    u = unit(cell, n, seed=2)
    R = cell.poses(u)[:, :3, :3]
    tilt = np.arccos(np.clip(R[:, :, 2] @ axis, -1, 1))
    assert tilt.max() <= alpha + 1e-12
    share = (1 - math.cos(alpha / 2)) / (1 - math.cos(alpha))
    assert abs((tilt <= alpha / 2).mean() - share) <= 4 * math.sqrt(share * (1 - share) / n)
    np.testing.assert_allclose(tilt, cell.values(u)[:, 3], atol=1e-7)
    # a roll turns the tool about its own axis: the axis stays, x turns by the roll's change
    v = u.copy()
    v[:, -1] = (v[:, -1] + 0.25) % 1  # a quarter turn more
    R2 = cell.poses(v)[:, :3, :3]
    np.testing.assert_allclose(R2[:, :, 2], R[:, :, 2], atol=1e-12)
    turn = np.linalg.norm(rotation_log(np.swapaxes(R, 1, 2) @ R2), axis=1)
    np.testing.assert_allclose(turn, np.pi / 2, atol=1e-9)


def test_an_axis_and_rpy_ranges():
    down = Cell.box([0, 0, 0], Orientation.axis([0, 0, -1], roll=["0 deg", "90 deg"]))
    R = down.poses(unit(down, 500))[:, :3, :3]
    np.testing.assert_allclose(R[:, :, 2], np.tile([0, 0, -1.0], (500, 1)), atol=1e-15)
    # Rx(pi) Rz(roll): x = (cos roll, -sin roll, 0), roll in [0, 90] deg
    roll = np.arctan2(-R[:, 1, 0], R[:, 0, 0])
    assert roll.min() >= -1e-12 and roll.max() <= np.pi / 2 + 1e-12
    ranges = Cell.box([0, 0, 0], Orientation.rpy(roll=["-10 deg", "10 deg"],
                                                 pitch=["0 deg", "30 deg"], yaw=["5 deg", "5 deg"]))
    rpy = np.degrees(matrix_rpy(ranges.poses(unit(ranges, 500))[:, :3, :3]))
    assert rpy[:, 0].min() >= -10 - 1e-9 and rpy[:, 0].max() <= 10 + 1e-9
    assert rpy[:, 1].min() >= -1e-9 and rpy[:, 1].max() <= 30 + 1e-9
    np.testing.assert_allclose(rpy[:, 2], 5, atol=1e-9)


def test_a_grid_over_a_full_turn_repeats_no_roll():
    robot = load_problem("ur5e").robot
    cell = Cell.box([0, 0, 0], Orientation.axis([0, 0, -1]), frame=(["0.5 m", 0, "0.2 m"],
                                                                    [0, 0, 0]))
    problem = Problem(robot, TaskWorkspace(cell, samples=8, method="grid"),
                      load_problem("ur5e").envelopes)
    roll = problem.task.resolved.coordinates[:, 3]
    assert len(np.unique(np.round(roll, 12))) == 8  # -180 deg and +180 deg are one


def test_a_path_of_lines_and_arcs():
    """The seam of panda-seam: two half circles of radius 100 mm, 2 pi r long, every pose
    on the circle, no step longer than 5 mm; `pose_at` agrees with the steps."""
    problem = load_problem("panda-seam")
    path = problem.workspace.source
    assert path.length == pytest.approx(2 * math.pi * 0.1, rel=1e-12)
    T, s = path.sampled()
    centre = np.array([0.5, 0.0, 0.3])
    np.testing.assert_allclose(np.linalg.norm(T[:, :3, 3] - centre, axis=1), 0.1, atol=1e-12)
    np.testing.assert_allclose(T[:, 2, 3], 0.3, atol=1e-12)
    steps = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1)
    assert steps.max() <= 0.005 and len(T) == math.ceil(math.pi * 0.1 / 0.005) * 2 + 1
    np.testing.assert_allclose(T[:, :3, 2], np.tile([0, 0, -1.0], (len(T), 1)), atol=1e-12)
    np.testing.assert_allclose(path.pose_at(s), T, atol=1e-12)


def test_a_line_turning_the_tool_takes_angle_steps():
    a = Waypoint.of([0, 0, 0], [0, 0, 0])
    b = Waypoint.of(["10 mm", 0, 0], [0, 0, "90 deg"])
    T, s = Path.of([a, b], "5 mm", "2 deg").sampled()
    assert len(T) == 46  # 90 / 2 = 45 steps, more than 10 / 5
    turns = np.linalg.norm(rotation_log(np.swapaxes(T[:-1, :3, :3], 1, 2) @ T[1:, :3, :3]),
                           axis=1)
    np.testing.assert_allclose(turns, math.radians(2), atol=1e-12)


TABLE = [[400.0, 100.0, 300.0, 180.0, 0.0, 30.0], [450.0, -50.0, 250.0, 170.0, 10.0, -60.0]]


def test_poses_from_a_table_three_ways_and_with_a_quaternion():
    columns = ["x [mm]", "y [mm]", "z [mm]", "roll [deg]", "pitch [deg]", "yaw [deg]"]
    text = ", ".join(columns) + "\n" + "\n".join(", ".join(map(str, r)) for r in TABLE)
    inline = PoseList.from_table(read_table(columns=columns, rows=TABLE)).poses
    parsed = PoseList.from_table(read_table("# comment\n" + text)).poses
    np.testing.assert_array_equal(inline, parsed)
    np.testing.assert_allclose(parsed[0, :3, 3], [0.4, 0.1, 0.3], atol=1e-15)
    np.testing.assert_allclose(parsed[1, :3, :3], rpy_matrix(np.radians([170, 10, -60])),
                               atol=1e-15)
    # the same orientations as quaternions (w, x, y, z), from the matrices' own algebra
    quaternions = []
    for R in parsed[:, :3, :3]:
        w = rotation_log(R)
        angle = np.linalg.norm(w)
        quaternions.append([math.cos(angle / 2), *(np.sin(angle / 2) * w / angle)])
    rows = [[*r[:3], *q] for r, q in zip(TABLE, quaternions, strict=True)]
    by_quaternion = PoseList.from_table(read_table(
        columns=["x [mm]", "y [mm]", "z [mm]", "qw", "qx", "qy", "qz"], rows=rows)).poses
    np.testing.assert_allclose(by_quaternion, parsed, atol=1e-12)


@pytest.mark.parametrize("text, field, words", [
    ("x, y, z, roll, pitch\n1, 2, 3, 0, 0", "table", "roll, pitch, yaw"),
    ("x, y, z, roll, pitch, yaw, speed\n1, 2, 3, 0, 0, 0, 1", "table", "unknown column 'speed'"),
    ("x, y, roll, pitch, yaw\n1, 2, 0, 0, 0", "table", "no column 'z'"),
    ("x [mm], y, z, qw, qx, qy, qz\n1, 2, 3, 0, 0, 0, 0", "table: row 1", "quaternion is zero"),
    ("x, y, z, qw, qx, qy, qz\n1, 2, 3, 1, 0, nan, 0", "table: row 1, column qy", "not a finite"),
    ("x, y, z, qw, qx, qy, qz\n1, 2, 3, 1, 0", "table: row 1", "5 values for 7 columns"),
    ("x [deg], y, z, qw, qx, qy, qz\n1, 2, 3, 1, 0, 0, 0", "table: column x", "length"),
    ("x, x, z\n1, 2, 3", "table: column x", "named twice"),
])
def test_a_bad_pose_table_is_refused_naming_where(text, field, words):
    with pytest.raises(InputError) as caught:
        PoseList.from_table(read_table(text))
    assert caught.value.field == field and words in caught.value.message


def ur5e_with(workspace: dict) -> dict:
    data = tomllib.loads(problem_text("ur5e"))
    data["workspace"] = workspace
    return data


def test_a_trajectory_names_its_joints():
    rows = [[0.0, 10, -90, 90, -90, -90, 0], [0.008, 11, -91, 89, -90, -90, 1]]
    columns = ["time [s]", "q2 [deg]", "q1 [deg]", "q3 [deg]", "q4 [deg]", "q5 [deg]",
               "q6 [deg]"]
    problem = problem_from_dict(ur5e_with({"trajectory": {"columns": columns, "rows": rows}}))
    np.testing.assert_allclose(np.degrees(problem.configurations[1]), [-91, 11, 89, -90, -90, 1])
    for change, words in (({"columns": columns[:-1], "rows": [r[:-1] for r in rows]},
                           "no column for joint q6"),
                          ({"columns": columns[:-1] + ["q9 [deg]"], "rows": rows},
                           "'q9' names no joint"),
                          ({"columns": columns, "rows": [rows[0][:2] + [400] + rows[0][3:]]},
                           "outside the joint limits")):
        with pytest.raises(InputError, match=words):
            problem_from_dict(ur5e_with({"trajectory": change}))


def test_the_pick_and_place_trajectory_is_its_scripts():
    """The shipped CSV is what scripts/pick_place.py writes: each row's tool pose on the
    script's path (the tool axis down), the joints continuous (steps under 1 deg)."""
    problem = load_problem("ur5e-pick-place")
    Q = problem.configurations
    assert len(Q) == 924
    T = ur5e_fk(Q)
    np.testing.assert_allclose(T[:, 2, 2], -1.0, atol=1e-7)  # 1e-6 deg of rounding in the log
    assert np.degrees(np.abs(np.diff(Q, axis=0))).max() < 1.0


def test_unreachable_poses_are_refused_listing_the_first_ten_or_skipped():
    xs = [0.3, 0.4, 0.5, *np.linspace(1.2, 2.8, 17)]  # the UR5e reaches about 0.95 m
    rows = [[x, 0.0, 0.3, 180.0, 0.0, 0.0] for x in xs]
    table = {"columns": ["x [m]", "y [m]", "z [m]", "roll [deg]", "pitch [deg]", "yaw [deg]"],
             "rows": rows}
    with pytest.raises(InputError) as caught:
        assert problem_from_dict(ur5e_with({"poses": table})).configurations is None
    message = caught.value.message
    assert caught.value.field == "workspace" and message.startswith("17 of 20 poses")
    assert "poses 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, ...;" in message
    assert "unreachable = \"skip\"" in message
    skipping = problem_from_dict(ur5e_with({"poses": table, "unreachable": "skip"}))
    with pytest.warns(Note, match="17 of 20 poses are unreachable"):
        resolved = skipping.task.resolved
    assert sorted(set(resolved.pose.tolist())) == [0, 1, 2]
    listed = resolved.to_dict()["unreachable"]
    assert listed["count"] == 17 and [p["pose"] for p in listed["first"]] == list(range(3, 13))


def test_nearest_is_the_analytic_branch_nearest_near():
    near = ["0 deg", "-60 deg", "90 deg", "-120 deg", "-90 deg", "0 deg"]
    cell = {"shape": "box", "size": ["300 mm", "300 mm", "100 mm"],
            "frame": {"xyz": ["400 mm", "100 mm", "200 mm"]},
            "orientation": {"kind": "cone", "axis": [0, 0, -1], "angle": "30 deg"}}
    problem = problem_from_dict(ur5e_with({"cell": cell, "samples": 200, "branches": "nearest",
                                           "near": near}))
    resolved = problem.task.resolved
    assert len(resolved.configurations) == 200 and np.all(resolved.branch == 0)
    T = problem.robot.fk(resolved.configurations)
    exact = ur5e_inverse(T)
    q = np.radians([0, -60, 90, -120, -90, 0])
    for m, row in enumerate(exact):
        row = row[~np.isnan(row).any(axis=1)]
        distance = np.linalg.norm(np.remainder(row - q + np.pi, 2 * np.pi) - np.pi, axis=1)
        assert same_branches(resolved.configurations[m:m + 1], row[[np.argmin(distance)]],
                             1e-9)[0]


def test_a_seam_is_followed_continuously_with_the_self_motion_held():
    problem = load_problem("panda-seam")
    resolved = problem.task.resolved
    Q = resolved.configurations
    assert len(Q) == 5 * 127  # five values of q3 x 127 poses, every one reached
    np.testing.assert_allclose(np.unique(np.round(np.degrees(Q[:, 2]), 9)),
                               [-30, -15, 0, 15, 30])
    for value in np.unique(Q[:, 2]):
        track = Q[Q[:, 2] == value]
        assert np.degrees(np.abs(np.diff(track, axis=0))).max() < 5  # 5 mm steps: no jump
    T = problem.robot.fk(Q)
    np.testing.assert_allclose(T[:, :3, 2], np.tile([0, 0, -1.0], (len(T), 1)), atol=1e-10)


def test_a_singular_pose_is_flagged_with_its_manipulability():
    robot = load_problem("ur5e").robot
    q = np.radians([[0, -90, 90, -90, 0, 0], [0, -60, 80, -110, -90, 0]])  # q5 = 0: wrist
    T = robot.fk(q)
    rows = [[*t[:3, 3], *np.degrees(matrix_rpy(t[:3, :3]))] for t in T]
    table = {"columns": ["x", "y", "z", "roll [deg]", "pitch [deg]", "yaw [deg]"],
             "rows": rows}
    problem = problem_from_dict(ur5e_with({"poses": table}))
    with pytest.warns(Note, match="near a singularity"):
        resolved = problem.task.resolved
    singular = resolved.to_dict()["near_singular"]
    assert singular["count"] >= 1 and all(f["pose"] == 0 for f in singular["first"])
    assert all(f["manipulability"] < 1e-3 * singular["largest_manipulability"]
               for f in singular["first"])


@pytest.mark.parametrize("workspace, field, words", [
    ({"samples": 10, "path": {"step": "5 mm", "waypoints": [{"xyz": [0, 0, 0]}] * 2}},
     "workspace", "samples a joint box or a cell"),
    ({"samples": 10, "branches": "all"}, "workspace", "inverse kinematics options"),
    ({"cell": {"shape": "box", "radius": 1}}, "workspace.cell", "a box is given by size"),
    ({"cell": {"shape": "box", "size": [0, 0, 0],
               "orientation": {"kind": "fixed", "axis": [0, 0, 1]}}},
     "workspace.cell.orientation", "do not go with kind = 'fixed'"),
    ({"cell": {"shape": "box", "size": [0, 0, 0], "orientation": {"kind": "cone",
                                                                 "axis": [0, 0, 1]}}},
     "workspace.cell.orientation", "needs angle"),
    ({"cell": {"shape": "box", "size": [0, 0, 0]}, "branches": "nearest"}, "near",
     "needs `near`"),
    ({"poses": {"csv": "x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0", "file": "a.csv"}},
     "workspace.poses", "one of `file`"),
    ({"poses": {"file": "poses.csv"}}, "workspace.poses.file", "can name no file"),
    ({"trajectory": {"csv": "q1\n0"}, "near": [0] * 6}, "workspace", "for a cell, a path"),
    ({"path": {"step": "5 mm", "waypoints": [{"xyz": [0, 0, 0]}, {"xyz": [0, 0, 0]}]}},
     "workspace.path.waypoints[1]", "is the previous waypoint again"),
    ({"path": {"step": "5 mm", "waypoints": [{"xyz": [0, 0, 0]},
                                             {"xyz": [1, 0, 0], "via": [0.5, 0, 0]}]}},
     "workspace.path.waypoints[1].via", "no circle"),
    ({"path": {"step": "0.01 mm", "waypoints": [{"xyz": ["400 mm", 0, "200 mm"]},
                                                {"xyz": ["600 mm", 0, "200 mm"]}]}},
     "workspace.path.step", "a path is held at once"),
    ({"path": {"step": "1 nm", "waypoints": [{"xyz": [0, 0, 0]}, {"xyz": ["1 m", 0, 0]}]}},
     "workspace.path.step", "at most 1,000,000"),
])
def test_a_bad_task_workspace_is_refused_naming_its_field(workspace, field, words):
    with pytest.raises(InputError) as caught:
        assert problem_from_dict(ur5e_with(workspace)).configurations is None
    assert caught.value.field == field, caught.value
    assert words in caught.value.message


def test_a_seven_joint_arm_states_its_self_motion():
    data = tomllib.loads(problem_text("panda"))
    data["workspace"] = {"cell": {"shape": "sphere", "radius": "50 mm",
                                  "frame": {"xyz": ["500 mm", 0, "400 mm"]}}}
    with pytest.raises(InputError, match="name the joint") as caught:
        problem_from_dict(data)
    assert caught.value.field == "workspace.self_motion"
    data["workspace"]["self_motion"] = {"joint": "q9"}
    with pytest.raises(InputError, match="no joint 'q9'"):
        problem_from_dict(data)


def test_a_map_over_the_cell_is_the_worst_over_each_cells_branches():
    """Each map cell: the largest brute-force utilisation over every analytic branch of its
    poses (the cell's x and y on the grid, its roll as the map drew it)."""
    problem = load_problem("ur5e-drilling")
    t = np.full(6, 0.38e-3)
    m = problem.utilisation_map(t, "x", "y", grid=3, samples_per_cell=2, seed=4)
    assert m.xs.tolist() == pytest.approx([-0.2, 0.0, 0.2]) and m.sampled == ("roll",)
    roll = np.random.default_rng(4).random((3, 3, 2, 1))[..., 0] * 2 * np.pi - np.pi
    for j, y in enumerate(m.ys):
        for i, x in enumerate(m.xs):
            c, s = np.cos(roll[j, i]), np.sin(roll[j, i])
            T = np.zeros((2, 4, 4))
            T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, -s, -c
            T[:, 2, 2], T[:, 3, 3] = -1, 1
            T[:, :3, 3] = [0.5 + x, y, 0.15]
            Q = ur5e_inverse(T).reshape(-1, 6)
            Q = Q[~np.isnan(Q).any(axis=1)]
            worst = max(brute_force(e, problem.robot.jacobian(Q, e.frame), t).max()
                        for e in problem.envelopes)
            assert m.values[j, i] == pytest.approx(worst, rel=1e-12)


@pytest.mark.slow
def test_a_streamed_cell_is_the_cell_held_at_once():
    """13,000 drilling poses (x 16 possible branches is more than 200,000 to hold) solved
    chunk by chunk: the same tolerances as a joint workspace listing every configuration."""
    problem = load_problem("ur5e-drilling").with_samples(13_000)
    assert problem.streamed
    streamed = problem.solve().results[0]
    listed = problem.with_workspace(__import__("toldesign").Workspace.listed(
        problem.sampler.sample())).solve().results[0]
    np.testing.assert_allclose(streamed.tolerances, listed.tolerances, rtol=1e-12, atol=0)


def test_a_study_sweeps_the_cell_and_a_waypoint():
    from toldesign.model.study import build_study

    study = build_study({"problem": "ur5e-drilling", "axes": [
        {"path": "workspace.cell.size", "values": [["200 mm", "150 mm", 0],
                                                   ["400 mm", "300 mm", 0]]},
        {"path": "workspace.samples", "values": [50]}]})
    sizes = [p.problem["workspace"]["cell"]["size"] for p in study.points]
    assert sizes == [["200 mm", "150 mm", 0], ["400 mm", "300 mm", 0]]
    small, large = (problem_from_dict(p.problem).solve().results[0] for p in study.points)
    assert small.tolerances[0] >= large.tolerances[0]  # a smaller panel allows as much or more
    seam = build_study({"problem": "panda-seam", "axes": [
        {"path": "workspace.path.waypoints[1].via", "values": [[0, "80 mm", 0]]}]})
    assert seam.points[0].problem["workspace"]["path"]["waypoints"][1]["via"][1] == "80 mm"


def test_the_python_api_takes_a_task_workspace():
    problem = load_problem("ur5e")
    cell = Cell.box(["100 mm", "100 mm", 0], Orientation.axis([0, 0, -1]),
                    frame=(["500 mm", 0, "150 mm"], [0, 0, 0]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no pose unreachable or singular
        task = problem.with_workspace(TaskWorkspace(cell, samples=64, method="sobol", seed=3))
        d = task.to_dict()["workspace"]
    assert d["kind"] == "cell" and d["poses"] == 64 and d["branches"] == {"8": 64}
    assert task.solve().results[0].tolerances[0] > problem.solve().results[0].tolerances[0]


def test_solve_versus_the_joint_box_through_the_cli():
    """Both allocations as `solve --json` gives each, their ratio, and where the joint
    box's is set: a pose outside the cell (the panel is 150 mm above the base, the tool
    vertical)."""
    import json

    from click.testing import CliRunner

    from toldesign.app.cli import cli
    from toldesign.model.responses import ComparisonResponse

    out = CliRunner().invoke(cli, ["solve", "ur5e-drilling", "--versus-joint-box", "--json"])
    assert out.exit_code == 0, out.output
    d = json.loads(out.stdout)
    ComparisonResponse.model_validate(d, strict=False)
    alone = json.loads(CliRunner().invoke(cli, ["solve", "ur5e", "--json"]).stdout)
    box = d["joint_box"]["results"][0]["tolerances"]
    assert box == pytest.approx(alone["results"][0]["tolerances"], rel=1e-12)  # the same box
    cell = d["task_space"]["results"][0]["tolerances"]
    assert d["looser"][0] == pytest.approx([cell["q1"] / box["q1"], cell["q4"] / box["q4"]])
    assert d["looser"][0][0] > 1.5  # measured 1.585
    limit = d["joint_box_limit"][0]
    assert limit["in_the_cell"] is False and limit["tool_position"][2] < 0  # below the base
    refused = CliRunner().invoke(cli, ["solve", "ur5e", "--versus-joint-box"])
    assert refused.exit_code == 2 and "--versus-joint-box" in refused.stderr


@pytest.mark.slow
def test_a_report_on_a_cell_maps_its_task_coordinates():
    from toldesign.app import html_report

    built = html_report.build(load_problem("ur5e-drilling"), {}, False, 0, (None, None),
                              (None, None), 5, 10_000, 0, "toldesign report ur5e-drilling")
    assert (built.utilisation_map.x, built.utilisation_map.y) == ("x", "y")
    assert "utilisation map over x (-200 mm to 200 mm)" in html_report.render(built)


def test_a_catalogue_choice_over_a_cell():
    """The paper's robot buying its axes and encoders for a 200 mm cube of tool points, the
    tool axis within 30 deg of z (its Z-X-Z wrist, q4 and q6 in [0, 180] deg, reaches about
    half of those orientations: the others skipped): the cell's configurations give the same
    choice as the same configurations listed in the joint space."""
    data = tomllib.loads(problem_text("benhabib1987-catalogue"))
    data.pop("extends")
    base = tomllib.loads(problem_text("benhabib1987"))
    data["robot"] = base["robot"]
    data["envelopes"] = base["envelopes"]
    data["workspace"] = {"samples": 64, "method": "sobol", "seed": 3, "unreachable": "skip",
                         "cell": {
        "shape": "box", "size": ["200 mm", "200 mm", "200 mm"],
        "frame": {"xyz": ["500 mm", "500 mm", "500 mm"]},
        "orientation": {"kind": "cone", "axis": [0, 0, 1], "angle": "30 deg"}}}
    cell = problem_from_dict(data)
    with pytest.warns(Note, match="of 64 poses are unreachable"):
        chosen = cell.solve().results[0]
    from toldesign import Workspace

    listed = cell.with_workspace(Workspace.listed(cell.configurations)).solve().results[0]
    assert chosen.tolerances.tolist() == listed.tolerances.tolist()
    assert chosen.total_cost == listed.total_cost
