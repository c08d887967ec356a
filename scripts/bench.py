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
from toldesign import compiled
from toldesign.report import table
from toldesign.robot import Robot

ROOT = Path(__file__).resolve().parent.parent
PROBLEM = ROOT / "problems" / "benhabib1987.toml"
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


SECTIONS = {"jacobians": bench_jacobians, "compile": bench_compile}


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
