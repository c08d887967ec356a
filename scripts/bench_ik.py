"""Bench section `ik` (scripts/bench.py): inverse kinematics against its peers.

The Robotics Toolbox for Python's DH models of the UR5 and the Panda (their URDF models need a
download), the same chains built in toldesign (`Robot.from_dh`, their tools too) and in
Pinocchio (one revolute-z joint per link, the fixed transforms as placements), their forward
kinematics checked equal. The same poses (fk of random configurations within the limits) and
the same seeds (those configurations plus 0.1 rad of Gaussian noise per joint) for every
solver, and the same residual: a pose is solved when the returned configuration, within the
joint limits, reaches it to 1e-10 m and 1e-10 rad (checked here with toldesign's fk).

- the Robotics Toolbox's `ik_LM` (Levenberg-Marquardt, Chan's damping), one call per pose from
  its seed, tol = 5e-21 on E = e'e / 2 (|e| <= 1e-10), random restarts as it does them; called
  on the model's ETS (`model.ets().ik_LM`): the DH robot's own `ik_LM` returns, for the Panda,
  configurations whose fkine is 0.6 m from the pose it reports solved (roboticstoolbox 1.5.0);
- Pinocchio's CLIK loop, as its documentation's inverse-kinematics example writes it
  (log6 error, Jlog6, damped least squares), with full steps and damping 1e-12 so that it
  converges in a few iterations, to |log6| <= 1e-10, in a Python loop over poses;
- toldesign's `Solver.solve_one` (one branch: LM from each pose's seed) on the whole batch,
  on one and on two workers; and `solve_all` (every branch within the limits: the UR5's
  closed form, polished by LM; and the multi-start on both, the Panda's q7 held at the seed's
  value, its self-motion coordinate).
"""

import statistics
import time

import numpy as np

from toldesign.kinematics import ik
from toldesign.kinematics.poses import rotation_log
from toldesign.kinematics.robot import Robot, revolute


def robot_of(model) -> Robot:
    """toldesign's robot of a Robotics Toolbox DH model, its tool and joint limits (+-pi
    where the model gives none)."""
    joints = [revolute(f"q{k + 1}", *(link.qlim if link.qlim is not None else (-np.pi, np.pi)))
              for k, link in enumerate(model.links)]
    rows = [(link.a, link.alpha, link.d, link.offset) for link in model.links]
    tool = model.tool.A
    from toldesign.kinematics.poses import matrix_rpy

    return Robot.from_dh(joints, rows, convention="modified" if model.mdh else "standard",
                         tool=(tool[:3, 3].tolist(), matrix_rpy(tool[:3, :3]).tolist()),
                         name=model.name)


def pinocchio_of(pin, robot: Robot):
    """A Pinocchio model of the chain: a revolute-z joint per joint, the fixed transforms
    between them as placements; and its tool frame."""
    from toldesign.kinematics.ik_analytic import _elementary

    model, parent, fixed = pin.Model(), 0, np.eye(4)
    for e in robot.chain:
        fixed = fixed @ _elementary(e.kind, e.axis, e.offset)
        if e.joint is None:
            continue
        assert e.kind == "r" and e.axis == (0.0, 0.0, 1.0)
        parent = model.addJoint(parent, pin.JointModelRZ(), pin.SE3(fixed[:3, :3], fixed[:3, 3]),
                                robot.joints[e.joint].name)
        fixed = np.eye(4)
    frame = model.addFrame(pin.Frame("tool", parent, 0, pin.SE3(fixed[:3, :3], fixed[:3, 3]),
                                     pin.FrameType.OP_FRAME))
    return model, model.createData(), frame


def clik(pin, model, data, frame, target, q, limit=100, eps=1e-10, damp=1e-12):
    """Pinocchio's CLIK loop (its documentation's example), full steps."""
    goal = pin.SE3(target[:3, :3], target[:3, 3])
    for _ in range(limit):
        pin.framesForwardKinematics(model, data, q)
        iMd = data.oMf[frame].actInv(goal)
        err = pin.log(iMd).vector
        if np.linalg.norm(err) < eps:
            break
        J = pin.computeFrameJacobian(model, data, q, frame)
        J = -pin.Jlog6(iMd.inverse()) @ J
        q = pin.integrate(model, q, -J.T @ np.linalg.solve(J @ J.T + damp * np.eye(6), err))
    return q


def solved(robot: Robot, Q: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Whether each configuration reaches its pose to 1e-10 m and rad within the limits
    (revolute joints first brought within pi of their limits' middle, as copies)."""
    lo, hi = robot.limits[:, 0], robot.limits[:, 1]
    middle = (lo + hi) / 2
    Q = middle + np.remainder(Q - middle + np.pi, 2 * np.pi) - np.pi
    F = robot.fk(Q)
    position = np.linalg.norm(F[:, :3, 3] - T[:, :3, 3], axis=1)
    rotation = np.linalg.norm(rotation_log(T[:, :3, :3] @ np.swapaxes(F[:, :3, :3], 1, 2)),
                              axis=1)
    inside = np.all((Q >= lo - 1e-12) & (Q <= hi + 1e-12), axis=1)
    return (position <= 1e-10) & (rotation <= 1e-10) & inside


def bench_ik(args):
    try:
        import pinocchio as pin
        import roboticstoolbox as rtb
    except ImportError:
        return ("Inverse kinematics", ["peer"],
                [["not installed: pip install -e '.[bench]'"]], [])
    from bench import _version

    count = 200 if args.quick else 1000
    rows, notes = [], []
    for model in (rtb.models.DH.UR5(), rtb.models.DH.Panda()):
        more, note = _robot_rows(pin, model, count, args.repeats)
        rows += more
        notes.append(note)
    notes.append(f"{count} poses (fk of random configurations within the limits), seeds 0.1 "
                 "rad (sd) off per joint; 'solved': the configuration reaches its pose to "
                 "1e-10 m and rad within the limits; 'seed's branch': and is the configuration "
                 "the pose was made from (mod 2 pi; '-' for the Panda, whose one branch is a "
                 "point of its self-motion). Panda 'all': q7 held at the seed's value (its "
                 f"self-motion coordinate). Medians of {args.repeats}, interleaved; "
                 f"roboticstoolbox-python {_version('roboticstoolbox-python')}, pin "
                 f"{_version('pin')}.")
    headers = ["robot", "solver", "branches", "poses/s", "vs ik_LM", "solved",
               "seed's branch"]
    return "Inverse kinematics", headers, rows, notes


def _robot_rows(pin, model, count: int, repeats: int):
    """The rows of one robot, its variants interleaved, and a note on their agreement."""
    from bench import with_workers

    robot = robot_of(model)
    pin_model, pin_data, frame = pinocchio_of(pin, robot)
    rng = np.random.default_rng(22)
    lo, hi = robot.limits[:, 0], robot.limits[:, 1]
    Q0 = lo + (hi - lo) * rng.random((count, robot.dof))
    T = robot.fk(Q0)
    seeds = np.clip(Q0 + 0.1 * rng.normal(size=Q0.shape), lo, hi)
    agree = max(np.abs(model.fkine(q).A - robot.fk(q)).max() for q in Q0[:50])
    pin.framesForwardKinematics(pin_model, pin_data, Q0[0])
    agree = max(agree, np.abs(pin_data.oMf[frame].homogeneous - T[0]).max())
    solver, ets = ik.solver(robot), model.ets()
    held = 6 if robot.dof == 7 else None
    out = {}

    def record(label, call):
        def run():
            out[label] = call()
        return run

    one = {
        "Robotics Toolbox ik_LM, a loop": record("rtb", lambda: np.array(
            [ets.ik_LM(T[m], q0=seeds[m], tol=5e-21).q for m in range(count)])),
        "Pinocchio CLIK, a loop": record("pin", lambda: np.array(
            [clik(pin, pin_model, pin_data, frame, T[m], seeds[m]) for m in range(count)])),
        "toldesign solve_one, 1 worker": record("one1", with_workers(
            1, lambda: solver.solve_one(T, seeds)[0])),
        "toldesign solve_one, 2 workers": record("one2", with_workers(
            2, lambda: solver.solve_one(T, seeds)[0])),
    }
    every = {"toldesign solve_all, multi-start, 2 workers": record("all", with_workers(
        2, lambda: solver.solve_all(T, held=held, held_values=None if held is None else
                                    Q0[:, held], numeric=True)))}
    if solver.closed_form is not None:
        every["toldesign solve_all, closed form + LM, 2 workers"] = record(
            "closed", with_workers(2, lambda: solver.solve_all(T)))
    variants = {**one, **every}
    for call in variants.values():
        call()  # warm-up
    seconds = {label: [] for label in variants}
    for _ in range(repeats):
        for label, call in variants.items():
            start = time.perf_counter()
            call()
            seconds[label].append(time.perf_counter() - start)
    rate = {label: count / statistics.median(s) for label, s in seconds.items()}
    base = rate["Robotics Toolbox ik_LM, a loop"]
    rows = []
    for label, key in zip(one, ("rtb", "pin", "one1", "one2"), strict=True):
        Q = out[key]
        ok = solved(robot, Q, T)
        d = np.remainder(Q - Q0 + np.pi, 2 * np.pi) - np.pi
        seed_branch = np.abs(d).max(axis=1) < 1e-6
        rows.append([model.name, label, "one", f"{rate[label]:.3g}",
                     f"{rate[label] / base:.1f}x", f"{ok.mean():.1%}",
                     "-" if robot.dof > 6 else f"{(ok & seed_branch).mean():.1%}"])
    for label in every:
        found = out["all" if "multi" in label else "closed"]
        ok = solved(robot, found.configurations, T[found.pose])
        rows.append([model.name, label, f"all ({len(found.configurations) / count:.2f} "
                     "per pose)", f"{rate[label]:.3g}", f"{rate[label] / base:.1f}x",
                     f"{ok.mean():.1%}", f"{(found.counts > 0).mean():.1%} reached"])
    note = (f"{model.name}: {robot.dof} joints; largest difference of the three fk at the "
            f"poses: {agree:.1e}")
    return rows, note
