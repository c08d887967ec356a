"""Compiled kinematics against the CasADi VM and the plain mapped call they replace.

Reference: `Function.map(M)` of the symbolic functions, converted with `.full()` (the way
`Robot` evaluated before it wrote into buffers). The compiled C and the VM run the same
operations in the same order and the C is built without fused multiply-adds, so agreement is
to rounding at most (1e-12 absolute on entries of size ~1); chunk boundaries and the layout of
the buffers are exercised with a small chunk size, a ragged last chunk and several input
layouts.
"""

import warnings

import numpy as np
import pytest
from helpers import BUNDLED, random_configurations

import toldesign.kinematics.robot as robot_module
from toldesign.kinematics import compiled
from toldesign.kinematics.robot import Robot

HAVE_COMPILER = compiled.compiler() is not None
needs_compiler = pytest.mark.skipif(not HAVE_COMPILER, reason="no C compiler")
NAMES = ("fk", "jacobian_base", "jacobian_tool")


def rebuilt(robot, monkeypatch, compile):
    """A fresh Robot of the same chain, its backend chosen now under TOLDESIGN_NO_COMPILE."""
    if compile:
        monkeypatch.delenv("TOLDESIGN_NO_COMPILE", raising=False)
    else:
        monkeypatch.setenv("TOLDESIGN_NO_COMPILE", "1")
    twin = Robot(robot.name, robot.joints, robot.chain)
    twin.backend  # noqa: B018 (decides and loads the kernels)
    return twin


def plain_map(robot, name, Q):
    f = robot._functions[name]
    rows, cols = f.size_out(0)
    values = f.map(len(Q))(Q.T).full()  # (rows, M*cols), column blocks per configuration
    return values.reshape(rows, len(Q), cols).transpose(1, 0, 2)


def evaluate(robot, name, Q):
    return robot.fk(Q) if name == "fk" else robot.jacobian(Q, name.removeprefix("jacobian_"))


@pytest.mark.parametrize("name", BUNDLED)
def test_compiled_vm_and_plain_map_agree_across_chunks(problems, monkeypatch, name):
    robot = problems[name].robot
    monkeypatch.setattr(robot_module, "CHUNK", 8)
    Q = random_configurations(robot, 37, seed=11)  # 4 full chunks and a ragged one of 5
    backends = {"vm": rebuilt(robot, monkeypatch, compile=False)}
    assert backends["vm"].backend == "vm"
    if HAVE_COMPILER:
        backends["compiled"] = rebuilt(robot, monkeypatch, compile=True)
        assert backends["compiled"].backend == "compiled"
    for function in NAMES:
        reference = plain_map(robot, function, Q)
        for label, twin in backends.items():
            batch = evaluate(twin, function, Q)
            assert batch.shape == reference.shape, (label, function)
            np.testing.assert_allclose(batch, reference, rtol=0, atol=1e-12,
                                       err_msg=f"{label} {function}")
            for m in (0, 7, 8, 31, 32, 36):  # each side of each kind of chunk boundary
                single = evaluate(twin, function, Q[m])
                assert single.shape == reference.shape[1:]
                np.testing.assert_array_equal(single, batch[m], err_msg=f"{label} {function}")


def test_input_layouts_and_empty_batches(problems, monkeypatch):
    robot = problems["puma560"].robot
    monkeypatch.setattr(robot_module, "CHUNK", 5)
    Q = random_configurations(robot, 12, seed=4)
    expected = robot.jacobian(Q, "tool")
    wide = np.zeros((12, 2 * robot.dof))
    wide[:, ::2] = Q
    for layout in (np.asfortranarray(Q), wide[:, ::2], Q.tolist(), Q.astype(np.float32)):
        tolerance = 1e-6 if getattr(layout, "dtype", None) == np.float32 else 0
        np.testing.assert_allclose(robot.jacobian(layout, "tool"), expected, rtol=0,
                                   atol=tolerance)
    assert robot.jacobian(np.empty((0, robot.dof)), "base").shape == (0, 6, robot.dof)
    assert robot.fk(np.empty((0, robot.dof))).shape == (0, 4, 4)
    with pytest.raises(ValueError, match="shape"):
        robot.fk(Q[:, :3])


@needs_compiler
def test_library_is_cached_and_reused(problems, monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    built = []
    build = compiled.build
    monkeypatch.setattr(compiled, "build", lambda *args: (built.append(args[1]), build(*args)))
    robot = problems["planar2r"].robot
    Q = random_configurations(robot, 9, seed=5)
    first = rebuilt(robot, monkeypatch, compile=True)
    assert first.backend == "compiled"
    assert len(built) == 1 and built[0].parent == tmp_path / "toldesign" and built[0].exists()
    second = rebuilt(robot, monkeypatch, compile=True)
    assert second.backend == "compiled" and len(built) == 1  # loaded, not compiled again
    for function in NAMES:  # both loads compute what the plain CasADi map does
        reference = plain_map(robot, function, Q)
        for twin in (first, second):
            np.testing.assert_allclose(evaluate(twin, function, Q), reference, rtol=0,
                                       atol=1e-12)
    assert list((tmp_path / "toldesign").iterdir()) == built  # no build leftovers


@needs_compiler
def test_failed_compilation_falls_back_to_the_vm_with_a_warning(problems, monkeypatch,
                                                                tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(compiled, "FLAGS", (*compiled.FLAGS, "-fno-such-option-toldesign"))
    robot = problems["planar2r"].robot
    with pytest.warns(RuntimeWarning, match="could not compile"):
        twin = rebuilt(robot, monkeypatch, compile=True)
    assert twin.backend == "vm"
    Q = random_configurations(robot, 9, seed=6)
    np.testing.assert_allclose(twin.jacobian(Q, "tool"), plain_map(robot, "jacobian_tool", Q),
                               rtol=0, atol=1e-12)
    assert list((tmp_path / "toldesign").iterdir()) == []


def test_no_compiler_falls_back_silently(problems, monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv("CC", raising=False)
    assert compiled.compiler() is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        twin = rebuilt(problems["planar2r"].robot, monkeypatch, compile=True)
    assert twin.backend == "vm"


@needs_compiler
def test_the_cache_is_capped_least_recently_used_first(monkeypatch, tmp_path):
    """Three robots' libraries under a cap that holds two: the one used least recently goes,
    the one just built and the one just loaded stay; `toldesign cache` reports and clears."""
    from click.testing import CliRunner

    from toldesign import Robot, revolute
    from toldesign.app.cli import cli

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    arms = [Robot.from_ets(f"rz(q1) tx({0.1 * k:g})", [revolute("q1", -1, 1)])
            for k in (1, 2, 3)]
    first = rebuilt(arms[0], monkeypatch, compile=True)
    (library,) = compiled.cache_state().libraries
    monkeypatch.setenv("TOLDESIGN_CACHE_MB", str(2.5 * library[1] / 2**20))  # two fit
    rebuilt(arms[1], monkeypatch, compile=True)
    assert len(compiled.cache_state().libraries) == 2
    assert rebuilt(arms[0], monkeypatch, compile=True).backend == "compiled"  # used again
    rebuilt(arms[2], monkeypatch, compile=True)
    kept = {path for path, _, _ in compiled.cache_state().libraries}
    assert len(kept) == 2 and library[0] in kept  # the second robot's library went
    assert first.fk([0.5])[0, 3] == pytest.approx(0.1 * np.cos(0.5), abs=1e-15)
    shown = CliRunner().invoke(cli, ["cache", "--json"])
    assert shown.exit_code == 0 and '"libraries": 2' in shown.stdout
    cleared = CliRunner().invoke(cli, ["cache", "--clear"])
    assert cleared.exit_code == 0 and "0 libraries" in cleared.stdout
    assert compiled.cache_state().libraries == []


@pytest.mark.parametrize("value", ["nan", "-1", "abc", "inf"])
def test_a_bad_cache_cap_is_refused_naming_the_variable(monkeypatch, tmp_path, value):
    """`toldesign cache` and a solve that would load a kernel both refuse a cap that is no
    finite number of megabytes >= 0, in one line (exit 2), rather than taking it for 0 or
    the default."""
    from click.testing import CliRunner

    from toldesign.app.cli import cli

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setenv("TOLDESIGN_CACHE_MB", value)
    for args in (["cache"], ["solve", "planar2r"]):
        result = CliRunner().invoke(cli, args)
        assert result.exit_code == 2, (args, result.output)
        assert result.stderr.startswith("toldesign: error: TOLDESIGN_CACHE_MB: ")
        assert repr(value) in result.stderr and result.stderr.count("\n") == 1
    monkeypatch.setenv("TOLDESIGN_CACHE_MB", "0.5")
    assert compiled.cache_limit() == 2**19
