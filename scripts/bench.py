"""Benchmarks, run by hand (not by pytest): `python3 scripts/bench.py [--quick] [SECTION ...]`.

Prints the machine, then each section as a table. A section is a function that returns
(title, headers, rows, notes); add one to SECTIONS to have it run. Timings are medians over
repeats, with the variants of a section interleaved in each repeat so that a noisy machine
slows them alike; every timed call allocates its result as the API does.
"""

import argparse
import functools
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np
from bench_ik import bench_ik  # scripts/bench_ik.py

import toldesign
from toldesign.app.report import table
from toldesign.kinematics import compiled, parallel
from toldesign.kinematics.robot import Robot

ROOT = Path(__file__).resolve().parent.parent
PROBLEM = ROOT / "problems" / "benhabib1987.toml"
FIG10 = ROOT / "problems" / "benhabib1987-fig10.toml"
OLD_CHUNK = 20_000  # the chunk of the plain map + .full() evaluation


def machine() -> str:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cc = compiled.compiler()
    banner = compiled._version(cc).splitlines()[0] if cc else "none"
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    return "\n".join([
        f"nproc: {os.cpu_count()} (usable: {usable})",
        f"cpu: {cpu}",
        f"python: {platform.python_version()}  casadi: {ca.__version__}  numpy: {np.__version__}"
        f"  workers: {parallel.workers()}",
        f"C compiler: {banner}  flags: {' '.join(compiled.FLAGS)}",
        f"load average at the start: {' '.join(f'{x:.2f}' for x in os.getloadavg())} "
        "(1, 5, 15 min)",
    ])


def robot_with(robot: Robot, compile: bool) -> Robot:
    """A fresh Robot of the same chain on the compiled or the VM backend."""
    saved = os.environ.pop("TOLDESIGN_NO_COMPILE", None)
    if not compile:
        os.environ["TOLDESIGN_NO_COMPILE"] = "1"
    try:
        twin = Robot(robot.name, robot.joints, robot.chain)
        twin.backend  # noqa: B018 (decides and loads the kernels now)
    finally:
        os.environ.pop("TOLDESIGN_NO_COMPILE", None)
        if saved is not None:
            os.environ["TOLDESIGN_NO_COMPILE"] = saved
    return twin


def plain_map(robot: Robot, name: str):
    """The evaluation before buffers: Function.map per chunk, DM results through .full()."""
    f = robot._functions[name]
    rows, cols = f.size_out(0)
    maps = {}

    def evaluate(Q):
        out = np.empty((len(Q), rows, cols))
        for start in range(0, len(Q), OLD_CHUNK):
            block = Q[start:start + OLD_CHUNK]
            mapped = maps.get(len(block)) or maps.setdefault(len(block), f.map(len(block)))
            values = mapped(block.T).full()
            out[start:start + len(block)] = (
                values.reshape(rows, len(block), cols).transpose(1, 0, 2))
        return out

    return evaluate


def external_map(robot: Robot, name: str):
    """The compiled kernel as it was called before the batch loops: `casadi.external` of the
    same library, `Function.map` per chunk through `Function.buffer`, one thread."""
    f = robot._functions[name]
    q = ca.SX.sym("q", robot.dof)
    transposed = ca.Function(name, [q], [ca.densify(f(q).T)])
    library = compiled.load([transposed])
    if library is None:
        return None
    kernel = ca.external(name, library.handle._name)
    rows, cols = f.size_out(0)
    entries = {}

    def evaluate(Q):
        out = np.empty((len(Q), rows, cols))
        for start in range(0, len(Q), 10_000):
            stop = min(start + 10_000, len(Q))
            if stop - start not in entries:
                mapped = kernel.map(stop - start)
                entries[stop - start] = (mapped, *mapped.buffer())
            _, buffer, trigger = entries[stop - start]
            buffer.set_arg(0, memoryview(Q[start:stop]))
            buffer.set_res(0, memoryview(out[start:stop]))
            trigger()
        return out

    return evaluate


def with_workers(count: int, call):
    """`call` with TOLDESIGN_WORKERS = count for its duration."""
    def run(*args):
        saved = os.environ.get("TOLDESIGN_WORKERS")
        os.environ["TOLDESIGN_WORKERS"] = str(count)
        try:
            return call(*args)
        finally:
            if saved is None:
                os.environ.pop("TOLDESIGN_WORKERS")
            else:
                os.environ["TOLDESIGN_WORKERS"] = saved
    return run


def timed(variants: dict, Q: np.ndarray, repeats: int) -> dict[str, float]:
    """Median configurations/s of each variant on Q, the variants interleaved per repeat."""
    for evaluate in variants.values():
        evaluate(Q)  # warm-up: maps, buffers and first-touch pages
    seconds = {label: [] for label in variants}
    for _ in range(repeats):
        for label, evaluate in variants.items():
            start = time.perf_counter()
            evaluate(Q)
            seconds[label].append(time.perf_counter() - start)
    return {label: len(Q) / statistics.median(s) for label, s in seconds.items()}


def bench_kernels(args):
    """Configurations per second through each way of evaluating what a pass needs."""
    from toldesign.analysis import fused

    problem = toldesign.load_problem(FIG10)
    robot = problem.robot
    vm, fast = robot_with(robot, compile=False), robot_with(robot, compile=True)
    variants = {
        "(a) map + numpy conversion (first)": plain_map(robot, "jacobian_tool"),
        "(b) VM + buffers": lambda Q: vm.jacobian(Q, "tool"),
    }
    before = external_map(fast, "jacobian_tool") if fast.backend == "compiled" else None
    if before is not None:
        semantics = problem.semantics(None)
        T1, T6 = np.full((1, 6), 1e-4), np.full((6, 6), 1e-4) * np.arange(1, 7)[:, None]
        variants |= {
            "(c) compiled, CasADi map + buffers (before)": before,
            "(d) compiled batch loop, 1 worker": with_workers(1, lambda Q: fast.jacobian(Q,
                                                                                  "tool")),
            "(e) compiled batch loop, 2 workers": with_workers(2, lambda Q: fast.jacobian(
                Q, "tool")),
            "(f) numpy reference pass, 6 vectors": lambda Q: fused.reference(
                fast, Q, problem.envelopes, T6, semantics),
            "(g) fused pass, 1 vector, 2 workers": with_workers(2, lambda Q: fused.utilisations(
                fast, Q, problem.envelopes, T1, semantics, rows=False, scratch=True)),
            "(h) fused pass, 6 vectors, 1 worker": with_workers(1, lambda Q: fused.utilisations(
                fast, Q, problem.envelopes, T6, semantics, rows=False, scratch=True)),
            "(i) fused pass, 6 vectors, 2 workers": with_workers(2, lambda Q: fused.utilisations(
                fast, Q, problem.envelopes, T6, semantics, rows=False, scratch=True)),
        }
    sampler = problem.with_samples(10_000_000).sampler
    variants["(j) sampling, counter-based chunks, 1 thread"] = lambda Q: [
        sampler.chunk_at(start) for start in range(0, len(Q), sampler.chunk)]
    sizes = (10_000, 100_000) if args.quick else (100_000, 1_000_000)
    rng = np.random.default_rng(1987)
    lo, hi = robot.limits[:, 0], robot.limits[:, 1]
    rates = {}
    for M in sizes:
        Q = lo + (hi - lo) * rng.random((M, robot.dof))
        rates[M] = timed(variants, Q, args.repeats)
    headers = ["variant", *(f"M = {M:.0e} (conf/s)" for M in sizes), "vs (a)"]
    rows = [[label, *(f"{rates[M][label]:.3g}" for M in sizes),
             f"{rates[sizes[-1]][label] / rates[sizes[-1]][next(iter(variants))]:.1f}x"]
            for label in variants]
    notes = [f"{FIG10.name}: 6 joints; (a)-(e) the tool-frame Jacobian, M x 6 x 6 out; "
             "(f)-(i) each envelope's utilisation (pseudocube, pseudocone; worst case) of 1 or "
             "6 tolerance vectors, the fused ones into reused buffers as a pass does; (j) "
             f"drawing the configurations. Medians of {args.repeats} repeats after a warm-up, "
             "the variants interleaved; 'vs (a)' at the largest M."]
    if before is None:
        notes.append("no C compiler (or TOLDESIGN_NO_COMPILE): compiled rows left out")
    return "Kernel throughput", headers, rows, notes


def bench_peers(args):
    """The Jacobian of the same robot through the Robotics Toolbox for Python and Pinocchio
    (both in a Python loop over configurations: their batch form), against ours."""
    robot = toldesign.load_problem(PROBLEM).robot
    try:
        import pinocchio as pin
        import roboticstoolbox as rtb
    except ImportError:
        return ("Peers", ["peer"], [["not installed: pip install -e '.[bench]'"]], [])
    ets = (rtb.ET.tx() * rtb.ET.ty() * rtb.ET.tz() * rtb.ET.Rz() * rtb.ET.Rx() * rtb.ET.Rz()
           * rtb.ET.tz(0.1))
    model, parent = pin.Model(), 0
    for joint, name in ((pin.JointModelPX(), "q1"), (pin.JointModelPY(), "q2"),
                        (pin.JointModelPZ(), "q3"), (pin.JointModelRZ(), "q4"),
                        (pin.JointModelRX(), "q5"), (pin.JointModelRZ(), "q6")):
        parent = model.addJoint(parent, joint, pin.SE3.Identity(), name)
    tool = model.addFrame(pin.Frame("tool", parent, 0, pin.SE3(np.eye(3), np.array([0, 0, 0.1])),
                                    pin.FrameType.OP_FRAME))
    data = model.createData()
    rng = np.random.default_rng(7)
    lo, hi = robot.limits[:, 0], robot.limits[:, 1]
    small = lo + (hi - lo) * rng.random((2_000 if args.quick else 20_000, robot.dof))
    large = lo + (hi - lo) * rng.random((100_000 if args.quick else 1_000_000, robot.dof))
    peers = {
        "Robotics Toolbox ets.jacob0 (base)": lambda Q: [ets.jacob0(q) for q in Q],
        "Pinocchio computeFrameJacobian (tool)": lambda Q: [
            pin.computeFrameJacobian(model, data, q, tool, pin.LOCAL) for q in Q],
        "Pinocchio computeJointJacobian (last joint)": lambda Q: [
            pin.computeJointJacobian(model, data, q, parent) for q in Q],
    }
    ours = {"toldesign Robot.jacobian (tool), 1 worker": with_workers(
                1, lambda Q: robot.jacobian(Q, "tool")),
            "toldesign Robot.jacobian (tool), 2 workers": with_workers(
                2, lambda Q: robot.jacobian(Q, "tool"))}
    q = small[0]
    agree = max(np.abs(ets.jacob0(q) - robot.jacobian(q, "base")).max(),
                np.abs(pin.computeFrameJacobian(model, data, q, tool, pin.LOCAL)
                       - robot.jacobian(q, "tool")).max())
    rates = timed(peers, small, args.repeats) | timed(ours, large, args.repeats)
    pinocchio = rates["Pinocchio computeJointJacobian (last joint)"]
    rows = [[label, f"{len(small) if label in peers else len(large):.0e}", f"{rate:.3g}",
             f"{rate / pinocchio:.1f}x"] for label, rate in rates.items()]
    notes = [f"{PROBLEM.name} (PPP + ZXZ wrist, tool 0.1 m along z), the same chain built in "
             f"each library; largest difference of their Jacobians from ours: {agree:.1e}. "
             f"Peers in a Python loop over {len(small):.0e} configurations (they have no batch "
             f"call), ours over {len(large):.0e}; medians of {args.repeats}, interleaved. "
             f"roboticstoolbox-python {_version('roboticstoolbox-python')}, "
             f"pin {_version('pin')}."]
    return "Peers: the Jacobian", ["variant", "M", "conf/s", "vs Pinocchio joint"], rows, notes


def _version(distribution: str) -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version(distribution)
    except PackageNotFoundError:
        return "?"


def bench_compile(args):
    """Time to ready the kernels of each robot: cold (empty cache), cached, VM only."""
    problems = ["benhabib1987", "puma560"]
    rows = []
    for name in problems:
        robot = toldesign.load_problem(ROOT / "problems" / f"{name}.toml").robot
        cold, warm, vm = [], [], []
        for _ in range(args.repeats):
            with tempfile.TemporaryDirectory() as cache:
                saved = os.environ.get("XDG_CACHE_HOME")
                os.environ["XDG_CACHE_HOME"] = cache
                try:
                    for times in (cold, warm):
                        start = time.perf_counter()
                        robot_with(robot, compile=True)
                        times.append(time.perf_counter() - start)
                finally:
                    if saved is None:
                        os.environ.pop("XDG_CACHE_HOME")
                    else:
                        os.environ["XDG_CACHE_HOME"] = saved
            start = time.perf_counter()
            robot_with(robot, compile=False)
            vm.append(time.perf_counter() - start)
        rows.append([name, *(f"{statistics.median(t) * 1e3:.0f}" for t in (cold, warm, vm))])
    headers = ["robot", "first run (ms)", "cached (ms)", "VM only (ms)"]
    notes = ["first run: C generation, compiling fk and both Jacobians into one library, "
             f"loading; cached: generation, hashing and loading; medians of {args.repeats}."]
    return "Compilation", headers, rows, notes


def _median_seconds(call, repeats: int) -> float:
    call()  # warm-up: compiled kernels, cvxpy's first canonicalisation
    seconds = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        seconds.append(time.perf_counter() - start)
    return statistics.median(seconds)


def bench_solve(args):
    """Solve time of one ray (k1/k2 = 0.1) against M, rows already built: the program with
    every row, the working set (`--cross-check`'s program), and the closed form."""
    from toldesign.kinematics.workspace import sample
    from toldesign.model.groups import Groups
    from toldesign.synthesis.allocator import Allocator

    problem = toldesign.load_problem(FIG10)
    groups = Groups(("prismatic", "revolute"), ((0, 1, 2), (3, 4, 5)))
    k = np.array([0.1, 1.0])
    sizes = (1_000, 10_000) if args.quick else (1_000, 10_000, 50_000, 200_000, 1_000_000)
    rows = []
    for M in sizes:
        Q = sample(problem.robot.limits, M, "random", 1)
        allocator = Allocator(problem.robot, Q, problem.envelopes, groups)
        every = (f"{_median_seconds(lambda a=allocator: a.ray(k, False, cross_check=True), 1):.3f}"
                 if M <= 50_000 else "-")
        working = _median_seconds(lambda a=allocator: a.ray(k, cross_check=True), args.repeats)
        closed = _median_seconds(lambda a=allocator: a.closed_form_ray(k), args.repeats)
        rows.append([f"{M:.0e}", every, f"{working:.3f}", f"{closed:.4f}"])
    headers = ["M", "all rows, cvxpy + Clarabel (s)", "working set (s)", "closed form (s)"]
    notes = ["benhabib1987-fig10: 6 joints, pseudocube (3 rows) and pseudocone (sign vertices "
             "of the 3 revolute joints), worst case; the working-set time includes its check "
             "of all M rows and the closed form it is checked against. All rows: one solve "
             "(minutes beyond 5e4); others: medians of the repeats."]
    return "Solve time against M", headers, rows, notes


PIPELINE = """
import sys, time
import numpy as np
import toldesign
from toldesign.model.groups import Groups
from toldesign.synthesis.allocator import Ray
from toldesign.synthesis.scale import solve_streaming
from toldesign.kinematics.workspace import Sampler
problem = toldesign.load_problem(sys.argv[1])
groups = Groups(("prismatic", "revolute"), ((0, 1, 2), (3, 4, 5)))
start = time.perf_counter()
sampler = Sampler(problem.robot.limits, int(sys.argv[2]), "random", 1)
[(result, report)] = solve_streaming(problem.robot, sampler, problem.envelopes, groups,
                                     problem.semantics(None), np.zeros(6),
                                     [Ray(np.array([0.1, 1.0]), 0.1)],
                                     one_pass=sys.argv[3] == "one")
seconds = time.perf_counter() - start
# VmHWM: this process image's peak; ru_maxrss would carry the parent's over fork and exec
peak = next(int(line.split()[1]) for line in open("/proc/self/status")
            if line.startswith("VmHWM"))
print(seconds, peak, report.candidates, report.rounds + 1,
      result.tolerances[0])
"""


def bench_pipeline(args):
    """One ray end to end in a fresh process per run: one pass against screening and
    verification, side by side."""

    sizes = (100_000, 1_000_000) if args.quick else (100_000, 1_000_000, 10_000_000)
    rows = []
    for M in sizes:
        runs = {"one": [], "two": []}
        for _ in range(args.repeats if M < 10_000_000 else max(1, args.repeats // 2)):
            for how in runs:
                out = subprocess.run([sys.executable, "-c", PIPELINE, str(FIG10), str(M), how],
                                     capture_output=True, text=True, check=True).stdout.split()
                runs[how].append([float(x) for x in out])
        one, two = np.array(runs["one"]), np.array(runs["two"])
        for label, r in (("one pass", one), ("screen + verify", two)):
            rows.append([f"{M:.0e}", label, f"{np.median(r[:, 0]):.2f}",
                         f"{np.max(r[:, 1]) / 1024:.0f}", f"{r[0, 2]:.0f}", f"{r[0, 3]:.0f}",
                         f"{abs(r[0, 4] / two[0, 4] - 1):.1e}"])
    headers = ["M", "method", "seconds (median)", "peak memory (MB)", "candidates",
               "passes", "vs screen + verify"]
    notes = ["benhabib1987-fig10, one ray k1/k2 = 0.1, worst case; timed inside the process "
             "from sampling to the exact answer (imports and problem loading excluded); "
             "chunks of 1e5 configurations; the last column: the relative difference of the "
             "two answers' tolerances."]
    return "One ray end to end, streamed", headers, rows, notes


# the command line, reporting at exit its process image's peak memory (VmHWM: ru_maxrss of a
# child would count the pages it shared with this process before its exec)
PEAK = """
import atexit, sys
def peak():
    kb = next(int(line.split()[1]) for line in open("/proc/self/status")
              if line.startswith("VmHWM"))
    sys.stderr.write(f"\\nVmHWM {kb}\\n")
atexit.register(peak)
from toldesign.app.cli import main
sys.argv = ["toldesign", *sys.argv[1:]]
main()
"""


def _run(arguments: list[str], workers: int | None = None) -> tuple[float, float]:
    """Wall seconds and peak resident MB of one fresh `toldesign ARGUMENTS` process."""
    env = dict(os.environ)
    if workers is not None:
        env["TOLDESIGN_WORKERS"] = str(workers)
    start = time.perf_counter()
    run = subprocess.run([sys.executable, "-c", PEAK, *arguments], env=env, text=True,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    seconds = time.perf_counter() - start
    if run.returncode:
        raise RuntimeError(f"toldesign {' '.join(arguments)} failed: {run.stderr}")
    kb = int(run.stderr.rsplit("VmHWM", 1)[1])
    return seconds, kb / 1024


def bench_wall(args):
    """What a user waits for: `toldesign solve`, a fresh process from start to the printed
    answer, with its own peak memory."""
    cases = [("benhabib1987-fig10", 1_000_000, None), ("benhabib1987-fig10", 10_000_000, None),
             ("benhabib1987-fig10", 10_000_000, 1), ("puma560-cost", 1_000_000, None)]
    if args.quick:
        cases = [c for c in cases if c[1] <= 1_000_000]
    else:
        cases.append(("benhabib1987-fig10", 100_000_000, None))
    rows = []
    for name, M, workers in cases:
        command = ["solve", name, "--samples", str(M)]
        _run(command, workers)  # warm-up: the kernels' libraries in the cache
        repeats = 1 if M >= 100_000_000 else max(1, args.repeats)
        runs = np.array([_run(command, workers) for _ in range(repeats)])
        rows.append([name, f"{M:.0e}", str(workers or parallel.workers()),
                     f"{np.median(runs[:, 0]):.2f}", f"{runs[:, 1].max():.0f}", str(repeats)])
    headers = ["problem", "M", "workers", "wall seconds (median)", "peak memory (MB)", "runs"]
    notes = ["toldesign solve PROBLEM --samples M: benhabib1987-fig10 its 6 ratios, "
             "puma560-cost its min-cost optimum, exact on every configuration; process start, "
             "imports and printing included; the kernels' libraries already cached (a warm-up "
             "run first). Peak memory: the process's own high-water mark (VmHWM)."]
    return "Wall time of a streamed solve", headers, rows, notes


def bench_certify(args):
    """Certified tolerances of the paper's robot against fresh random configurations."""
    from toldesign.kinematics.workspace import sample
    from toldesign.model.groups import Groups
    from toldesign.synthesis.allocator import Allocator
    from toldesign.synthesis.certify import certify

    problem = toldesign.load_problem(PROBLEM)
    groups = Groups(("prismatic", "revolute"), ((0, 1, 2), (3, 4, 5)))
    M = 100_000 if args.quick else 1_000_000
    fresh = sample(problem.robot.limits, M, "random", 424242)
    check = Allocator(problem.robot, fresh, problem.envelopes, groups)
    rows = []
    for k in (100, 1, 0.1, 0.01):
        ray = np.array([k, 1.0])
        start = time.perf_counter()
        run = certify(problem.robot, problem.configurations, problem.envelopes, "worst-case",
                      lambda Q, ray=ray: Allocator(problem.robot, Q, problem.envelopes,
                                                   groups).ray(ray))
        seconds = time.perf_counter() - start
        rows.append([f"{k:g}", f"{check.utilisation(run.sampled.tolerances)[0]:.6f}",
                     f"{max(f.utilisation for f in run.sampled_overrun):.6f}",
                     f"{check.utilisation(run.certified.tolerances)[0]:.9f}",
                     len(run.added), f"{seconds:.2f}"])
    headers = ["k1/k2", f"sampled answer on {M:.0e} fresh", "sampled answer, box search",
               f"certified answer on {M:.0e} fresh", "configurations added", "seconds"]
    notes = ["benhabib1987 (Table I cube), 500 samples, worst case: the largest utilisation "
             "each answer reaches; certified answers must stay <= 1 + 1e-6."]
    return "Certification", headers, rows, notes


def bench_redundant(args):
    """Six joints against seven: a certified min-cost allocation on 2000 samples, its
    nonlinear validation and one exact 2-D domain, for the PUMA (puma560-cost) and the same
    costs, bounds and envelopes on the Panda and the iiwa (7 joints: 64 sign vertices per
    configuration for the cone, 32 for the PUMA)."""
    from toldesign.model.allocation import build_allocation

    rows = []
    cost = {"model": "reciprocal", "a": 150.0, "b": 0.015}
    for name in ("puma560-cost", "panda", "iiwa14"):
        problem = toldesign.load_problem(ROOT / "problems" / f"{name}.toml")
        if name != "puma560-cost":  # the PUMA's cost example on the 7-joint arm
            joints = problem.robot.joint_names
            problem = problem.with_allocation(build_allocation(
                problem.robot, objective="min-cost",
                costs={j: cost for j in joints},
                bounds={j: {"min": "1 arcsec", "max": "1 deg"} for j in joints}))
            problem = problem.with_workspace(toldesign.Workspace.sobol(2000, seed=5))
        problem.solve(certify=True)  # warm-up: kernels compiled, cvxpy's first use
        seconds = {"solve": [], "validate": [], "domain": []}
        for _ in range(max(1, args.repeats // 2)):
            start = time.perf_counter()
            solution = problem.solve(certify=True)
            seconds["solve"].append(time.perf_counter() - start)
            start = time.perf_counter()
            problem.validate(solution.results[0].tolerances)
            seconds["validate"].append(time.perf_counter() - start)
            start = time.perf_counter()
            names = problem.allocation.groups.names
            problem.with_allocation(build_allocation(
                problem.robot, groups={"a": [names[0]], "b": [names[1]]})).domain("a", "b")
            seconds["domain"].append(time.perf_counter() - start)
        certified = solution.certified[0]
        rows.append([name, problem.robot.dof, problem.size,
                     f"{certified.sampled.total_cost:.1f} -> {certified.certified.total_cost:.1f}",
                     *(f"{statistics.median(s):.2f}" for s in seconds.values())])
    headers = ["problem", "joints", "samples", "cost, sampled -> certified",
               "certified min-cost (s)", "validate (s)", "domain (s)"]
    notes = ["The Panda and iiwa use puma560-cost's wrist cost (reciprocal, a = 150, b = "
             "0.015) and its bounds on every joint, over 2000 Sobol samples; the domain is "
             "of the first two joints with the others at zero; medians of the repeats after "
             "a warm-up."]
    return "Six joints against seven", headers, rows, notes


def bench_vertices(args):
    """The exact Euclidean worst case per configuration, max_s ||A diag(s) t||: every sign
    vertex (up to 16 contributors) against the branch and bound, which takes over beyond."""
    from toldesign.model.semantics import _searched, worst_vertex

    methods = {"branch and bound": lambda A: _searched(A, np.ones((1, A.shape[2]))),
               "every vertex": lambda A: worst_vertex(A, np.ones(A.shape[2]))}
    rng = np.random.default_rng(0)
    rows = []
    for n in (13, 16, 20, 32):
        A = rng.normal(size=(256, 3, n)) * 10.0 ** rng.uniform(-1, 0, (256, 1, n))
        for label in methods if n <= 16 else ["branch and bound"]:
            one = _median_seconds(functools.partial(methods[label], A[:1]), args.repeats)
            batch = _median_seconds(functools.partial(methods[label], A), args.repeats)
            rows.append([n, label, f"{one * 1e3:.2f}", f"{batch / len(A) * 1e3:.3f}"])
    headers = ["contributors", "method", "one configuration (ms)",
               "per configuration, 256 at once (ms)"]
    notes = ["Rows A of 3 x n Gaussian columns, each scaled by 10^U(-1, 0); t = 1. The branch "
             "and bound runs numpy over a batch of configurations at once, so its cost per "
             f"configuration falls with the batch; medians of {args.repeats} after a warm-up."]
    return "Exact Euclidean worst case beyond enumeration", headers, rows, notes


def bench_distributed(args):
    """A streamed solve spread over a 2-worker Dask LocalCluster beside the single process,
    in one run, the same answer checked."""
    import distributed

    from toldesign.app.distributed import on_cluster

    M = 1_000_000 if args.quick else 10_000_000
    problem = toldesign.load_problem("benhabib1987-fig10").with_samples(M)
    rows = []
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        with on_cluster(cluster.scheduler_address, "benhabib1987-fig10", M) as spread:
            problem.solve(spread=spread)  # warm-up: each worker builds the problem
            times = {"single process (2 threads)": [], "2-worker LocalCluster": []}
            answers = {}
            for _ in range(max(1, args.repeats)):
                for label, options in (("single process (2 threads)", {}),
                                       ("2-worker LocalCluster", {"spread": spread})):
                    start = time.perf_counter()
                    answers[label] = problem.solve(**options).results
                    times[label].append(time.perf_counter() - start)
    one, two = answers.values()
    gap = max(float(np.max(np.abs(a.tolerances / b.tolerances - 1)))
              for a, b in zip(one, two, strict=True))
    for label, seconds in times.items():
        rows.append([label, f"{M:.0e}", f"{np.median(seconds):.2f}", str(len(seconds))])
    notes = [f"benhabib1987-fig10's 6 ratios, solve in process (kernels cached; the cluster's "
             f"start not counted); largest relative difference of the tolerances: {gap:.1e}. "
             "On one 2-core machine the cluster adds transfers and no cores: the figure is "
             "its overhead; more machines add their cores."]
    return "A streamed solve on a Dask cluster", ["run", "M", "seconds (median)", "runs"], \
        rows, notes


PAPER_K01 = np.array([0.319679e-3] * 3 + [3.19679e-3] * 3) * 0.995  # Table I k = 0.1, x 0.995


def _load_note() -> str:
    return f"load average at start: {os.getloadavg()[0]:.2f} (2 cores)"


def _certified(name: str) -> tuple[np.ndarray, float, float]:
    """A bundled problem's certified optimum (solve --certify): tolerances, cost, seconds."""
    problem = toldesign.load_problem(name)
    start = time.perf_counter()
    solution = problem.solve(certify=True)
    return (solution.results[0].tolerances, solution.results[0].total_cost,
            time.perf_counter() - start)


def _proof_row(label, target, proof, seconds, check=None):
    worst = max(proof.envelopes, key=lambda e: e.upper)
    gaps = max(e.gap for e in proof.envelopes)
    row = [label, target, f"{worst.upper:.6f}", f"{worst.lower:.9f}", f"{gaps:.2e}",
           sum(e.boxes for e in proof.envelopes), f"{seconds:.1f}", proof.status]
    return row + ([f"{check[0]:.1f} ({check[0] / seconds:.1f}x), {check[1]}"]
                  if check else ["-"])


def _checked(proof) -> tuple[float, str]:
    """check-proof's wall time on the proof (Codac on every leaf, iv on none), and verdict."""
    import json

    from toldesign.analysis.check_proof import check_proof

    data = json.loads(json.dumps(proof.file_dict()))
    start = time.perf_counter()
    result = check_proof(data, sample=0)
    return time.perf_counter() - start, "confirmed" if result.passed else "NOT confirmed"


def bench_prove(args):
    """Proved bounds (issue 21): the required targets, the moonshots, check-proof's time, and
    a plain bisection over Codac's centred form as the reference, side by side."""
    from toldesign.synthesis.prove import prove

    rows, notes = [], [_load_note()]
    paper = toldesign.load_problem(PROBLEM)
    times = []
    for _ in range(3):
        start = time.perf_counter()
        proof = prove(paper, paper.robot, paper.envelopes, PAPER_K01, budget=60, gap=1e-4)
        times.append(time.perf_counter() - start)
    rows.append(_proof_row("paper k = 0.1 x 0.995, gap 1e-4", "required: <= 1, <= 5 s",
                           proof, statistics.median(times), _checked(proof)))
    reference = _codac_reference(paper, PAPER_K01, proof.envelopes[0].lower,
                                 20 if args.quick else 60)
    rows.append(["  reference: Codac centred form, plain bisection", "(same bound)",
                 f"{reference[0]:.6f}", f"{proof.envelopes[0].lower:.9f}",
                 f"{reference[0] / proof.envelopes[0].lower - 1:.2e}", reference[1],
                 f"{reference[2]:.1f}", "proved" if reference[0] <= 1 else "open", "-"])
    puma = toldesign.load_problem("puma560-cost")
    t, cost, certify_seconds = _certified("puma560-cost")
    notes.append(f"puma560-cost certified optimum: cost {cost:.6g} (solve --certify, "
                 f"{certify_seconds:.0f} s)")
    for gap, budget, target in ((2e-2, 300, "required: gap 2e-2, <= 300 s"),
                                (1e-2, 120, "moonshot: gap 1e-2, <= 120 s")):
        start = time.perf_counter()
        proof = prove(puma, puma.robot, puma.envelopes, t, budget=budget, gap=gap)
        seconds = time.perf_counter() - start
        rows.append(_proof_row(f"puma560-cost certified, gap {gap:g}", target, proof, seconds,
                               _checked(proof) if gap == 2e-2 else None))
    start = time.perf_counter()
    solution = puma.solve(prove=True, budget=120, gap=1e-2)
    seconds = time.perf_counter() - start
    proved = solution.proved[0]
    rows.append(_proof_row("solve puma560-cost --prove (gap 1e-2)",
                           "required: <= 1, cost within 2 %", proved.proof, seconds))
    sampled, certified = (solution.certified[0].sampled.total_cost,
                          solution.certified[0].certified.total_cost)
    notes.append(f"solve --prove: total cost {sampled:.6g} sampled -> {certified:.6g} "
                 f"certified -> {proved.total_cost:.6g} proved "
                 f"({(proved.total_cost / certified - 1) * 100:+.2f} %), {proved.rounds} "
                 f"rounds, {seconds:.0f} s in all")
    if not args.quick:
        ur5e = toldesign.load_problem("ur5e-tolerances")
        t, cost, _ = _certified("ur5e-tolerances")
        start = time.perf_counter()
        proof = prove(ur5e, ur5e.robot, ur5e.envelopes, t, budget=600, gap=5e-2)
        rows.append(_proof_row("ur5e-tolerances certified, gap 5e-2",
                               "moonshot: <= 600 s", proof, time.perf_counter() - start))
        for name in ("panda", "iiwa14"):
            problem = toldesign.load_problem(name)
            t = problem.solve().results[0].tolerances
            start = time.perf_counter()
            proof = prove(problem, problem.robot, problem.envelopes, t, budget=300, gap=1e-3)
            rows.append(_proof_row(f"{name} sampled ray k = 1", "moonshot: gap in 300 s",
                                   proof, time.perf_counter() - start))
    headers = ["case", "target", "upper", "lower", "gap", "boxes", "seconds", "status",
               "check-proof s (x prove), verdict"]
    notes.append("upper: the largest envelope's proved bound; lower: its best found through "
                 "fk(q + dq); gap: the largest (upper - lower) / lower; check-proof: Codac on "
                 "every leaf, two workers (mpmath's iv sample aside)")
    return "Proved bounds (prove)", headers, rows, notes


def _codac_reference(problem, t, lower: float, budget: float):
    """The paper robot's cube bounded by a plain bisection loop over Codac's centred form of
    the exact error R(q)^T (p(q + dq) - p(q)) in the 9 variables (q4, q5, q6, dq1..dq6): the
    largest bound first, split at the middle of its relatively widest side, its children's
    bounds |e_i| / c from f.eval(CENTERED); the best upper bound it reaches in `budget`
    seconds, boxes, seconds."""
    import heapq

    import codac

    from toldesign.analysis.intervals import nearest

    x = codac.VectorVar(9)
    q4, q5, q6 = x[0], x[1], x[2]
    d = [x[3 + k] for k in range(6)]

    def rotation(a, b, c):
        ca, sa, cb, sb, cc, sc = (codac.cos(a), codac.sin(a), codac.cos(b), codac.sin(b),
                                  codac.cos(c), codac.sin(c))
        return [[ca * cc - sa * cb * sc, -ca * sc - sa * cb * cc, sa * sb],
                [sa * cc + ca * cb * sc, -sa * sc + ca * cb * cc, -ca * sb],
                [sb * sc, sb * cc, cb]]  # Rz(a) Rx(b) Rz(c)

    R = rotation(q4, q5, q6)
    R2 = rotation(q4 + d[3], q5 + d[4], q6 + d[5])
    tool = 0.1
    moved = [d[i] + (R2[i][2] - R[i][2]) * tool for i in range(3)]
    error = [R[0][i] * moved[0] + R[1][i] * moved[1] + R[2][i] * moved[2] for i in range(3)]
    f = codac.AnalyticFunction([x], error)
    limits = [[0.0, np.pi]] * 3 + [[-v, v] for v in t]
    widths = np.array([b - a for a, b in limits])

    def bound(box):
        y = f.eval(codac.EvalMode.CENTERED, codac.IntervalVector(box))
        return max(max(abs(y[i].lb()), abs(y[i].ub())) for i in range(3)) / 1e-3

    start = time.perf_counter()
    with nearest():
        heap = [(-bound(limits), 0, limits)]
        count = 1
        while time.perf_counter() - start < budget:
            value, _, box = heapq.heappop(heap)
            if -value <= lower * (1 + 1e-4):
                heapq.heappush(heap, (value, 0, box))
                break
            k = int(np.argmax([(b - a) / w for (a, b), w in zip(box, widths, strict=True)]))
            middle = 0.5 * (box[k][0] + box[k][1])
            for half in ([box[k][0], middle], [middle, box[k][1]]):
                child = [list(side) for side in box]
                child[k] = half
                count += 1
                heapq.heappush(heap, (-bound(child), count, child))
        return -heap[0][0], count, time.perf_counter() - start


def bench_prove_sound(args):
    """Soundness at scale (issue 21): proved bounds against fresh configurations x every sign
    vertex through fk(q + dq) (10^6 for the bundled problems, 10^5 for 20 random arms; a
    tenth with --quick) and against 100 local searches."""
    sys.path.insert(0, str(ROOT / "tests"))
    from helpers import adversarial_worst, random_robot

    from toldesign.analysis.validate import validate
    from toldesign.synthesis.prove import prove

    rows, notes = [], [_load_note()]
    cases = []
    for name in ("benhabib1987", "puma560-cost", "ur5e-tolerances"):
        problem = toldesign.load_problem(name)
        t = PAPER_K01 if name == "benhabib1987" else problem.solve().results[0].tolerances
        cases.append((name, problem.robot, problem.envelopes, t, 1_000_000))
    for seed in range(20):
        robot, envelopes = random_robot(seed)
        t = np.random.default_rng(seed).uniform(0.2, 1.0, robot.dof) * 4e-4
        cases.append((f"random arm {seed} ({robot.dof} joints)", robot, envelopes, t, 100_000))
    worst_margin = np.inf
    for name, robot, envelopes, t, count in cases:
        count //= 10 if args.quick else 1
        count = max(1000, count * 64 // 2 ** int(np.count_nonzero(t)))  # vertices x configs
        proof = prove(None, robot, envelopes, t, budget=10, gap=1e-2)
        Q = np.random.default_rng(7).uniform(robot.limits[:, 0], robot.limits[:, 1],
                                             (count, robot.dof))
        sampled = validate(robot, Q, envelopes, t)
        for e, found in zip(proof.envelopes, sampled, strict=True):
            searched = adversarial_worst(robot, e.envelope, t, robot.limits, 100, 7)
            margin = e.upper - max(found.nonlinear, searched) + found.rounding
            worst_margin = min(worst_margin, margin)
            rows.append([name, e.envelope.label[:40], f"{count:,}", f"{found.nonlinear:.6f}",
                         f"{searched:.6f}", f"{e.upper:.6f}", "sound" if margin >= 0 else
                         "UNSOUND"])
    notes.append(f"smallest margin (upper - largest found + rounding): {worst_margin:.3e}")
    headers = ["case", "envelope", "configurations", "sampled worst", "searched worst",
               "proved upper", ""]
    return "Proved bounds: soundness (prove-sound)", headers, rows, notes


# a process that keeps one core busy for at most `seconds` (ended sooner by the bench)
BUSY = "import time\nend = time.monotonic() + {seconds}\nwhile time.monotonic() < end:\n    pass\n"
# the command line, and the command line as before threadpoolctl (BLAS pools at their size)
COMMAND_LINE = """
import sys
from toldesign.app.cli import main
sys.argv = ["toldesign", *sys.argv[1:]]
main()
"""
UNLIMITED = """
import contextlib
from toldesign.kinematics import parallel
parallel.one_blas_thread = contextlib.nullcontext
""" + COMMAND_LINE


def load() -> str:
    """The 1-minute load average (uptime's first figure)."""
    return f"{os.getloadavg()[0]:.2f}"


def _wall(code: str, arguments: list[str], busy: bool) -> float:
    """Wall seconds of `python -c code ARGUMENTS`, beside a busy-looping process if `busy`."""
    return _timed(code, arguments, busy)[0]


def _timed(code: str, arguments: list[str], busy: bool = False) -> tuple[float, float]:
    """Wall and CPU seconds (user + system, with the worker processes it reaped) of
    `python -c code ARGUMENTS`, beside a busy-looping process if `busy`."""
    loop = (subprocess.Popen([sys.executable, "-c", BUSY.format(seconds=600)])
            if busy else None)
    try:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", code, *arguments], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    finally:
        if loop is not None:
            loop.kill()
            loop.wait()


def bench_busy(args):
    """`toldesign solve puma560-cost --certify` on a quiet machine and beside one
    busy-looping process, with the BLAS pools on one thread (now) and at their own size
    (before), the four interleaved in every repeat."""
    command = ["solve", "puma560-cost", "--certify"]
    variants = {("now", False): COMMAND_LINE, ("now", True): COMMAND_LINE,
                ("before", False): UNLIMITED, ("before", True): UNLIMITED}
    _wall(COMMAND_LINE, command, False)  # warm-up: the kernels' libraries in the cache
    loads = [load()]
    times = {key: [] for key in variants}
    for _ in range(max(1, args.repeats)):
        for (label, busy), code in variants.items():
            times[label, busy].append(_wall(code, command, busy))
    loads.append(load())
    rows = []
    for label in ("now", "before"):
        quiet, busy = (statistics.median(times[label, b]) for b in (False, True))
        rows.append([label, f"{quiet:.2f}", f"{busy:.2f}", f"{busy / quiet:.2f}"])
    headers = ["BLAS pools", "quiet (s)", "beside a busy core (s)", "busy / quiet"]
    notes = [f"toldesign solve puma560-cost --certify, a fresh process each run; medians of "
             f"{max(1, args.repeats)}; now: one BLAS thread inside certification (threadpoolctl); "
             f"before: OpenBLAS's own pool (a thread per core). Load average before and after: "
             f"{' and '.join(loads)}."]
    return "Certification beside a busy core", headers, rows, notes


STARTUP_BEFORE = "67b2ede"  # main before issue 20's start-up work (--before overrides)
STARTUP = [("toldesign list", ["list"]),
           ("toldesign solve benhabib1987", ["solve", "benhabib1987"]),
           ("toldesign check problems/", ["check", str(ROOT / "problems")])]


def _tree(revision: str, folder: Path) -> Path:
    """The repository's files at `revision`, unpacked into `folder` (its toldesign/ and
    problems/ run from there, with this environment's libraries)."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    return folder


def bench_startup(args):
    """What a user waits for in short commands, a fresh process each: this tree against the
    code before the start-up work (`--before`), interleaved in every repeat."""
    with tempfile.TemporaryDirectory(prefix="toldesign-before-") as tmp:
        before = _tree(args.before, Path(tmp))
        code = {"now": COMMAND_LINE,
                "before": f"import sys\nsys.path.insert(0, {str(before)!r})\n" + COMMAND_LINE}
        for label in code:  # warm-up: libraries cached, files in the page cache
            for _, arguments in STARTUP:
                _wall(code[label], arguments, False)
        loads = [load()]
        times = {(label, name): [] for name, _ in STARTUP for label in code}
        for _ in range(max(1, args.repeats)):
            for name, arguments in STARTUP:
                for label in code:
                    times[label, name].append(_timed(code[label], arguments))
        loads.append(load())
    rows = []
    for name, _ in STARTUP:
        (now, now_cpu), (old, old_cpu) = (
            [statistics.median(t[k] for t in times[label, name]) for k in (0, 1)]
            for label in ("now", "before"))
        rows.append([name, f"{old:.2f}", f"{now:.2f}", f"{old / now:.1f}x", f"{old_cpu:.2f}",
                     f"{now_cpu:.2f}"])
    notes = [f"Wall seconds, medians of {max(1, args.repeats)} fresh processes each, the kernels' "
             f"libraries cached; before: the tree at {args.before}, run with this environment. "
             f"CPU: user + system seconds of the process and the workers it forked. "
             f"Load average before and after: {' and '.join(loads)}."]
    headers = ["command", "before (s)", "now (s)", "faster", "before CPU (s)", "now CPU (s)"]
    return "Start-up", headers, rows, notes


def _tolerances(**values: str) -> list[str]:
    return [item for joint, value in values.items() for item in ("-t", f"{joint}={value}")]


TABLE_I_K1 = _tolerances(**{f"q{i}": "0.57mm" if i <= 3 else "0.57mrad" for i in range(1, 7)})
UR5E_CERTIFIED = _tolerances(q1="0.0210894mrad", q2="0.0210894mrad", q3="0.0210894mrad",
                             q4="0.059089mrad", q5="0.059089mrad", q6="0.059089mrad",
                             a2="0.0153698mm", a3="0.0165722mm", d4="0.0197213mm",
                             d5="0.0154463mm")
PUMA_MAP = _tolerances(**{f"q{i}": "0.3mrad" if i <= 3 else "0.5mrad" for i in range(1, 7)})
# the commands whose times the documentation states, as its pages run them
COMMANDS = [
    ("reproduce benhabib1987", ["reproduce", "benhabib1987"]),
    ("solve benhabib1987", ["solve", "benhabib1987"]),
    ("check problems/", ["check", str(ROOT / "problems")]),
    ("analyze benhabib1987 (Table I k = 1) --contributions",
     ["analyze", "benhabib1987", *TABLE_I_K1, "--contributions"]),
    ("yield benhabib1987 (Table I k = 1), 2e6 draws at most",
     ["yield", "benhabib1987", *TABLE_I_K1, "--max-draws", "2000000",
      "--relative-precision", "0.5"]),
    ("solve benhabib1987-catalogue", ["solve", "benhabib1987-catalogue"]),
    ("solve puma560-cost", ["solve", "puma560-cost"]),
    ("pareto puma560-cost, 4 sizes", ["pareto", "puma560-cost", "--envelope", "0", "--from",
                                      "0.25mm", "--to", "1mm", "--steps", "4"]),
    ("map puma560 q2 x q3, 41 x 41 x 8", ["map", "puma560", *PUMA_MAP, "--x", "q2", "--y", "q3",
                                          "--hold", "q1=0", "--samples-per-cell", "8",
                                          "--out", "map.png"]),
    ("report benhabib1987", ["report", "benhabib1987", "--out", "report.html"]),
    ("solve ur5e-tolerances", ["solve", "ur5e-tolerances"]),
    ("solve ur5e-tolerances --certify", ["solve", "ur5e-tolerances", "--certify"]),
    ("validate ur5e-tolerances (certified, 1024 vertices)",
     ["validate", "ur5e-tolerances", *UR5E_CERTIFIED]),
    ("solve ur5e-drilling --versus-joint-box --certify",
     ["solve", "ur5e-drilling", "--versus-joint-box", "--certify"]),
]


def _command_seconds(arguments: list[str], workers: int, folder: str) -> float:
    """Wall seconds of one fresh `toldesign ARGUMENTS` process with `workers` kernel threads
    (TOLDESIGN_WORKERS), run in `folder` (where --out files land)."""
    env = {**os.environ, "TOLDESIGN_WORKERS": str(workers)}
    start = time.perf_counter()
    run = subprocess.run([sys.executable, "-c", COMMAND_LINE, *arguments], cwd=folder, env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seconds = time.perf_counter() - start
    if run.returncode not in (0, 1):  # 1: a check that fails is still a full run
        raise RuntimeError(f"toldesign {' '.join(arguments)}: exit {run.returncode}: "
                           f"{run.stderr}")
    return seconds


def bench_commands(args):
    """What a user waits for in the commands the documentation shows: each a fresh process,
    on one kernel thread and on every usable core, the variants interleaved in each repeat,
    the kernels' libraries cached (a warm-up run first)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    counts = sorted({1, cores})
    loads = [load()]
    with tempfile.TemporaryDirectory(prefix="toldesign-bench-") as folder:
        for _, arguments in COMMANDS:
            _command_seconds(arguments, cores, folder)
        times = {(name, n): [] for name, _ in COMMANDS for n in counts}
        for _ in range(max(1, args.repeats)):
            for name, arguments in COMMANDS:
                for n in counts:
                    times[name, n].append(_command_seconds(arguments, n, folder))
    loads.append(load())
    rows = []
    for name, _ in COMMANDS:
        medians = [statistics.median(times[name, n]) for n in counts]
        spread = [f"{min(times[name, n]):.2f}-{max(times[name, n]):.2f}" for n in counts]
        rows.append([f"toldesign {name}", *(f"{m:.2f}" for m in medians),
                     *spread, f"{medians[0] / medians[-1]:.2f}x"])
    headers = ["command", *(f"{n} worker{'s' * (n > 1)} (s, median)" for n in counts),
               *(f"{n} range" for n in counts), f"1 -> {cores}"]
    notes = [f"Wall seconds of fresh processes (start, imports and printing included), medians "
             f"of {max(1, args.repeats)}, the variants interleaved; workers: TOLDESIGN_WORKERS, "
             f"the compiled kernels' threads (the BLAS pools stay at one thread in "
             f"certification). Load average before and after: {' and '.join(loads)}."]
    return "Commands as the documentation runs them", headers, rows, notes


def bench_study(args):
    """A 200-point design study (studies/tool-length-200.toml) on a local cluster of one
    and of every usable core's worker, a fresh process and a fresh --out each run (nothing
    reused), cluster start included, figures off; kernels cached (a warm-up run first)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    counts = sorted({1, cores})
    study = str(ROOT / "studies" / "tool-length-200.toml")
    loads = [load()]
    with tempfile.TemporaryDirectory(prefix="toldesign-study-") as folder:
        def once(n: int, run: int) -> float:
            out = str(Path(folder) / f"out-{n}-{run}")
            return _command_seconds(["study", study, "--workers", str(n), "--no-figures",
                                     "--out", out], n, folder)

        once(cores, -1)
        times = {n: [] for n in counts}
        for run in range(max(1, args.repeats)):  # interleaved
            for n in counts:
                times[n].append(once(n, run))
    loads.append(load())
    rows = [[str(n), f"{statistics.median(times[n]):.2f}",
             f"{min(times[n]):.2f}-{max(times[n]):.2f}",
             f"{statistics.median(times[1]) / statistics.median(times[n]):.2f}x"]
            for n in counts]
    notes = [f"toldesign study studies/tool-length-200.toml --workers N --no-figures: 200 "
             f"points of 500 samples; wall seconds of fresh processes, medians of "
             f"{max(1, args.repeats)}. Load average before and after: {' and '.join(loads)}."]
    return "A 200-point design study", ["workers", "seconds (median)", "range", "vs 1"], rows, notes


SECTIONS = {"kernels": bench_kernels, "peers": bench_peers, "compile": bench_compile,
            "solve": bench_solve, "pipeline": bench_pipeline, "wall": bench_wall,
            "certify": bench_certify, "redundant": bench_redundant, "vertices": bench_vertices,
            "distributed": bench_distributed, "busy": bench_busy, "startup": bench_startup,
            "ik": bench_ik, "prove": bench_prove, "prove-sound": bench_prove_sound,
            "commands": bench_commands, "study": bench_study}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sections", nargs="*", metavar="SECTION",
                        help=f"any of {', '.join(SECTIONS)} (default: all)")
    parser.add_argument("--quick", action="store_true", help="smaller sizes")
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats (default 5)")
    parser.add_argument("--before", default=STARTUP_BEFORE, metavar="REV",
                        help=f"startup: the revision to compare with (default {STARTUP_BEFORE})")
    args = parser.parse_args(argv)
    unknown = [key for key in args.sections if key not in SECTIONS]
    if unknown:
        parser.error(f"unknown section {', '.join(unknown)}; choose from {', '.join(SECTIONS)}")
    print(machine())
    for key in args.sections or SECTIONS:
        title, headers, rows, notes = SECTIONS[key](args)
        print(f"\n{title}\n\n{table(headers, rows)}")
        for note in notes:
            print(note)
        sys.stdout.flush()


if __name__ == "__main__":
    main()
