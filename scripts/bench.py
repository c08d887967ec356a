"""Benchmarks, run by hand (not by pytest): `python3 scripts/bench.py [--quick] [SECTION ...]`.

Prints the machine, then each section as a table. A section is a function that returns
(title, headers, rows, notes); add one to SECTIONS to have it run. Timings are medians over
repeats, with the variants of a section interleaved in each repeat so that a noisy machine
slows them alike; every timed call allocates its result as the API does.
"""

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

import toldesign
from toldesign.app.report import table
from toldesign.kinematics import compiled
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
        f"python: {platform.python_version()}  casadi: {ca.__version__}  numpy: {np.__version__}",
        f"C compiler: {banner}  flags: {' '.join(compiled.FLAGS)}",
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


def threaded_map(robot: Robot, name: str, threads: int):
    """The compiled kernel under map(chunk, "thread", threads): one way to use every core."""
    kernel = robot._kernels[0][name]
    rows, cols = robot._functions[name].size_out(0)
    chunk = 10_000
    entries = {}

    def evaluate(Q):
        out = np.empty((len(Q), rows, cols))
        for start in range(0, len(Q), chunk):
            stop = min(start + chunk, len(Q))
            if stop - start not in entries:
                mapped = kernel.map(stop - start, "thread", threads)
                entries[stop - start] = (mapped, *mapped.buffer())
            _, buffer, trigger = entries[stop - start]
            buffer.set_arg(0, memoryview(Q[start:stop]))
            buffer.set_res(0, memoryview(out[start:stop]))
            trigger()
        return out

    return evaluate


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


def bench_jacobians(args):
    robot = toldesign.load_problem(PROBLEM).robot
    vm, fast = robot_with(robot, compile=False), robot_with(robot, compile=True)
    name = "jacobian_tool"
    variants = {
        "(a) map + numpy conversion (before)": plain_map(robot, name),
        "(b) VM + buffers": lambda Q: vm.jacobian(Q, "tool"),
    }
    if fast.backend == "compiled":
        variants["(c) compiled + buffers (Robot.jacobian)"] = lambda Q: fast.jacobian(Q, "tool")
        threads = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 2
        variants[f"(d) compiled + buffers, map thread x{threads}"] = threaded_map(
            fast, name, threads)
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
    notes = [f"{PROBLEM.name}: 6-DOF tool-frame Jacobian, output M x 6 x 6, "
             f"median of {args.repeats} repeats after a warm-up; 'vs (a)' at the largest M."]
    if fast.backend != "compiled":
        notes.append("no C compiler (or TOLDESIGN_NO_COMPILE): compiled rows left out")
    return "Jacobian throughput", headers, rows, notes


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
    every row, the working set, and the closed form, side by side."""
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
        every = (f"{_median_seconds(lambda a=allocator: a.ray(k, working_set=False), 1):.3f}"
                 if M <= 50_000 else "-")
        working = _median_seconds(lambda a=allocator: a.ray(k), args.repeats)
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
from toldesign.synthesis.scale import solve_streaming
from toldesign.kinematics.workspace import Sampler
problem = toldesign.load_problem(sys.argv[1])
groups = Groups(("prismatic", "revolute"), ((0, 1, 2), (3, 4, 5)))
start = time.perf_counter()
sampler = Sampler(problem.robot.limits, int(sys.argv[2]), "random", 1)
[(result, report)] = solve_streaming(problem.robot, sampler, problem.envelopes, groups,
                                     "worst-case", np.zeros(6),
                                     [lambda a: a.ray(np.array([0.1, 1.0]))])
seconds = time.perf_counter() - start
# VmHWM: this process image's peak; ru_maxrss would carry the parent's over fork and exec
peak = next(int(line.split()[1]) for line in open("/proc/self/status")
            if line.startswith("VmHWM"))
print(seconds, peak, report.candidates, report.rounds, result.utilisation)
"""


def bench_pipeline(args):
    """End to end in a fresh process per run (sampling, Jacobians, screening, solve,
    verification), with the process's peak memory."""
    import subprocess

    sizes = (100_000, 1_000_000) if args.quick else (100_000, 1_000_000, 10_000_000)
    rows = []
    for M in sizes:
        runs = []
        for _ in range(args.repeats if M < 10_000_000 else max(1, args.repeats // 2)):
            out = subprocess.run([sys.executable, "-c", PIPELINE, str(FIG10), str(M)],
                                 capture_output=True, text=True, check=True).stdout.split()
            runs.append([float(x) for x in out])
        runs = np.array(runs)
        rows.append([f"{M:.0e}", f"{np.median(runs[:, 0]):.2f}",
                     f"{np.max(runs[:, 1]) / 1024:.0f}", f"{runs[0, 2]:.0f}",
                     f"{runs[0, 3]:.0f}", f"{runs[0, 4]:.9f}"])
    headers = ["M", "seconds (median)", "peak memory (MB)", "candidates",
               "verification passes", "utilisation, all M"]
    notes = ["benhabib1987-fig10, one ray k1/k2 = 0.1, worst case; timed inside the process "
             "from sampling to the verified answer (imports and problem loading excluded); "
             "chunks of 1e5 configurations, two threads."]
    return "End to end, streamed", headers, rows, notes


def bench_wall(args):
    """What a user waits for: `toldesign solve` of every ratio of a problem, a fresh process
    from start to the printed answer, with its peak memory (GNU time's maximum resident)."""
    import resource
    import subprocess

    sizes = (1_000_000,) if args.quick else (1_000_000, 10_000_000)
    rows = []
    for M in sizes:
        walls, peaks = [], []
        for _ in range(max(1, args.repeats // 2)):
            before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
            start = time.perf_counter()
            subprocess.run([sys.executable, "-m", "toldesign", "solve", "benhabib1987-fig10",
                            "--samples", str(M)], capture_output=True, check=True)
            walls.append(time.perf_counter() - start)
            peaks.append(max(before, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss))
        rows.append([f"{M:.0e}", f"{np.median(walls):.2f}", f"{max(peaks) / 1024:.0f}"])
    headers = ["M", "wall seconds (median)", "peak memory (MB)"]
    notes = ["toldesign solve benhabib1987-fig10 --samples M: its 6 ratios, exact on every "
             "configuration; process start, imports and printing included. Peak memory: the "
             "largest child so far (ru_maxrss)."]
    return "Wall time of a six-ratio streamed solve", headers, rows, notes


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


SECTIONS = {"jacobians": bench_jacobians, "compile": bench_compile, "solve": bench_solve,
            "wall": bench_wall,
            "pipeline": bench_pipeline, "certify": bench_certify}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sections", nargs="*", metavar="SECTION",
                        help=f"any of {', '.join(SECTIONS)} (default: all)")
    parser.add_argument("--quick", action="store_true", help="smaller sizes")
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats (default 5)")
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
