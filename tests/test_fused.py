"""Fused kernels, both cores, and the one-pass rays against what they replace.

References, all independent of the code under test:
- utilisations: the (M, 6, N) Jacobians reduced in numpy (`fused.reference`, itself held
  against brute-force vertex enumeration in test_direct), for every bundled problem and every
  semantics; the kernel's formulas are CasADi SX written anew, so agreement is to rounding
  (rtol 1e-12: a few operations of relative error 1e-16 each, summed in another order);
- both cores: the same batch on one thread, which must be bitwise equal (each configuration
  is computed by the same code, only on another thread);
- in-memory answers: the CasADi VM on one thread with numpy reductions (the path before any
  of this), every bundled problem at 4 x parallel.GRAIN = 16,384 samples (each core's
  thread gets two grains of every batch, as at any larger size), to 1e-9 (the optimisers
  stop at 1e-10);
- one-pass rays: the screening-and-verification pipeline on the same chunks (3e5 streamed
  configurations), to 1e-9; and a second look at every configuration at the answer, through
  the numpy reference: nothing above 1 + 1e-6 (the program's agreement with the closed
  form), and something at 1 (it is the largest scale).
"""

import numpy as np
import pytest
from helpers import BUNDLED

from toldesign import Robot, load_problem, revolute, sphere
from toldesign.analysis import fused
from toldesign.analysis.streaming import each_chunk, verify
from toldesign.errors import InfeasibleError, InputError
from toldesign.kinematics import compiled, parallel
from toldesign.kinematics.ets import AXES, Elementary
from toldesign.model.allocation import build_allocation
from toldesign.model.envelopes import Envelope
from toldesign.model.groups import Groups
from toldesign.model.semantics import Statistical, as_semantics
from toldesign.synthesis.allocator import Ray
from toldesign.synthesis.inverse import _solvers, solve_problem
from toldesign.synthesis.scale import solve_streaming

needs_compiler = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler")
SEMANTICS = ["worst-case", "paper", "abs-bound", "statistical",
             Statistical("uniform", z_e=2.0)]


def tolerance_vectors(dof, count, seed):
    """Random tolerances of mixed magnitudes (1e-6 .. 1e-2), one of them with zeros."""
    rng = np.random.default_rng(seed)
    T = 10.0 ** rng.uniform(-6, -2, size=(count, dof))
    T[0, ::2] = 0.0
    return T


@needs_compiler
@pytest.mark.parametrize("name", BUNDLED)
@pytest.mark.parametrize("semantics", SEMANTICS, ids=str)
@pytest.mark.slow
def test_fused_kernel_agrees_with_the_numpy_reference(problems, name, semantics):
    problem = problems[name]
    semantics = as_semantics(semantics)
    Q = problem.with_samples(3000).configurations
    T = tolerance_vectors(problem.robot.dof, 5, seed=len(name))
    kernel = fused.fused_kernel(problem.robot, problem.envelopes, semantics)
    U, L, G, _ = kernel(Q, T)  # the kernel itself, not a fallback
    R, RL = fused.reference(problem.robot, Q, problem.envelopes, T, semantics)
    J = {frame: problem.robot.jacobian(Q, frame) for frame in ("base", "tool")}
    np.testing.assert_allclose(G, [np.abs(e.scaled_rows(J[e.frame])).max(axis=(1, 2))
                                   for e in problem.envelopes], rtol=1e-15)
    assert U.shape == R.shape == (len(problem.envelopes), len(T), len(Q))
    np.testing.assert_allclose(U, R, rtol=1e-12, atol=0)
    # the limiting row: the same, except where two rows tie to rounding
    differ = L != RL
    if differ.any():
        e, d, m = np.nonzero(differ)
        assert np.allclose(U[e, d, m], R[e, d, m], rtol=1e-12)
        assert differ.mean() < 1e-3
    U_only, none = fused.utilisations(problem.robot, Q, problem.envelopes, T, semantics,
                                      rows=False)
    assert none is None and np.array_equal(U_only, U)
    with pytest.raises(InputError, match="shape"):  # it would read past the arrays
        kernel(Q[:, :-1], T)


@needs_compiler
def test_out_of_range_and_unfusable_cases_fall_back_to_the_reference():
    arm = Robot.from_ets("rz(q1) tx(0.4) rz(q2) tx(0.3)",
                         [revolute("q1", -3, 3), revolute("q2", -3, 3)])
    Q = np.random.default_rng(2).uniform(-3, 3, (500, 2))
    tiny = [sphere(1e-200)]  # squares of its rows underflow: the reference rescales
    T = np.array([[1e-3, 2e-3]])
    U, _ = fused.utilisations(arm, Q, tiny, T, as_semantics("worst-case"))
    R, _ = fused.reference(arm, Q, tiny, T, as_semantics("worst-case"))
    np.testing.assert_array_equal(U, R)
    assert np.all(U > 1e190)  # not the 0 or inf that squaring would give

    z, x = AXES["z"], AXES["x"]  # a chain made directly: from_ets refuses such lengths
    huge = Robot("huge", [revolute("q1", -3, 3), revolute("q2", -3, 3)],  # sums overflow
                 [Elementary("r", z, 0.0, 0), Elementary("t", x, 1.5e308),
                  Elementary("r", z, 0.0, 1), Elementary("t", x, 1.5e308)])
    with pytest.raises(InputError, match="not finite"):  # the reference names it
        fused.utilisations(huge, Q, [sphere(1.0)], T, as_semantics("worst-case"))
    # a NaN row beside a finite one: C's fmax would drop it and report a pass
    dx_dz = Envelope("prism", "tool", (0, 2), (1e300, 1e300), False, "dx, dz")
    J = huge.jacobian(Q, "tool")
    nan_rows = np.flatnonzero(np.isnan(J[:, 0]).any(axis=1) & np.isfinite(J[:, 2]).all(axis=1))
    assert nan_rows.size
    with pytest.raises(InputError, match="not finite"):
        fused.utilisations(huge, Q[nan_rows], [dx_dz], T, as_semantics("worst-case"))

    joints = [revolute(f"q{i}", -3, 3) for i in range(1, 10)]
    chain = " ".join(f"ry(q{i}) tx(0.1)" if i % 2 else f"rz(q{i}) tx(0.1)" for i in range(1, 10))
    long_arm = Robot.from_ets(chain, joints)  # a sphere seen by 9 joints: 256 vertices
    assert fused.fused_kernel(long_arm, [sphere(1e-3)], as_semantics("worst-case")) is None
    Q9 = np.random.default_rng(3).uniform(-3, 3, (50, 9))
    T9 = np.full((1, 9), 1e-4)
    U, _ = fused.utilisations(long_arm, Q9, [sphere(1e-3)], T9, as_semantics("worst-case"))
    np.testing.assert_array_equal(U, fused.reference(long_arm, Q9, [sphere(1e-3)], T9,
                                                     as_semantics("worst-case"))[0])


@needs_compiler
def test_two_workers_compute_what_one_does(problems, monkeypatch):
    problem = problems["puma560-cost"]
    Q = problem.with_samples(60_000).configurations  # > 2 GRAIN: split over two threads
    semantics = as_semantics("worst-case")
    T = tolerance_vectors(problem.robot.dof, 3, seed=1)
    results = {}
    for workers in ("1", "2"):
        monkeypatch.setenv("TOLDESIGN_WORKERS", workers)
        results[workers] = (problem.robot.jacobian(Q, "tool"),
                            fused.utilisations(problem.robot, Q, problem.envelopes, T,
                                               semantics)[0])
    for one, two in zip(results["1"], results["2"], strict=True):
        np.testing.assert_array_equal(one, two)


def test_split_covers_every_configuration_once(monkeypatch):
    for count, threads in ((0, 2), (1, 2), (parallel.GRAIN * 2 + 1, 2), (10**6 + 7, 3)):
        parts = []
        parallel.split(count, lambda a, b, parts=parts: parts.append((a, b)), threads)
        covered = np.zeros(count, dtype=int)
        for a, b in parts:
            covered[a:b] += 1
        assert np.all(covered == 1) and len(parts) <= threads
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv("TOLDESIGN_WORKERS", bad)
        with pytest.raises(InputError, match="TOLDESIGN_WORKERS"):
            parallel.workers()


def test_chunks_drawn_on_the_workers_are_the_documented_ones(problems):
    """Chunk k of a streamed random workspace is default_rng([seed, k]) inside the limits
    (README), whichever thread draws it; every chunk once, in order."""
    problem = problems["benhabib1987"].with_samples(250_001)
    sampler = problem.sampler
    drawn = list(each_chunk(sampler, lambda start, Q: (start, Q.copy())))
    assert [s for s, _ in drawn] == [0, 100_000, 200_000]
    lo, hi = problem.robot.limits[:, 0], problem.robot.limits[:, 1]
    for k, (start, Q) in enumerate(drawn):
        n = min(100_000, 250_001 - start)
        expected = lo + (hi - lo) * np.random.default_rng([sampler.seed, k]).random((n, 6))
        np.testing.assert_array_equal(Q, expected)


def test_a_forked_child_still_splits_batches(problems):
    """The kernel threads do not survive a fork: the child must start its own."""
    import multiprocessing

    robot = problems["planar2r"].robot
    Q = np.random.default_rng(5).uniform(-1, 1, (3 * parallel.GRAIN, 2))
    expected = robot.jacobian(Q, "base")  # the parent's pool is up now
    child = multiprocessing.get_context("fork").Process(
        target=lambda: np.testing.assert_array_equal(robot.jacobian(Q, "base"), expected))
    child.start()
    child.join(60)
    assert child.exitcode == 0


@pytest.mark.parametrize("name", BUNDLED)
@pytest.mark.slow
def test_in_memory_answers_are_unchanged(problems, monkeypatch, name):
    """The compiled kernels on both cores against the VM on one thread, at four grains of
    samples (every batch split over both cores' threads; 1e5 samples took 54 s over the
    bundled problems, this about a fifth of it, on the same paths)."""
    problem = problems[name].with_samples(4 * parallel.GRAIN)
    fast = solve_problem(problem).results
    monkeypatch.setenv("TOLDESIGN_NO_COMPILE", "1")
    monkeypatch.setenv("TOLDESIGN_WORKERS", "1")
    robot = problem.robot
    vm = problem._with(robot=Robot(robot.name, robot.joints, robot.chain))  # on the VM
    assert vm.robot.backend == "vm"
    before = solve_problem(vm).results
    for a, b in zip(fast, before, strict=True):
        np.testing.assert_allclose(a.tolerances, b.tolerances, rtol=1e-9, atol=0)


def streamed(name, **allocation):
    problem = load_problem(name).with_samples(300_000)
    if allocation:
        problem = problem.with_allocation(build_allocation(problem.robot, **allocation))
    return problem


@pytest.mark.parametrize("problem", [
    streamed("benhabib1987-fig10"),
    streamed("benhabib1987-cone-0.2deg"),
    streamed("puma560", groups={"arm": ["q1", "q2", "q3"], "wrist": ["q4", "q5", "q6"]},
             ratios=[3.0, 0.3]),
    # fixed tolerances: the roots are those of ||U s + W|| = 1 with W != 0
    streamed("benhabib1987-fig10", groups={"revolute": ["q4", "q5", "q6"]},
             fixed={"q1": "0.2 mm", "q2": "0.1 mm", "q3": "0.3 mm"}),
    streamed("stanford", semantics="statistical",
             groups={"arm": ["q1", "q2"], "q3": ["q3"], "wrist": ["q4", "q5", "q6"]},
             weights={"arm": 1.0, "q3": 2e2, "wrist": 3.0}),
], ids=["fig10", "cone", "puma-two-groups", "fixed", "stanford-statistical"])
@pytest.mark.slow
def test_one_pass_rays_equal_the_two_pass_pipeline(problem, monkeypatch):
    setup = problem.allocation
    semantics = problem.semantics(None)
    runs = {one: solve_streaming(problem.robot, problem.sampler, problem.envelopes,
                                 setup.groups, semantics, setup.fixed, _solvers(problem),
                                 one_pass=one) for one in (True, False)}
    monkeypatch.setenv("TOLDESIGN_NO_FUSE", "1")  # the second look: the numpy reference
    for (one, _), (two, _) in zip(runs[True], runs[False], strict=True):
        np.testing.assert_allclose(one.tolerances, two.tolerances, rtol=1e-9, atol=0)
        worst, _, _ = verify(problem.robot, problem.sampler, problem.envelopes,
                             one.tolerances, semantics)
        peak = max(w.utilisation for w in worst)
        assert 1 - 1e-9 <= peak <= 1 + 1e-6
        assert one.active.configuration == worst[one.active.envelope].configuration


class Chunks:
    """A streamed workspace of the given chunks, in this order (a stand-in for a Sampler)."""

    counter_based = True
    unit = "configurations"

    def __init__(self, chunks):
        self._chunks, self.chunk = chunks, 1
        self.size = len(chunks)

    def starts(self):
        return range(self.size)

    def weight(self, start):
        return 1

    def chunk_at(self, start):
        return self._chunks[start]

    def chunks(self):
        return list(enumerate(self._chunks))


def test_fixed_tolerances_that_overrun_alone_are_refused_in_one_pass():
    """Paper semantics is not monotone along a ray: at configuration b the fixed q2 alone
    gives |dy| = 1.8 x the limit, yet scales 1 .. 3.5 of q1 cancel it. A pass that met b
    while its scale was in that window would let it through once the scale fell to 0.5
    (configuration c); b must be refused, as the in-memory allocator refuses it."""
    import math

    arm = Robot.from_ets("rz(q1) tx(1) rz(q2) tx(1)",
                         [revolute("q1", -4, 4), revolute("q2", -4, 4)])
    a = [math.acos(0.4), math.pi / 2 - math.acos(0.4)]  # t0 alone 0, root 1.25
    b = [math.pi, math.acos(0.6) - math.pi]  # t0 alone 1.8; feasible for s in [1, 3.5]
    c = [0.0, math.pi / 2]  # t0 alone 0, root 0.5
    dy = [Envelope("prism", "base", (1,), (0.5,), False, "dy")]
    fixed = np.array([0.0, 1.5])
    for one in (True, False):
        with pytest.raises(InfeasibleError, match="alone overrun envelope 0") as caught:
            solve_streaming(arm, Chunks([np.array([a]), np.array([b]), np.array([c])]), dy,
                            Groups(("q1",), ((0,),)), as_semantics("paper"), fixed,
                            [Ray(np.array([1.0]))], one_pass=one)
        if one:
            assert "at sample 1" in str(caught.value)  # its index in the whole workspace
