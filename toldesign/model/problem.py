"""A tolerance-design problem: a robot, its workspace, the envelopes, and what to allocate.

`Problem` is also the public facade: `analyze`, `solve`, `validate` and `domain` import the
analysis and synthesis layers when called (the one place the model reaches up, so that
loading a problem never imports cvxpy).
"""

import functools
from functools import cached_property
from pathlib import Path

import numpy as np

from ..errors import InputError, doubt, strict
from ..kinematics import workspace
from ..kinematics.robot import Robot
from ..kinematics.workspace import Workspace
from .allocation import Allocation, build_allocation
from .envelopes import Envelope
from .semantics import Semantics, as_semantics
from .task_space import Bound, TaskWorkspace
from .tolerances import tolerance_vector
from .unit_notes import envelope_notes, reach

__all__ = ["Problem"]


def _checked(method):
    """`method` under the problem's strictness, its envelopes' lengths checked first."""
    @functools.wraps(method)
    def run(self, *args, **kwargs):
        with strict(self.strict):
            self._note_units()
            return method(self, *args, **kwargs)
    return run


class Problem:
    """Joint tolerances to analyse or allocate so that `envelopes` hold over `workspace`.

    Joint errors |dq_j| <= t_j give the tool error e = J(q) dq; every envelope must hold at
    every configuration q of the workspace. `allocation` says what `solve` allocates; without
    it the keyword options go to `build_allocation` (``groups=``, ``ratios=``, ``objective=``,
    ``costs=``, ...); by default every joint is its own group along the ray k = 1.

    Parameters
    ----------
    robot : Robot
    workspace : Workspace or TaskWorkspace
        Listed configurations need one value per joint, (M, N). A task-space workspace
        (cells, paths, poses, trajectories: `model.task_space`) resolves to configurations
        by inverse kinematics when they are first asked for (`task`).
    envelopes : list of Envelope
        At least one: `prism`, `sphere`, `cone`, `pyramid`, `triangle`.
    allocation : Allocation, optional
        From `build_allocation`; or its keyword options, not both.
    name, title, source, path : optional
        How reports name the problem (`load_problem` fills them).
    expectations : list of Expectation, optional
        What the answers must be (a file's ``[[expect]]``, see `model.expectations`), held
        by ``toldesign check``.
    strict : bool, default False
        Refuse what would be a note (`errors.doubt`) instead of noting it: a file's
        ``[options] strict = true``. Either way, the first analysis or solve notes (or
        refuses) a bare envelope length over a tenth of the robot's reach
        (`unit_notes.envelope_notes`).

    Notes
    -----
    How the file wrote its quantities (`units.Written`: SI value and unit) is kept per
    joint (``robot.joints[j].written``, its limits) and per envelope
    (``envelopes[i].written``, its sizes), for messages and displays in the file's units.

    Raises
    ------
    InputError
        No envelopes, both `allocation` and options, a wrong width, a refused option.

    Examples
    --------
    >>> from toldesign import Problem, Robot, Workspace, revolute, sphere
    >>> arm = Robot.from_ets("rz(q1) tx(0.4) rz(q2) tx(0.3)",
    ...                      [revolute("q1", "-180 deg", "180 deg"),
    ...                       revolute("q2", "-150 deg", "150 deg")])
    >>> problem = Problem(arm, Workspace.grid(400), [sphere("1 mm")])
    >>> problem.size  # floor(400 ** (1/2)) = 20 values per joint
    400
    >>> analysis = problem.analyze({"q1": "1 mrad", "q2": "1 mrad"})
    >>> round(analysis.envelopes[0].utilisation, 5)  # sqrt(0.52 + 0.48 cos q2), q2 = 7.89 deg
    0.99772
    """

    def __init__(self, robot: Robot, workspace: Workspace | TaskWorkspace,
                 envelopes: list[Envelope],
                 allocation: Allocation | None = None, *, name: str = "problem",
                 title: str = "", source: str = "", path: Path | None = None,
                 expectations=(), strict: bool = False, **allocation_options):
        if allocation is not None and allocation_options:
            raise InputError("allocation", "give an Allocation or its options, not both")
        if not envelopes:
            raise InputError("envelopes", "give at least one envelope")
        self.task: Bound | None = None  # a task-space workspace on this robot
        if isinstance(workspace, TaskWorkspace):
            self.task = workspace.bind(robot)
        elif workspace.configurations is not None:
            workspace = _joints_listed(workspace, robot)
        if self.task is None:
            workspace.check(len(robot.moving))  # e.g. a grid too small for this many joints
        self.robot = robot
        self.workspace = workspace
        self.envelopes = list(envelopes)
        self.allocation = allocation or build_allocation(robot, **allocation_options)
        self.name, self._title, self.source, self.path = name, title, source, path
        self.expectations = list(expectations)  # a file's [[expect]], see model.expectations
        self.strict = strict
        self._noted = False  # the envelopes' lengths checked against the reach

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
        """The workspace chunk by chunk (a task-space one: poses, solved chunk by chunk)."""
        if self.task is not None:
            return self.task.sampler()
        return self.workspace.sampler(self.robot.limits)

    @property
    def size(self) -> int:
        """How many configurations the workspace has (a streamed task-space one: poses)."""
        if self.task is not None:
            return self.task.poses if self.task.streamed else len(self.configurations)
        if self.workspace.configurations is not None:
            return len(self.workspace.configurations)
        return self.sampler.size

    @property
    def size_unit(self) -> str:
        """What `size` counts: "configurations", or a streamed task workspace's "poses"."""
        return "poses" if self.task is not None and self.task.streamed else "configurations"

    @property
    def streamed(self) -> bool:
        """Too many samples to hold at once: solved by screening and streaming verification."""
        if self.task is not None:
            return self.task.streamed
        return (self.workspace.configurations is None
                and self.sampler.size > workspace.IN_MEMORY)

    @cached_property
    def configurations(self) -> np.ndarray:
        """(M, N) sampled (or listed) configurations, SI; the same on every call."""
        if self.task is not None and not self.task.streamed:
            return self.task.resolved.configurations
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
        sampled = self.workspace.with_samples(count)
        if self.task is None:  # the count is this call's, not the file's
            sampled.check(len(self.robot.moving), "samples")
        return self._with(workspace=sampled)

    def with_allocation(self, allocation: Allocation) -> "Problem":
        """The same problem with another allocation."""
        return self._with(allocation=allocation)

    def with_workspace(self, workspace: Workspace) -> "Problem":
        """The same problem over another workspace."""
        return self._with(workspace=workspace)

    def with_envelopes(self, envelopes: list[Envelope]) -> "Problem":
        """The same problem with other envelopes."""
        return self._with(envelopes=list(envelopes))

    def locate(self, index: int) -> dict | None:
        """A task workspace's configuration `index`: its pose, branch and task coordinates
        (SI); None for a joint workspace, a streamed one, or a configuration beyond the
        workspace's own (one that certification added)."""
        if self.task is None or self.task.streamed:
            return None
        resolved = self.task.resolved
        return resolved.describe(index) if 0 <= index < len(resolved.configurations) else None

    def leading(self, count: int) -> np.ndarray:
        """The workspace's first `count` configurations (all of them if it has fewer)."""
        if not self.streamed:
            return self.configurations[:count]
        if self.task is None:
            return self.with_samples(count).configurations
        held, sampler = [], self.sampler
        for _, Q in sampler.chunks():
            held.append(Q)
            if sum(map(len, held)) >= count:
                break
        return np.vstack(held)[:count]

    def _with(self, **changes) -> "Problem":
        fields = {"robot": self.robot, "workspace": self.workspace,
                  "envelopes": self.envelopes, "allocation": self.allocation}
        fields.update(changes)
        made = Problem(**fields, name=self.name, title=self._title, source=self.source,
                       path=self.path, expectations=self.expectations, strict=self.strict)
        if made.task is not None and made.workspace is self.workspace:
            made.task = self.task  # the same poses on the same robot: solved once
        return made

    @property
    def reach(self) -> float:
        """The largest distance of the tool point from the base origin over the workspace's
        samples (m): a streamed one's first 10,000."""
        return reach(self.robot, self.leading(10_000) if self.streamed else self.configurations)

    def _note_units(self) -> None:
        """Note (or, strict, refuse) bare envelope lengths over a tenth of the reach, once."""
        if self._noted:
            return
        notes = envelope_notes(self.envelopes, self.reach)
        self._noted = True
        prefix = f"{self.path}: " if self.path else ""
        for field, message in notes:
            doubt(prefix + field, message)

    def tolerances(self, values) -> np.ndarray:
        """(N,) SI tolerances from {joint: quantity} (joints not named: 0) or an (N,) array."""
        if isinstance(values, dict):
            return tolerance_vector(self.robot, values)
        t = np.asarray(values, dtype=float)
        if t.shape != (self.robot.dof,) or not np.all(np.isfinite(t)) or np.any(t < 0):
            raise InputError("tolerances", f"need {self.robot.dof} finite tolerances >= 0, "
                                           f"one per joint; got {values!r}")
        return t

    @_checked
    def analyze(self, tolerances, semantics: Semantics | str | None = "worst-case",
                progress=None, contributions: bool = False):
        """Direct analysis: each envelope's worst utilisation of `tolerances` over the workspace.

        Utilisation is error / allowed of e = J(q) dq (1.0 is the boundary); worst case:
        ``max_i sum_j |A_ij| t_j`` per component, ``max_s ||A diag(s) t||`` for Euclidean
        envelopes (A: rows over limits). Over 200 000 samples it streams. See `direct_analysis`.

        Parameters
        ----------
        tolerances : dict or array_like
            {joint: quantity}, SI or with units (``"0.5 mm"``, ``"20 arcsec"``; joints not
            named are exact), or an (N,) array in m / rad.
        semantics : Semantics or str, default "worst-case"
            Not the allocation's (``None`` takes that).
        progress : callable, optional
            ``progress(stage, done, total)`` while streaming.
        contributions : bool, default False
            Also each contributor's median and largest share of each envelope's error over
            the workspace (``.envelopes[i].workspace``; `analysis.workspace_contributions`).
            A flag here rather than a method of its own: the shares need the analysis's
            Jacobians and describe its tolerances, semantics and workspace, and one result
            keeps one JSON; off by default, since it costs a pass per envelope.

        Returns
        -------
        Analysis
            ``.envelopes`` (utilisation, worst configuration, limiting row), ``.passed``.

        Raises
        ------
        InputError
            An unknown joint or unit, a negative or non-finite tolerance, a wrong length;
            `contributions` over a streamed workspace (more than 200 000 samples).

        Examples
        --------
        >>> from toldesign import load_problem
        >>> p = load_problem("planar2r")  # 1 mm sphere, 2 mrad triangle |rz| on the 2R arm
        >>> a = p.analyze({"q1": "1 mrad", "q2": "1 mrad"})
        >>> round(a.envelopes[0].utilisation, 5)  # sqrt(0.52 + 0.48 cos q2), q2 = 7.89 deg
        0.99772
        >>> round(a.envelopes[1].utilisation, 9), a.envelopes[1].row  # rz = dq1 + dq2: 2 mrad
        (1.0, 'rz')
        """
        from ..analysis.direct import analyze_problem

        return analyze_problem(self, self.tolerances(tolerances), self.semantics(semantics),
                               progress, contributions)

    @_checked
    def solve(self, semantics: Semantics | str | None = None, certify: bool = False,
              ratios=None, progress=None, spread=None, cross_check: bool = False,
              prove: bool = False, budget: float = 60.0, gap: float = 1e-2):
        """Inverse analysis: the largest tolerances the allocation admits (see `solve_problem`).

        Along a ray t = t0 + P k s (P: groups, k: ratios or weights) the largest s keeping
        every envelope <= 1 everywhere; or min sum_j C_j(t_j), or max sum_j w_j log t_j.

        Parameters
        ----------
        semantics : Semantics or str, optional
            Default: the allocation's.
        certify : bool, default False
            Also hold in the continuous joint box, not only at the samples (a task
            workspace: in its continuous cell, path or trajectory, through IK).
        ratios : sequence of float, optional
            k1/k2 to sweep instead of the allocation's (two groups, objective "ray").
        progress : callable, optional
            ``progress(stage, done, total)`` while streaming, and during a certification.
        spread : callable, optional
            Run a streamed workspace's passes elsewhere (see `solve_problem`).
        cross_check : bool, default False
            Also solve each ray as a convex program (cvxpy), which must agree with its
            closed form to 1e-6 (see `solve_problem`).
        prove, budget, gap : optional
            Also prove each answer (certified first), shrunk until proved: ``.proved``.

        Returns
        -------
        Solution
            ``.results``: one per ratio (or the optimum), each with ``.tolerances`` (N,) SI,
            ``.group_tolerances`` and ``.active`` (the envelope, row, configuration limiting).

        Raises
        ------
        InputError, InfeasibleError, UnboundedError
            Bad ratios; fixed tolerances or bounds that break an envelope; a free joint.

        Examples
        --------
        >>> from toldesign import load_problem
        >>> (ray,) = load_problem("planar2r").solve().results  # t1 = t2 = s
        >>> ray.tolerances.round(9).tolist()  # triangle: 2 s <= 2 mrad; sphere allows 1.002 mrad
        [0.001, 0.001]
        >>> ray.active.envelope, ray.active.row
        (1, 'rz')
        """
        from ..synthesis.inverse import solve_problem

        problem = self if ratios is None else self.with_allocation(
            self.allocation.with_ratios(ratios))
        return solve_problem(problem, semantics, certify, progress, spread, cross_check,
                             prove, budget, gap)

    @_checked
    def validate(self, tolerances, uniform: int = 0, seed: int = 0):
        """Nonlinear check of `tolerances` through the exact kinematics fk(q + dq).

        The real error of fk(q + dq) against fk(q), at every sign vertex dq = s * t of the box
        (and `uniform` draws inside it), beside the linearised worst case. See `validate`.

        Parameters
        ----------
        tolerances : dict or array_like
            As for `analyze`; at most 64 nonzero (beyond 16, the first-order worst
            sign vertices are tried, not all 2**n).
        uniform, seed : int, default 0
            Uniform draws inside the box per configuration, from ``default_rng(seed)``.

        Returns
        -------
        Validation
            ``.envelopes``: per envelope ``.nonlinear``, ``.linear``, ``.ratio``.

        Raises
        ------
        InputError
            Bad tolerances, or a workspace too large to hold (streamed).

        Examples
        --------
        >>> from toldesign import load_problem
        >>> v = load_problem("planar2r").validate({"q1": "1 mrad", "q2": "1 mrad"})
        >>> sphere, triangle = v.envelopes
        >>> round(sphere.ratio, 3)  # nonlinear / linear = 1 + O(t), t = 1e-3
        1.0
        >>> round(triangle.nonlinear, 9)  # planar: the rotation is exactly dq1 + dq2 = 2 mrad
        1.0
        """
        from ..analysis.validate import validate_problem

        return validate_problem(self, self.tolerances(tolerances), uniform, seed)

    @_checked
    def prove(self, tolerances, budget: float = 60.0, gap: float = 1e-3,
              semantics: Semantics | str = "worst-case", progress=None):
        """Proved upper bounds of every envelope's utilisation over the whole joint box (a
        listed workspace: at each configuration) x the whole joint-error box, through the
        exact kinematics fk(q + dq), in outward-rounded interval arithmetic; the best lower
        bound found, where, and the gap. See `synthesis.prove.prove`.

        Parameters
        ----------
        tolerances : dict or array_like
            As for `analyze`.
        budget : float, default 60
            Seconds for all the envelopes together.
        gap : float, default 1e-3
            Stop when every upper bound is within this fraction of its lower bound.
        semantics : str, default "worst-case"
            The only one proved: "paper" and "abs-bound" are defined on the linearised
            errors, "statistical" is no worst case (each refused, saying so).
        progress : callable, optional
            ``progress({"envelope", "boxes", "upper", "lower", "seconds"})`` after each step.

        Returns
        -------
        Proof
            ``.status`` ("proved", "disproved" or "open"), ``.envelopes``: upper, lower, gap,
            worst configuration and joint error, boxes; ``.file_dict()`` for a proof file.

        Raises
        ------
        InputError
            Bad tolerances, budget or gap; a semantics other than worst-case; a task-space
            workspace; revolute tolerances adding up to pi/2 or more.

        Examples
        --------
        >>> from toldesign import load_problem
        >>> proof = load_problem("planar2r").prove({"q1": "0.5 mrad", "q2": "0.5 mrad"},
        ...                                        budget=10, gap=1e-3)
        >>> proof.status, round(proof.envelopes[1].lower, 6)  # the triangle: |dq1 + dq2| / 2 mrad
        ('proved', 0.5)
        """
        from ..synthesis.prove import prove_problem

        return prove_problem(self, self.tolerances(tolerances), budget, gap, semantics,
                             progress)

    @_checked
    def capability(self, tolerances, precision: float = 1e-3,
                   relative_precision: float | None = None, max_draws: int = 1_000_000,
                   seed: int = 0):
        """Yield of `tolerances` under random joint errors, four ways, and Cp/Cpk.

        dq_j = mu_j + sigma_j X_j (`[allocation.statistical]`: distribution, sigma, default
        t_j / z_t, and mean_shift, mu_j = shift_j t_j); per envelope and all at once: the
        worst case (over mu +- sqrt(3) sigma for uniform errors, the box they are drawn
        from; over |dq| <= t for normal ones), the RSS (normal-theory) yield, Monte Carlo yields
        through J(q) dq and through fk(q + dq) with Wilson 95 % intervals and defects per
        million, drawn until each half-width is <= `precision` (and <= `relative_precision`
        of DPM) or `max_draws`; per component row Cp = c / (3 s), Cpk = (c - |m|) / (3 s).
        See `analysis.capability`.

        Returns
        -------
        Capability
            ``.overall`` and ``.envelopes[i].estimate``: ``.nonlinear``, ``.linear`` (Yield:
            ``.fraction``, ``.low``, ``.high``), ``.rss``, ``.worst_case``; ``.rows``: Cp, Cpk.

        Examples
        --------
        >>> from toldesign import load_problem
        >>> c = load_problem("planar2r").capability({"q1": "1 mrad", "q2": "1 mrad"})
        >>> tri = c.envelopes[1]  # rz = dq1 + dq2: sigma_e = sqrt 2 / 3 mrad against 2 mrad
        >>> round(tri.rows[0].cp.worst, 4)  # 2 / (3 sqrt(2) / 3) = sqrt 2
        1.4142
        """
        from ..analysis.capability import capability_problem

        return capability_problem(self, self.tolerances(tolerances), precision,
                                  relative_precision, max_draws, seed)

    @_checked
    def domain(self, x: str, y: str, held=None, semantics: Semantics | str | None = None):
        """The exact 2-D feasible domain of groups `x` and `y`:
        {(t_x, t_y) >= 0 : every envelope holds everywhere}, as `DomainResult`. Parameters,
        result and errors: `synthesis.inverse.problem_domain`, which this calls.

        Examples
        --------
        >>> from toldesign import load_problem
        >>> d = load_problem("planar2r").domain("q1", "q2").domain
        >>> round(float(d.vertices[0, 0]) * 1e3, 4)  # 1 mm / max ||J_1||, ||J_1|| = 0.6984 m
        1.4319
        >>> round(float(d.vertices[-1, 1]) * 1e3, 4)  # triangle t2 <= 2 mrad (sphere: 3.33)
        2.0
        """
        from ..synthesis.inverse import problem_domain

        return problem_domain(self, x, y, held, semantics)

    @_checked
    def pareto(self, envelope: int, sizes, semantics: Semantics | str | None = None):
        """The cost trade-off: the min-cost allocation's total cost with envelope
        `envelope` at each of `sizes` (its largest limit, SI or quantities; its other limits
        keep their ratios), one DPP program re-solved per size: `ParetoCurve`. See
        `synthesis.pareto.pareto_curve`.

        Examples
        --------
        >>> from toldesign import load_problem
        >>> problem = load_problem("puma560-cost").with_samples(200)
        >>> curve = problem.pareto(0, ["0.5 mm", "1 mm"])  # the 0.5 mm cube, then 1 mm
        >>> [p.status for p in curve.points], [p.binding for p in curve.points]
        (['optimal', 'optimal'], [(0,), (0,)])
        >>> curve.points[0].total_cost > curve.points[1].total_cost  # a larger cube costs less
        True
        """
        from ..synthesis.pareto import pareto_curve

        return pareto_curve(self, envelope, sizes, semantics)

    @_checked
    def utilisation_map(self, tolerances, x: str, y: str, grid=41, held=None,
                        samples_per_cell: int | None = None, seed: int = 0,
                        semantics: Semantics | str = "worst-case", x_range=None, y_range=None):
        """The worst utilisation of `tolerances` over a grid of joints `x` and `y` (the others
        held, or drawn per cell): `UtilisationMap`, ``.values[j, i]`` at (ys[j], xs[i]). See
        `analysis.utilisation_map.utilisation_map`.

        Examples
        --------
        >>> from toldesign import load_problem
        >>> m = load_problem("planar2r").utilisation_map({"q1": "1 mrad", "q2": "1 mrad"},
        ...                                              "q1", "q2", grid=5)
        >>> round(float(m.ys[0]), 6), round(float(m.per_envelope[0, 0, 0]), 9)  # the sphere
        (-2.617994, 0.4)

        At q2 = -150 deg the worst signs dq1 = -dq2 leave only link 1's lever, 0.4 m x 1 mrad
        against 1 mm; the triangle's |dq1 + dq2| is 2 mrad of 2 in every cell:

        >>> float(m.per_envelope[1].min()), float(m.values.max())
        (1.0, 1.0)
        """
        from ..analysis.utilisation_map import utilisation_map

        return utilisation_map(self, self.tolerances(tolerances), x, y, grid, held,
                               samples_per_cell, seed, self.semantics(semantics), x_range,
                               y_range)

    def to_dict(self) -> dict:
        """The problem resolved, SI: robot chain and joints, workspace, envelopes, allocation.

        Returns
        -------
        dict
            What ``toldesign show --json`` prints (keys ``name``, ``title``, ``source``,
            ``robot``, ``workspace``, ``envelopes``, ``allocation``).

        Examples
        --------
        >>> from toldesign import load_problem
        >>> d = load_problem("planar2r").to_dict()
        >>> d["robot"]["chain"]  # the file's "rz(q1) tx(0.4 m) rz(q2) tx(0.3 m)", in SI
        'rz(q1) tx(0.4) rz(q2) tx(0.3)'
        >>> d["workspace"]["configurations"]  # grid of 400: floor(sqrt(400)) = 20 per joint
        400
        """
        return {
            "name": self.name, "title": self.title, "source": self.source,
            "robot": {"name": self.robot.name, "source": self.robot.source,
                      "chain": self.robot.ets,
                      "joints": [{"name": j.name, "type": j.type, "lower": j.lower,
                                  "upper": j.upper} for j in self.robot.joints]},
            "workspace": self._workspace_dict(),
            "envelopes": [e.to_dict() for e in self.envelopes],
            "allocation": self.allocation.to_dict(self.robot.joint_names),
        }


    def _workspace_dict(self) -> dict:
        w = self.workspace
        if self.task is None:
            return {"configurations": self.size, "listed": w.configurations is not None,
                    "method": None if w.configurations is not None else w.method,
                    "seed": None if w.configurations is not None else w.seed}
        out = {**w.source.to_dict(), "coordinates": list(self.task.names),
               "branches_asked": w.branches, "unreachable_asked": w.unreachable,
               "self_motion": None if self.task.held is None else
               {"joint": w.self_motion.joint, "range": list(self.task.held_range)}}
        if w.kind == "cell":
            out.update(samples=w.samples, method=w.method, seed=w.seed)
        if self.task.streamed:
            return {**out, "poses": self.task.poses, "configurations": None, "streamed": True}
        return {**out, **self.task.resolved.to_dict(), "streamed": False}


def _joints_listed(workspace: Workspace, robot: Robot) -> Workspace:
    """Listed configurations give the moving joints (the geometric contributors, held at 0,
    padded with zeros), or every variable with the contributors' at 0."""
    Q, moving = workspace.configurations, [not j.geometric for j in robot.joints]
    if Q.shape[1] == sum(moving) < robot.dof:
        full = np.zeros((len(Q), robot.dof))
        full[:, moving] = Q
        return Workspace.listed(full)
    if Q.shape[1] != robot.dof:
        raise InputError("workspace.configurations", f"the configurations have {Q.shape[1]} "
                         f"values, the robot has {sum(moving)} joints")
    if np.any(Q[:, ~np.array(moving)] != 0):
        raise InputError("workspace.configurations", "the geometric contributors' columns "
                         "must be 0: they are held at their nominal values")
    return workspace
