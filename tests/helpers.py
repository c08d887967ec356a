"""Test-side references shared by the test files: written here from first principles, never
from the code under test (beyond fk and the Jacobian they check or build on).

- `brute_force`: an envelope's worst-case utilisation by enumerating all 2^N sign vertices
  dq = s * t of the joint-error box and evaluating the requirement on e = J dq directly;
- `fd_jacobian`, `fd_twist`: central finite differences of `robot.fk`;
- `reference_sample`: the documented sampling of the joint box, written out with numpy/scipy;
- `running_server`: the real HTTP service on a free loopback port, stopped with every process
  it started (the service's tests and its fuzz run).
"""

import contextlib
import itertools
import os
import signal
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from toldesign.model import envelopes as env
from toldesign.model.bundled import PROBLEMS_DIR, bundled_problems

__all__ = ["ALL_TYPES", "BUNDLED", "adversarial_worst", "brute_force", "fd_jacobian",
           "fd_twist", "problem_text", "random_configurations", "random_robot",
           "reference_sample", "run_cli", "write_file"]

def _joint_workspace(path) -> bool:
    from toldesign.model.loader import read_problem_file

    workspace = read_problem_file(path).get("workspace", {})
    return not any(k in workspace for k in ("cell", "path", "poses", "trajectory"))


# the bundled problems over joint workspaces (sampled or listed): those the robot, kernel and
# sampling tests take; the task-space ones (ur5e-drilling, panda-seam, ur5e-pick-place) put
# ur5e's and panda's robots and envelopes on a cell, a path, a trajectory, and
# tests/test_task_space.py takes them
BUNDLED = sorted(name for name, path in bundled_problems().items() if _joint_workspace(path))

# One of each envelope kind, in both frames and about each axis where that matters.
ALL_TYPES = [
    env.prism((1e-3, 2e-3, 0.5e-3), "tool"),
    env.prism((1e-3, 1e-3, 1e-3), "base"),
    env.sphere(1e-3),
    env.cone("z", 2e-3),
    env.cone("x", 3e-3),
    env.pyramid("z", (1e-3, 2e-3)),
    env.pyramid("y", (2e-3, 1e-3)),
    env.triangle("y", 1e-3),
    env.triangle("z", 2e-3),
]


def problem_text(name):
    """A bundled problem file's text without its own expectations (the [[expect]] tables,
    which come last): edited copies of it change what those expectations refer to."""
    return (PROBLEMS_DIR / f"{name}.toml").read_text().split("\n[[expect]]")[0]


def run_cli(*args):
    """The command line, in-process, on `args` made strings (paths too)."""
    from click.testing import CliRunner

    from toldesign.app.cli import cli

    return CliRunner().invoke(cli, [str(a) for a in args])


def write_file(folder: Path, text: str, name: str = "p.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def random_configurations(robot, count, seed):
    """(count, N) uniform configurations inside the robot's joint limits."""
    lo, hi = robot.limits[:, 0], robot.limits[:, 1]
    return lo + (hi - lo) * np.random.default_rng(seed).random((count, robot.dof))


def reference_sample(limits, count, method, seed=0):
    """The workspace sampling as documented (README, [workspace]), written out: uniform draws
    of default_rng(seed), a scrambled Sobol sequence of scipy seeded by seed, or a full grid
    of floor(count^(1/N)) values per joint, the last joint varying fastest."""
    limits = np.asarray(limits, dtype=float)
    lo, hi = limits[:, 0], limits[:, 1]
    dof = len(limits)
    if method == "random":
        return lo + (hi - lo) * np.random.default_rng(seed).random((count, dof))
    if method == "sobol":
        from scipy.stats import qmc

        with warnings.catch_warnings():  # counts that are no power of two are meant here
            warnings.simplefilter("ignore", UserWarning)
            u = qmc.Sobol(d=dof, scramble=True, seed=seed).random(count)
        return lo + (hi - lo) * u
    if method == "grid":
        per_axis = int(np.floor(count ** (1 / dof) + 1e-9))
        axes = [np.linspace(a, b, per_axis) for a, b in limits]
        return np.array(list(itertools.product(*axes)))
    raise ValueError(method)


def brute_force(envelope, J, t):
    """Largest utilisation over the 2^N vertices of the box |dq| <= t, per configuration.

    J: (M, 6, N) Jacobians in the envelope's frame. The requirement is evaluated on the
    error e = J[rows] (s * t) itself at every sign vector s: max_i |e_i| / c_i, or ||e|| / R.
    """
    t = np.asarray(t, dtype=float)
    vertices = np.array(list(itertools.product((1.0, -1.0), repeat=len(t)))) * t  # (2^N, N)
    limits = np.asarray(envelope.limits, dtype=float)
    best = np.empty(len(J))
    for start in range(0, len(J), 8192):  # bounded memory: (chunk, r, 2^N) errors at a time
        e = J[start:start + 8192, list(envelope.rows), :] @ vertices.T
        if envelope.euclidean:
            value = np.sqrt((e * e).sum(axis=1)) / limits[0]
        else:
            value = (np.abs(e) / limits[:, None]).max(axis=1)
        best[start:start + 8192] = value.max(axis=1)
    return best


def _vee(S):
    """(M, 3) axial vectors of the skew parts of S (M, 3, 3)."""
    return np.stack([S[:, 2, 1] - S[:, 1, 2], S[:, 0, 2] - S[:, 2, 0],
                     S[:, 1, 0] - S[:, 0, 1]], axis=1) / 2


def fd_twist(robot, Q, dQ, frame, h):
    """(M, 6) central difference of fk along dQ: d/dh of fk(Q + h dQ) at h = 0, as [dp, w].

    dp: the tool point's velocity, in base coordinates or (frame "tool") R^T dp; w: the
    axial vector of the skew part of dR R^T (base) or R^T dR (tool). Truncation ~h^2,
    rounding ~eps / h relative to the entries of fk (~1).
    """
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    R = robot.fk(Q)[:, :3, :3]
    Tp, Tm = robot.fk(Q + h * dQ), robot.fk(Q - h * dQ)
    dp = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
    dR = (Tp[:, :3, :3] - Tm[:, :3, :3]) / (2 * h)
    Rt = np.swapaxes(R, 1, 2)
    if frame == "base":
        return np.concatenate([dp, _vee(dR @ Rt)], axis=1)
    return np.concatenate([np.einsum("mij,mj->mi", Rt, dp), _vee(Rt @ dR)], axis=1)


def fd_jacobian(robot, Q, frame, h=1e-6):
    """(M, 6, N) Jacobians by central differences of fk, one joint at a time (h = 1e-6:
    truncation ~h^2 |f'''| ~ 1e-12, rounding ~eps / h ~ 2e-10, both absolute)."""
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    columns = [fd_twist(robot, Q, np.eye(Q.shape[1])[j], frame, h) for j in range(Q.shape[1])]
    return np.stack(columns, axis=2)


def random_robot(seed, scale=1.0):
    """A random serial arm of 2 to 7 joints as a URDF (revolute about skewed unit axes,
    one in four prismatic along one; random origins, a random tool offset), with lengths
    times `scale`: the robot, and a list of envelopes sized to it (positions x scale)."""
    import math

    from toldesign import Robot

    rng = np.random.default_rng(seed)
    count = int(rng.integers(2, 8))
    parent, body = "base", []
    for k in range(count):
        xyz = " ".join(repr(float(v)) for v in rng.uniform(-0.3, 0.3, 3) * scale)
        rpy = " ".join(repr(float(v)) for v in rng.uniform(-math.pi, math.pi, 3))
        axis = rng.normal(size=3) if rng.random() < 0.7 else np.eye(3)[rng.integers(3)]
        axis = " ".join(repr(float(v)) for v in axis / np.linalg.norm(axis))
        if rng.random() < 0.25:
            kind, limits = "prismatic", sorted(rng.uniform(-0.3, 0.3, 2) * scale)
        else:
            kind = "revolute"
            limits = ([-math.pi, math.pi] if rng.random() < 0.2
                      else sorted(rng.uniform(-math.pi, math.pi, 2)))
        body.append(f'<link name="l{k}"/><joint name="q{k + 1}" type="{kind}">'
                    f'<parent link="{parent}"/><child link="l{k}"/>'
                    f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>'
                    f'<limit lower="{float(limits[0])!r}" upper="{float(limits[1])!r}" '
                    'effort="1" velocity="1"/></joint>')
        parent = f"l{k}"
    tool = " ".join(repr(float(v)) for v in rng.uniform(-0.15, 0.15, 3) * scale)
    body.append(f'<link name="tip"/><joint name="tool" type="fixed"><parent link="{parent}"/>'
                f'<child link="tip"/><origin xyz="{tool}"/></joint>')
    robot = Robot.from_urdf(f'<robot name="r{seed}"><link name="base"/>{"".join(body)}'
                            '</robot>', "base", "tip")
    envelopes = [rng.choice([env.prism(1e-3 * scale, "tool"), env.prism(1e-3 * scale, "base"),
                             env.sphere(1e-3 * scale)]),
                 rng.choice([env.cone("z", 2e-3), env.pyramid("x", (1e-3, 2e-3)),
                             env.triangle("y", 2e-3), env.prism((1e-3 * scale, 2e-3 * scale,
                                                                 1.5e-3 * scale), "tool")])]
    return robot, envelopes


def adversarial_worst(robot, envelope, t, box, starts, seed, iterations=80):
    """The largest utilisation (as `validate` measures it, through fk(q + dq)) that a local
    maximisation over q in `box` (N, 2) and dq in [-t, t] together finds from `starts`
    random starts (dq at random sign vertices): projected gradient ascent on central
    differences of that utilisation, every start at once, written here with nothing of
    the prover's."""
    from toldesign.analysis.validate import nonlinear_utilisation

    rng = np.random.default_rng(seed)
    N = robot.dof
    lower = np.concatenate([box[:, 0], -t])
    upper = np.concatenate([box[:, 1], t])
    width = upper - lower

    def values(Z):
        return nonlinear_utilisation(robot, Z[:, :N], Z[:, None, N:], [envelope])[0][:, 0]

    Z = np.concatenate([lower[:N] + width[:N] * rng.random((starts, N)),
                        t * rng.choice([-1.0, 1.0], (starts, N))], axis=1)
    value = values(Z)
    step = np.full(starts, 0.05)
    eye = np.eye(2 * N) * (1e-6 * width + 1e-300)
    for _ in range(iterations):
        ahead = np.clip(Z[:, None, :] + eye, lower, upper).reshape(-1, 2 * N)
        behind = np.clip(Z[:, None, :] - eye, lower, upper).reshape(-1, 2 * N)
        span = np.maximum((ahead - behind).reshape(starts, 2 * N, 2 * N)
                          .diagonal(axis1=1, axis2=2), 1e-300)
        gradient = (values(ahead) - values(behind)).reshape(starts, 2 * N) / span
        direction = width * gradient
        largest = np.maximum(np.abs(direction).max(axis=1, keepdims=True), 1e-300)
        trial = np.clip(Z + step[:, None] * width * direction / largest, lower, upper)
        trial_value = values(trial)
        better = trial_value > value
        Z[better], value[better] = trial[better], trial_value[better]
        step = np.where(better, step * 2, step / 4)
    return float(value.max())


def urdf_of(robot, name="twin"):
    """A URDF of `robot`'s chain, written out independently of `kinematics.urdf`: the fixed
    transforms between two joints multiplied into one origin (xyz, then roll-pitch-yaw from
    R = Rz(y) Ry(p) Rx(r)); a joint's offset (rz(q + theta)) put in the origin before it.
    Links base, l1 .. ln, tip; joints named as the robot's."""
    import math

    def rotation(axis, angle):
        x, y, z = axis
        K = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
        return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K

    def origin(T):
        R, p = T[:3, :3], [float(v) for v in T[:3, 3]]
        pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
        if abs(R[2, 0]) < 1 - 1e-12:
            roll, yaw = math.atan2(R[2, 1], R[2, 2]), math.atan2(R[1, 0], R[0, 0])
        else:  # pitch +-90 deg: roll and yaw turn about one axis; roll = 0
            roll, yaw = 0.0, math.atan2(-R[0, 1], R[1, 1])
        return (f'<origin xyz="{p[0]!r} {p[1]!r} {p[2]!r}" '
                f'rpy="{float(roll)!r} {float(pitch)!r} {float(yaw)!r}"/>')

    T, parent, body, k = np.eye(4), "base", [], 0
    for e in robot.chain:
        step = np.eye(4)
        if e.kind == "t":
            step[:3, 3] = np.array(e.axis) * e.offset
        else:
            step[:3, :3] = rotation(e.axis, e.offset)
        T = T @ step
        if e.joint is None:
            continue
        joint = robot.joints[e.joint]
        kind = "prismatic" if e.kind == "t" else "revolute"
        axis = " ".join(repr(float(c)) for c in e.axis)
        body.append(f'<link name="l{k}"/><joint name="{joint.name}" type="{kind}">'
                    f'<parent link="{parent}"/><child link="l{k}"/>{origin(T)}'
                    f'<axis xyz="{axis}"/><limit lower="{float(joint.lower)!r}" '
                    f'upper="{float(joint.upper)!r}" effort="1" velocity="1"/></joint>')
        T, parent, k = np.eye(4), f"l{k}", k + 1
    body.append(f'<link name="tip"/><joint name="flange" type="fixed"><parent '
                f'link="{parent}"/><child link="tip"/>{origin(T)}</joint>')
    return f'<robot name="{name}"><link name="base"/>{"".join(body)}</robot>'


# --- the UR5e's analytic inverse (tests/test_ik.py, test_task_certify.py) ------------------

# Universal Robots' UR5e DH table ("DH Parameters for calculations of kinematics and
# dynamics", universal-robots.com), standard DH; alpha = (90, 0, 0, 90, -90, 0) deg, and the
# 100 mm tool of problems/ur5e.toml, 20 mm off the flange axis
UR5E = {"d1": 0.1625, "a2": -0.425, "a3": -0.3922, "d4": 0.1333, "d5": 0.0997, "d6": 0.0996}
UR5E_TOOL = np.array([[1.0, 0, 0, 0.02], [0, 1.0, 0, 0], [0, 0, 1.0, 0.1], [0, 0, 0, 1.0]])


def dh_link(theta, d, a, alpha):
    """(..., 4, 4) standard DH link transforms rz(theta) tz(d) tx(a) rx(alpha)."""
    theta = np.asarray(theta, dtype=float)
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    A = np.zeros(theta.shape + (4, 4))
    A[..., 0, :] = np.stack([ct, -st * ca, st * sa, a * ct], axis=-1)
    A[..., 1, :] = np.stack([st, ct * ca, -ct * sa, a * st], axis=-1)
    A[..., 2, 1], A[..., 2, 2], A[..., 2, 3], A[..., 3, 3] = sa, ca, d, 1.0
    return A


def ur5e_fk(Q):
    """(M, 4, 4) tool poses of the UR5e from its DH table (the test's own, not toldesign's)."""
    p = UR5E
    rows = [(p["d1"], 0.0, np.pi / 2), (0.0, p["a2"], 0.0), (0.0, p["a3"], 0.0),
            (p["d4"], 0.0, np.pi / 2), (p["d5"], 0.0, -np.pi / 2), (p["d6"], 0.0, 0.0)]
    T = np.broadcast_to(np.eye(4), (len(Q), 4, 4))
    for j, (d, a, alpha) in enumerate(rows):
        T = T @ dh_link(Q[:, j], d, a, alpha)
    return T @ UR5E_TOOL


def ur5e_inverse(T):
    """(M, 8, 6) every solution of the UR5e's inverse kinematics of tool poses T (M, 4, 4),
    NaN rows where a branch does not exist; angles in [-pi, pi).

    The closed form of Hawkins ("Analytic inverse kinematics for the Universal Robots UR-5/
    UR-10 arms", 2013), from the DH table: the wrist centre p05 = T06 (0, 0, -d6) gives q1 =
    atan2(p05y, p05x) +- acos(d4 / |p05xy|) + pi/2 (the shoulder offset d4); then q5 = +-acos
    ((p06x s1 - p06y c1 - d4) / d6); q6 from the flange's x and y axes over sin q5; the three
    parallel axes leave a planar 2R arm (a2, a3) to frame 4's origin in frame 1, whose
    elbow is +-acos of the law of cosines, and q4 closes q2 + q3 + q4 to frame 4's angle."""
    p = UR5E
    T06 = T @ np.linalg.inv(UR5E_TOOL)
    out = np.full((len(T), 8, 6), np.nan)
    p05 = (T06 @ np.array([0.0, 0.0, -p["d6"], 1.0]))[:, :3]
    with np.errstate(invalid="ignore", divide="ignore"):
        shoulder = np.arccos(p["d4"] / np.hypot(p05[:, 0], p05[:, 1]))
        k = 0
        for s1 in (1, -1):
            q1 = np.arctan2(p05[:, 1], p05[:, 0]) + s1 * shoulder + np.pi / 2
            c1, n1 = np.cos(q1), np.sin(q1)
            R, p06 = T06[:, :3, :3], T06[:, :3, 3]
            wrist = np.arccos((p06[:, 0] * n1 - p06[:, 1] * c1 - p["d4"]) / p["d6"])
            for s5 in (1, -1):
                q5 = s5 * wrist
                n5 = np.sin(q5)
                q6 = np.arctan2((-R[:, 0, 1] * n1 + R[:, 1, 1] * c1) / n5,
                                (R[:, 0, 0] * n1 - R[:, 1, 0] * c1) / n5)
                T14 = (np.linalg.inv(dh_link(q1, p["d1"], 0.0, np.pi / 2)) @ T06
                       @ np.linalg.inv(dh_link(q5, p["d5"], 0.0, -np.pi / 2)
                                       @ dh_link(q6, p["d6"], 0.0, 0.0)))
                x, y = T14[:, 0, 3], T14[:, 1, 3]
                elbow = np.arccos((x * x + y * y - p["a2"] ** 2 - p["a3"] ** 2)
                                  / (2 * p["a2"] * p["a3"]))
                # frame 4 = Rz(q2 + q3 + q4) Rx(90 deg) in frame 1
                q234 = np.arctan2(T14[:, 1, 0], T14[:, 0, 0])
                for s3 in (1, -1):
                    q3 = s3 * elbow
                    q2 = np.arctan2(y, x) - np.arctan2(p["a3"] * np.sin(q3),
                                                       p["a2"] + p["a3"] * np.cos(q3))
                    out[:, k] = np.stack([q1, q2, q3, q234 - q2 - q3, q5, q6], axis=1)
                    k += 1
    return np.remainder(out + np.pi, 2 * np.pi) - np.pi


def same_branches(A, B, tolerance):
    """Whether the rows of A and B (configurations of one pose) are the same set, each
    joint compared modulo 2 pi to `tolerance`; and the largest difference of the matches."""
    if len(A) != len(B):
        return False, np.inf
    if not len(A):
        return True, 0.0
    d = np.remainder(A[:, None, :] - B[None, :, :] + np.pi, 2 * np.pi) - np.pi
    distance = np.abs(d).max(axis=2)  # (|A|, |B|)
    nearest = distance.min(axis=1)
    paired = len(set(distance.argmin(axis=1).tolist())) == len(A)
    return bool(paired and nearest.max() <= tolerance), float(nearest.max())


# --- the HTTP service, started for real (tests/test_service.py, test_service_fuzz.py) -------

# Each pytest-xdist worker (gw0, gw1, ...) draws from its own block of 1,000 ports below the
# kernel's ephemeral range (32768-60999 on Linux): a port one worker found free cannot be
# handed to the other between the check and the server's bind, nor taken by a client socket.
_PORT_BLOCK = 10_000 + 1000 * (int(os.environ.get("PYTEST_XDIST_WORKER", "gw0")[2:]) % 22)
_port_draws = itertools.count(os.getpid())  # two sessions side by side start apart


def free_port() -> int:
    """A loopback port free now, from this worker's block."""
    for _ in range(1000):
        port = _PORT_BLOCK + next(_port_draws) % 1000
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:  # taken, or in TIME_WAIT
                continue
            return port
    raise RuntimeError(f"no free port in {_PORT_BLOCK}..{_PORT_BLOCK + 999}")


def descendants(pid: int) -> set[int]:
    """Every live process below `pid` (from /proc)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            children.setdefault(int(fields[1]), []).append(int(entry.name))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.add(child)
            todo.append(child)
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def start_server(log: Path, args=(), env: dict = (), store: str | None = None,
                 workers: int = 2, port: int | None = None):
    """`python -m toldesign serve` on a free loopback port (its own SQLite store beside
    `log` unless `store` is given), its stderr in `log`: (process, client) once /healthz
    answers 200 with every worker up."""
    import httpx

    port = port or free_port()
    store = store or f"sqlite:///{log.parent / 'store.sqlite3'}"
    args = [str(a) for a in args]
    sized = [] if "--scheduler" in args else ["--workers", str(workers)]  # a cluster's own
    command = [sys.executable, "-m", "toldesign", "serve", "--port", str(port), *sized,
               "--store", store, *args]
    with open(log, "a") as stderr:
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=stderr,
                                   env={**os.environ, **dict(env)})
    client = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=60)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"the server exited ({process.returncode}): {log.read_text()}")
        try:
            health = client.get("/healthz")
            pool = health.json()["pool"]
            if health.status_code == 200 and pool["alive"] == pool["workers"]:
                return process, client
        except (httpx.TransportError, ValueError, KeyError):
            pass
        time.sleep(0.1)
    process.kill()
    raise RuntimeError(f"the server did not start: {log.read_text()}")


def wait_gone(pids, seconds: float = 10) -> list[int]:
    """The processes of `pids` still alive after up to `seconds`."""
    deadline = time.monotonic() + seconds
    while any(alive(pid) for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return [pid for pid in pids if alive(pid)]


def stop_server(process, client, how=signal.SIGINT) -> None:
    """Stop the server (`how`: SIGINT, SIGTERM or SIGKILL) and check that every process it
    started (its workers, multiprocessing's resource tracker) has ended."""
    started = descendants(process.pid)
    client.close()
    process.send_signal(how)
    try:
        process.wait(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        left = wait_gone(started)
        for pid in left:
            os.kill(pid, signal.SIGKILL)
    assert not left, f"processes left running: {left}"


def poll_job(client, job_id: str, until, seconds: float = 120) -> dict:
    """The job (GET /v1/jobs/ID) once `until(job)` holds; fails after `seconds`."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        job = client.get(f"/v1/jobs/{job_id}").json()
        if until(job):
            return job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id}: {job.get('status')}, {job.get('progress')}")


@contextlib.contextmanager
def running_server(log: Path, limits: dict = (), env: dict = (), args=(), **kwargs):
    """The real server on a free loopback port, 2 workers, its own store, as an httpx client
    and its process; stopped at the end, and every process it started gone, else the test
    fails."""
    flags = [item for flag, value in dict(limits).items() for item in (flag, value)]
    process, client = start_server(log, [*flags, *args], env, **kwargs)
    try:
        yield client, process
    finally:
        stop_server(process, client)


# --- PostgreSQL from Debian's package, started for the tests (tests/conftest.py) ----------

def postgres_binaries() -> Path | None:
    """The folder of initdb and pg_ctl: Debian's (/usr/lib/postgresql/N/bin, not on PATH),
    else PATH's; None if there is none."""
    import shutil

    found = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"),
                   key=lambda p: int(p.parent.parent.name) if p.parent.parent.name.isdigit()
                   else 0)
    if found:
        return found[-1].parent
    on_path = shutil.which("initdb")
    return Path(on_path).parent if on_path else None


@contextlib.contextmanager
def postgres_server():
    """A throw-away PostgreSQL cluster in a temporary folder, listening on a free loopback
    port, trusted, no fsync: its URL without a database (postgresql://postgres@HOST:PORT).
    initdb refuses root, so as root it runs as the package's `postgres` user (runuser)."""
    import pwd
    import shutil
    import tempfile

    binaries = postgres_binaries()
    if binaries is None:
        raise RuntimeError("no PostgreSQL binaries (apt-get install postgresql)")
    as_user: list[str] = []
    folder = Path(tempfile.mkdtemp(prefix="toldesign-pg-"))
    if os.geteuid() == 0:
        try:
            user = pwd.getpwnam("postgres")
        except KeyError:
            raise RuntimeError("running as root, and there is no postgres user to run "
                               "initdb as") from None
        os.chown(folder, user.pw_uid, user.pw_gid)
        as_user = ["runuser", "-u", "postgres", "--"]
    data, port = folder / "data", free_port()

    def run(*command):
        done = subprocess.run([*as_user, *map(str, command)], capture_output=True, text=True,
                              timeout=120)
        if done.returncode != 0:
            raise RuntimeError(f"{command[0]} failed: {done.stderr or done.stdout}")

    try:
        run(binaries / "initdb", "-D", data, "-U", "postgres", "-A", "trust", "--no-sync",
            "-E", "UTF8")
        options = (f"-p {port} -k {folder} -c listen_addresses=127.0.0.1 -c fsync=off "
                   "-c synchronous_commit=off -c full_page_writes=off")
        run(binaries / "pg_ctl", "-D", data, "-o", options, "-l", folder / "log", "-w",
            "-t", "60", "start")
        try:
            yield f"postgresql://postgres@127.0.0.1:{port}"
        finally:
            subprocess.run([*as_user, str(binaries / "pg_ctl"), "-D", str(data), "-m",
                            "immediate", "-w", "stop"], capture_output=True, timeout=60)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def new_database(server: str, name: str) -> str:
    """A fresh database `name` on the PostgreSQL at `server`: its URL."""
    import psycopg

    with psycopg.connect(f"{server}/postgres", autocommit=True) as connection:
        connection.execute(f'DROP DATABASE IF EXISTS "{name}"')
        connection.execute(f'CREATE DATABASE "{name}"')
    return f"{server}/{name}"


# --- a folded planar 2R arm whose every answer has a closed form (report, service) --------
#
# l1 = 0.4 m, l2 = 0.3 m, q2 in [140, 160] deg (folded back), a 1 mm sphere and a 6 mrad
# |rz| triangle, errors read as 1-sigma normal (z_t = 1). The position error of dq is
# dq1 z x p + dq2 z x (l2 u12) (u12 the second link's direction, p the tip): at the sign
# vertex (+, -) its length is t l1 whatever q (p - l2 u12 is the elbow, l1 u1), at (+, +)
# t sqrt(l1^2 + 4 l2^2 + 4 l1 l2 cos q2) <= 0.390 t (q2 >= 140 deg). So with t1 = t2 = t:
# - the worst case is the vertex (+, -), l1 t everywhere: the ray's solve is t = R / l1 =
#   2.5 mrad (only (+, +) counted, it would be R / 0.390 = 2.564 mrad);
# - the shares at (+, -) are e = l1 u1, c2 = -l2 u12: share_q2 = -(l2 / l1) cos q2,
#   share_q1 = 1 + (l2 / l1) cos q2 (abs-sum shares |p| / (|p| + l2) differ by ~4 points);
# - rz = dq1 + dq2 exactly (planar), so the triangle's worst case is 2t / beta and its yield
#   with sigma = t is P = 2 Phi(beta / (sqrt(2) sigma)) - 1 (0.9103 at t = 2.5 mrad);
# - one joint alone: t1 <= R / max |p| (|p|^2 = l1^2 + l2^2 + 2 l1 l2 cos q2, largest at
#   140 deg), t2 <= R / l2.
L1, L2, RADIUS, BETA = 0.4, 0.3, 1e-3, 6e-3
FOLDED_2R = """\
title = "A folded planar 2R arm"
[robot]
name = "folded 2R"
ets = "rz(q1) tx(0.4 m) rz(q2) tx(0.3 m)"
[[robot.joints]]
name = "q1"
type = "revolute"
limits = ["-30 deg", "30 deg"]
[[robot.joints]]
name = "q2"
type = "revolute"
limits = ["140 deg", "160 deg"]
[workspace]
samples = 25
method = "grid"
[allocation.statistical]
z_t = 1
[[envelopes]]
type = "sphere"
radius = "1 mm"
[[envelopes]]
type = "triangle"
axis = "z"
angle = "6 mrad"
"""


def folded_grid() -> np.ndarray:
    """The folded arm's 5 x 5 grid of configurations (q1 outer), (25, 2) rad."""
    q1, q2 = np.radians(np.linspace(-30, 30, 5)), np.radians(np.linspace(140, 160, 5))
    return np.array(list(itertools.product(q1, q2)))


def planar_jacobian(Q: np.ndarray) -> np.ndarray:
    """The 2R arm's geometric Jacobian in the base frame, (M, 6, 2), in closed form
    (Siciliano et al. 2009, eq. 3.40): rows vx, vy, vz, wx, wy, wz."""
    s1, c1 = np.sin(Q[:, 0]), np.cos(Q[:, 0])
    s12, c12 = np.sin(Q.sum(axis=1)), np.cos(Q.sum(axis=1))
    J = np.zeros((len(Q), 6, 2))
    J[:, 0] = np.stack([-L1 * s1 - L2 * s12, -L2 * s12], axis=1)
    J[:, 1] = np.stack([L1 * c1 + L2 * c12, L2 * c12], axis=1)
    J[:, 5] = 1.0
    return J


def planar_tip(Q: np.ndarray) -> np.ndarray:
    """The 2R arm's tip (M, 2) in closed form, for nonlinear errors fk(q + dq) - fk(q)."""
    return np.stack([L1 * np.cos(Q[:, 0]) + L2 * np.cos(Q.sum(axis=1)),
                     L1 * np.sin(Q[:, 0]) + L2 * np.sin(Q.sum(axis=1))], axis=1)


def vertex_worst(Q: np.ndarray, t) -> tuple[np.ndarray, np.ndarray]:
    """The 2R arm's worst-case utilisations (sphere, triangle) of tolerances t at each
    configuration of Q, (M,) each, by brute force over the 4 sign vertices on the
    closed-form Jacobian."""
    J, t = planar_jacobian(Q), np.asarray(t, dtype=float)
    vertices = np.array(list(itertools.product((1.0, -1.0), repeat=2))) * t
    E = J @ vertices.T  # (M, 6, 4)
    return (np.sqrt((E[:, :3] ** 2).sum(axis=1)).max(axis=1) / RADIUS,
            np.abs(E[:, 5]).max(axis=1) / BETA)


def folded_worst(t) -> tuple[float, float]:
    """`vertex_worst`'s largest over the folded arm's grid."""
    sphere, triangle = vertex_worst(folded_grid(), t)
    return float(sphere.max()), float(triangle.max())


def normal_within(c: float, s: float) -> float:
    """P(|X| <= c) for X ~ N(0, s^2), from math.erf."""
    import math

    return math.erf(c / (s * math.sqrt(2)))


def disc_yield(J: np.ndarray, sigma, radius: float) -> float:
    """P(||J dq|| <= radius) for dq ~ N(0, diag(sigma)^2), J (M, 2, N) planar position rows,
    averaged over the M configurations (each drawn alike). With C = J diag(sigma)^2 J^T's
    eigenvalues l1, l2 and e = sqrt(l) rho (cos a, sin a), rho^2 ~ chi2(2) independent of a
    uniform: P = (1 / 2 pi) int (1 - exp(-radius^2 / (2 (l1 cos^2 a + l2 sin^2 a)))) da,
    by the trapezoid rule on a periodic integrand (exact to rounding at 4096 points)."""
    S = J * np.asarray(sigma, dtype=float)
    values = np.linalg.eigvalsh(S @ S.transpose(0, 2, 1))  # (M, 2)
    a = np.linspace(0, 2 * np.pi, 4096, endpoint=False)
    g = values[:, :1] * np.cos(a) ** 2 + values[:, 1:] * np.sin(a) ** 2
    return float((1 - np.exp(-radius**2 / (2 * g))).mean())


# A 40-point study of planar2r's sphere radius, each point `samples` configurations: long
# enough to kill mid-way (tests/test_study.py: its process; tests/test_clusters.py: its
# scheduler, at 20,000 samples a point).
RADIUS_SWEEP = """\
    problem = "planar2r"
    [set]
    "workspace.samples" = {samples}
    [[axes]]
    path = "envelopes[0].radius"
    start = 0.5
    stop = 2.0
    num = 40
    unit = "mm"
    """
