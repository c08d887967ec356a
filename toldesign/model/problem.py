"""A tolerance-design problem: a robot, its workspace, the envelopes, and what to allocate.

`Problem` is also the public facade: `analyze`, `solve`, `validate` and `domain` import the
analysis and synthesis layers when called (the one place the model reaches up, so that
loading a problem never imports cvxpy).
"""

from functools import cached_property
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..kinematics import workspace
from ..kinematics.robot import Robot
from ..kinematics.workspace import Workspace
from .allocation import Allocation, build_allocation
from .envelopes import Envelope
from .semantics import Semantics, as_semantics
from .tolerances import tolerance_vector

__all__ = ["Problem"]


class Problem:
    """Joint tolerances to analyse or allocate so that `envelopes` hold over `workspace`.

    `allocation` says what `solve` allocates; without it, the keyword arguments go to
    `build_allocation` (``groups=``, ``ratios=``, ``objective=``, ``costs=``, ...), and by
    default every joint is its own group along the ray k = 1.

    >>> from toldesign import Problem, Robot, Workspace, revolute, sphere
    >>> arm = Robot.from_ets("rz(q1) tx(0.4) rz(q2) tx(0.3)",
    ...                      [revolute("q1", "-180 deg", "180 deg"),
    ...                       revolute("q2", "-150 deg", "150 deg")])
    >>> problem = Problem(arm, Workspace.grid(400), [sphere("1 mm")])
    >>> analysis = problem.analyze({"q1": "1 mrad", "q2": "1 mrad"})
    >>> round(analysis.envelopes[0].utilisation, 5)  # sqrt(0.52 + 0.48 cos q2), q2 = 7.89 deg
    0.99772
    """

    def __init__(self, robot: Robot, workspace: Workspace, envelopes: list[Envelope],
                 allocation: Allocation | None = None, *, name: str = "problem",
                 title: str = "", source: str = "", path: Path | None = None,
                 **allocation_options):
        if allocation is not None and allocation_options:
            raise InputError("allocation", "give an Allocation or its options, not both")
        if not envelopes:
            raise InputError("envelopes", "give at least one envelope")
        if workspace.configurations is not None and workspace.configurations.shape[1] != robot.dof:
            raise InputError("workspace.configurations", f"the configurations have "
                             f"{workspace.configurations.shape[1]} values, the robot has "
                             f"{robot.dof} joints")
        self.robot = robot
        self.workspace = workspace
        self.envelopes = list(envelopes)
        self.allocation = allocation or build_allocation(robot, **allocation_options)
        self.name, self._title, self.source, self.path = name, title, source, path

    @property
    def title(self) -> str:
        return self._title or self.robot.name

    def semantics(self, name: Semantics | str | None = None) -> Semantics:
        """The semantics called `name` (default: the allocation's), with this problem's
        statistical parameters for "statistical"."""
        if name is None:
            return self.allocation.semantics
        return as_semantics(name, self.allocation.statistical)

    @property
    def sampler(self) -> workspace.Sampler:
        return self.workspace.sampler(self.robot.limits)

    @property
    def size(self) -> int:
        """How many configurations the workspace has."""
        if self.workspace.configurations is not None:
            return len(self.workspace.configurations)
        return self.sampler.size

    @property
    def streamed(self) -> bool:
        """Too many samples to hold at once: solved by screening and streaming verification."""
        return (self.workspace.configurations is None
                and self.sampler.size > workspace.IN_MEMORY)

    @cached_property
    def configurations(self) -> np.ndarray:
        """(M, N) sampled (or listed) configurations, SI; the same on every call."""
        if self.workspace.configurations is not None:
            return self.workspace.configurations
        if self.streamed:
            raise InputError("workspace.samples", f"{self.sampler.size:,} configurations are "
                             f"streamed, not held (at most {workspace.IN_MEMORY:,} are)")
        return self.sampler.sample()

    def with_samples(self, count: int) -> "Problem":
        """The same problem with `count` sampled configurations."""
        if not isinstance(count, int) or not 1 <= count <= workspace.MAX_SAMPLES:
            raise InputError("samples", f"must be between 1 and {workspace.MAX_SAMPLES:,}")
        return self._with(workspace=self.workspace.with_samples(count))

    def with_allocation(self, allocation: Allocation) -> "Problem":
        """The same problem with another allocation."""
        return self._with(allocation=allocation)

    def with_workspace(self, workspace: Workspace) -> "Problem":
        """The same problem over another workspace."""
        return self._with(workspace=workspace)

    def _with(self, **changes) -> "Problem":
        fields = {"robot": self.robot, "workspace": self.workspace,
                  "envelopes": self.envelopes, "allocation": self.allocation}
        fields.update(changes)
        return Problem(**fields, name=self.name, title=self._title, source=self.source,
                       path=self.path)

    def tolerances(self, values) -> np.ndarray:
        """(N,) SI tolerances from {joint: quantity} (joints not named: 0) or an (N,) array."""
        if isinstance(values, dict):
            return tolerance_vector(self.robot, values)
        t = np.asarray(values, dtype=float)
        if t.shape != (self.robot.dof,) or not np.all(np.isfinite(t)) or np.any(t < 0):
            raise InputError("tolerances", f"need {self.robot.dof} finite tolerances >= 0, "
                                           f"one per joint; got {values!r}")
        return t

    def analyze(self, tolerances, semantics: Semantics | str | None = "worst-case",
                progress=None):
        """Direct analysis: each envelope's worst utilisation of `tolerances` over the
        workspace (streamed in bounded memory when it is large). See `analysis.direct`."""
        from ..analysis.direct import analyze_problem

        return analyze_problem(self, self.tolerances(tolerances), self.semantics(semantics),
                               progress)

    def solve(self, semantics: Semantics | str | None = None, certify: bool = False,
              ratios=None, progress=None):
        """Inverse analysis of the allocation (optionally along other `ratios`); with
        `certify`, valid over the continuous joint box. See `synthesis.inverse`."""
        from ..synthesis.inverse import solve_problem

        problem = self if ratios is None else self.with_allocation(
            self.allocation.with_ratios(ratios))
        return solve_problem(problem, semantics, certify, progress)

    def validate(self, tolerances, uniform: int = 0, seed: int = 0):
        """Nonlinear check of `tolerances` through the exact kinematics fk(q + dq), beside
        the linearised worst case. See `analysis.validate`."""
        from ..analysis.validate import validate_problem

        return validate_problem(self, self.tolerances(tolerances), uniform, seed)

    def domain(self, x: str, y: str, held=None, semantics: Semantics | str | None = None):
        """The exact 2-D feasible domain of groups `x` and `y`, the other joints held at
        `held` ({joint: quantity}; default the allocation's fixed tolerances). See
        `synthesis.domain`."""
        from ..synthesis.inverse import problem_domain

        return problem_domain(self, x, y, held, semantics)

    def to_dict(self) -> dict:
        """The problem resolved, SI: robot chain and joints, workspace, envelopes,
        allocation."""
        w = self.workspace
        return {
            "name": self.name, "title": self.title, "source": self.source,
            "robot": {"name": self.robot.name, "source": self.robot.source,
                      "chain": self.robot.ets,
                      "joints": [{"name": j.name, "type": j.type, "lower": j.lower,
                                  "upper": j.upper} for j in self.robot.joints]},
            "workspace": {"configurations": self.size,
                          "listed": w.configurations is not None,
                          "method": None if w.configurations is not None else w.method,
                          "seed": None if w.configurations is not None else w.seed},
            "envelopes": [e.to_dict() for e in self.envelopes],
            "allocation": self.allocation.to_dict(self.robot.joint_names),
        }
