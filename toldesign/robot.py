"""A serial robot: its elementary transform chain compiled once to CasADi functions.

`fk` and the geometric Jacobian at the tool point are built symbolically, compiled to C on
first use (`compiled`: cached on disk; the CasADi VM where no C compiler is found), and
evaluated over batches of configurations with `Function.map`, chunk by chunk, straight from the
caller's array into the result's memory through `Function.buffer`. Jacobian rows are
[dx, dy, dz, rx, ry, rz]: the tool point's translation and the tool's small rotation, in base
or tool coordinates.
"""

import threading
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import casadi as ca
import numpy as np

from . import compiled
from .ets import Elementary

Frame = Literal["base", "tool"]
CHUNK = 10_000  # configurations per mapped call: bounds the size of each mapped function
BUFFERS = 16  # mapped functions (one per distinct call size) kept with their buffers


@dataclass(frozen=True)
class Joint:
    name: str
    type: Literal["revolute", "prismatic"]
    lower: float
    upper: float

    @property
    def prismatic(self) -> bool:
        return self.type == "prismatic"

    @property
    def unit(self) -> str:
        """The SI unit of this joint's variable and tolerance."""
        return "m" if self.prismatic else "rad"

    @property
    def quantity(self) -> Literal["length", "angle"]:
        """What this joint's values are, for `units.to_si`."""
        return "length" if self.prismatic else "angle"


class Robot:
    """Forward kinematics and Jacobians of an elementary transform chain."""

    def __init__(self, name: str, joints: list[Joint], chain: list[Elementary]):
        self.name = name
        self.joints = list(joints)
        self.chain = list(chain)
        self._functions = _compile(self.chain, len(self.joints))
        self._buffers: dict[tuple[str, int], tuple] = {}  # least recently used first
        self._lock = threading.Lock()  # the buffers are shared state

    @property
    def dof(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @cached_property
    def limits(self) -> np.ndarray:
        """(N, 2) array of [lower, upper] joint limits, SI."""
        return np.array([[j.lower, j.upper] for j in self.joints], dtype=float)

    @property
    def ets(self) -> str:
        """The chain as an ETS string, joints by name, constants in SI."""
        return " ".join(e.describe(self.joint_names) for e in self.chain)

    def fk(self, Q) -> np.ndarray:
        """Tool pose: Q (N,) -> (4, 4); Q (M, N) -> (M, 4, 4)."""
        return self._evaluate("fk", Q, (4, 4))

    def jacobian(self, Q, frame: Frame = "base") -> np.ndarray:
        """Geometric Jacobian at the tool point: Q (N,) -> (6, N); Q (M, N) -> (M, 6, N)."""
        if frame not in ("base", "tool"):
            raise ValueError(f"frame must be 'base' or 'tool', got {frame!r}")
        return self._evaluate(f"jacobian_{frame}", Q, (6, self.dof))

    def casadi_jacobian(self, frame: Frame = "base") -> ca.Function:
        """q -> J(q) (6 x N) as a CasADi function, for symbolic use (e.g. exact gradients)."""
        if frame not in ("base", "tool"):
            raise ValueError(f"frame must be 'base' or 'tool', got {frame!r}")
        return self._functions[f"jacobian_{frame}"]

    @property
    def backend(self) -> Literal["compiled", "vm"]:
        """How fk and Jacobians are evaluated: C from the system compiler, or the CasADi VM."""
        return self._kernels[1]

    def _evaluate(self, name: str, Q, shape: tuple[int, int]) -> np.ndarray:
        Q = np.asarray(Q, dtype=float)
        single = Q.ndim == 1
        Q = np.ascontiguousarray(np.atleast_2d(Q))
        if Q.ndim != 2 or Q.shape[1] != self.dof:
            raise ValueError(f"configurations must have shape (M, {self.dof}), got {Q.shape}")
        out = np.empty((Q.shape[0], *shape))
        with self._lock:
            for start in range(0, Q.shape[0], CHUNK):
                stop = min(start + CHUNK, Q.shape[0])
                buffer, trigger = self._buffer(name, stop - start)
                buffer.set_arg(0, memoryview(Q[start:stop]))  # column-major (N, count)
                buffer.set_res(0, memoryview(out[start:stop]))
                trigger()
        return out[0] if single else out

    def _buffer(self, name: str, count: int):
        """The buffer and trigger of `name` mapped over `count` configurations, kept (with the
        mapped function they evaluate) for the BUFFERS most recent (name, count)."""
        key = (name, count)
        entry = self._buffers.pop(key, None)
        if entry is None:
            mapped = self._kernels[0][name].map(count)
            entry = (mapped, *mapped.buffer())
        self._buffers[key] = entry
        while len(self._buffers) > BUFFERS:
            del self._buffers[next(iter(self._buffers))]
        return entry[1], entry[2]

    @cached_property
    def _kernels(self) -> tuple[dict[str, ca.Function], str]:
        """The functions with their outputs transposed, compiled if a C compiler is found.

        A mapped call writes each configuration's output nonzeros column-major (dense: fk's
        rotation has structural zeros); for the transpose these are the row-major entries, so
        the (count, rows, cols) numpy block receives them as they are.
        """
        q = ca.SX.sym("q", self.dof)
        vm = {name: ca.Function(name, [q], [ca.densify(f(q).T)])
              for name, f in self._functions.items()}
        loaded = compiled.load(list(vm.values()))
        if loaded is None:
            return vm, "vm"
        return dict(zip(vm, loaded, strict=True)), "compiled"


def _compile(chain: list[Elementary], dof: int) -> dict[str, ca.Function]:
    """Build fk and the base- and tool-frame Jacobians symbolically, once."""
    q = ca.SX.sym("q", dof)
    R = ca.SX.eye(3)
    p = ca.SX.zeros(3)
    omega = [ca.SX.zeros(3) for _ in range(dof)]
    for e in chain:
        axis = ca.DM(e.axis)
        value = e.offset + (q[e.joint] if e.joint is not None else 0)
        if e.kind == "t":
            p = p + ca.mtimes(R, axis) * value
        else:
            if e.joint is not None:
                omega[e.joint] = omega[e.joint] + ca.mtimes(R, axis)
            R = ca.mtimes(R, _rotation(e.axis, value))
    T = ca.vertcat(ca.horzcat(R, p), ca.DM([[0, 0, 0, 1]]))
    J_base = ca.vertcat(ca.jacobian(p, q), ca.horzcat(*omega))
    Rt = R.T
    J_tool = ca.vertcat(ca.mtimes(Rt, J_base[:3, :]), ca.mtimes(Rt, J_base[3:, :]))
    return {
        "fk": ca.Function("fk", [q], [T]),
        "jacobian_base": ca.Function("jacobian_base", [q], [ca.densify(J_base)]),
        "jacobian_tool": ca.Function("jacobian_tool", [q], [ca.densify(J_tool)]),
    }


def _rotation(axis: tuple[float, float, float], angle) -> ca.SX:
    """Rodrigues' rotation about a unit axis; exact zeros stay structural for x, y, z."""
    c, s = ca.cos(angle), ca.sin(angle)
    x, y, z = axis
    K = ca.SX(np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]], dtype=float))
    a = ca.SX(np.outer(axis, axis))
    return c * ca.SX.eye(3) + s * K + (1 - c) * a
