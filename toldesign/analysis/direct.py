"""Direct error analysis (paper section III): joint tolerances -> worst task-space error.

For each envelope: its largest utilisation (error / allowed; 1.0 is the boundary) over the
sampled configurations, where it peaks, which component limits it, and how much of that
worst error each contributor (joint or geometric) gives (`contributions`); when asked, also
each contributor's median and largest share over the workspace (`workspace_contributions`).
"""

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..kinematics.robot import Robot
from ..kinematics.workspace import IN_MEMORY
from ..model.envelopes import ROW_NAMES, Envelope
from ..model.semantics import Semantics, as_semantics
from .contributions import Contributions, contributions
from .workspace_contributions import WorkspaceShares, workspace_shares

if TYPE_CHECKING:
    from ..model.problem import Problem

__all__ = ["PASS_SLACK", "Analysis", "EnvelopeResult", "analyze_problem", "attributed",
           "direct_analysis", "jacobians", "peak"]

PASS_SLACK = 1e-9  # relative: a utilisation of 1 + 1e-9 is on the boundary, not over it


@dataclass(frozen=True)
class EnvelopeResult:
    index: int
    envelope: Envelope
    utilisation: float
    configuration_index: int
    configuration: np.ndarray
    row: str | None  # the limiting component; None for a Euclidean envelope
    error: float  # the largest error, SI (m or rad)
    allowed: float  # its allowed value, SI
    # each contributor's share of `error`: set by `attributed`, which every analysis
    # applies (None only for a bare `peak`)
    contributions: Contributions | None = None
    # the shares' median and largest over the workspace: only when asked for
    # (`direct_analysis(..., contributions=True)`), None otherwise
    workspace: WorkspaceShares | None = None

    @property
    def passed(self) -> bool:
        return self.utilisation <= 1.0 + PASS_SLACK

    def to_dict(self) -> dict:
        shares = self.contributions.to_dict() if self.contributions is not None else {}
        if self.workspace is not None:
            shares.update(self.workspace.to_dict())
        return {"index": self.index, "type": self.envelope.kind, "label": self.envelope.label,
                "utilisation": self.utilisation, "passed": self.passed,
                "worst_configuration": self.configuration.tolist(),
                "worst_configuration_index": self.configuration_index,
                "limiting_row": self.row, "error": self.error, "allowed": self.allowed,
                **shares}


@dataclass(frozen=True)
class Analysis:
    """A problem's direct analysis: tolerances t, and each envelope's worst over the
    workspace."""

    problem: "Problem"
    semantics: Semantics
    tolerances: np.ndarray  # (N,) SI
    envelopes: list[EnvelopeResult]

    @property
    def passed(self) -> bool:
        """Every envelope holds (utilisation <= 1 + PASS_SLACK)."""
        return all(e.passed for e in self.envelopes)

    def to_dict(self) -> dict:
        p = self.problem
        return {"problem": p.name, "semantics": str(self.semantics), "configurations": p.size,
                "tolerances": dict(zip(p.robot.joint_names, self.tolerances.tolist(),
                                       strict=True)),
                "envelopes": [_located(p, e.to_dict(), e.configuration_index)
                              for e in self.envelopes]}


def _located(problem, entry: dict, index: int) -> dict:
    """A task workspace's entry with the worst configuration's pose, branch and task
    coordinates (`Problem.locate`)."""
    where = problem.locate(index)
    return entry if where is None else {**entry, "worst_pose": where}


def jacobians(robot: Robot, Q: np.ndarray, envelopes: list[Envelope]) -> dict[str, np.ndarray]:
    """The (M, 6, N) Jacobians in each frame the envelopes need, computed once per frame.

    A Jacobian that is not finite (links of 1e308 m overflow the forward kinematics) is
    refused: every answer computed from it would be nan or inf."""
    out = {frame: robot.jacobian(Q, frame) for frame in sorted({e.frame for e in envelopes})}
    for J in out.values():
        with np.errstate(over="ignore", invalid="ignore"):
            if np.isfinite(J.sum()):  # one pass, no temporary: the common case
                continue
        bad = ~np.isfinite(J).all(axis=(1, 2))
        if bad.any():
            m = int(np.argmax(bad))
            raise InputError("robot", f"its Jacobian is not finite at configuration {m} "
                                      f"({np.asarray(Q)[m].tolist()}): the chain's lengths "
                                      "or offsets overflow double precision (keep them below "
                                      "about 1e150 m)")
    return out


def analyze_problem(problem: "Problem", t: np.ndarray, semantics: Semantics,
                    progress=None, contributions: bool = False) -> Analysis:
    """The direct analysis of tolerances t (N,) over the problem's workspace, streamed in
    bounded memory (with `progress(stage, done, total)`) when it is too large to hold;
    with `contributions`, also the shares' median and largest over the workspace (which
    need every configuration's shares at once: a workspace held in memory)."""
    if problem.streamed and contributions:
        raise InputError("samples", f"the contributions over the workspace need its "
                         f"{problem.size:,} configurations held at once (at most "
                         f"{IN_MEMORY:,}); ask for fewer samples")
    if problem.streamed:
        from .streaming import direct_streaming

        peaks = direct_streaming(problem.robot, problem.sampler, problem.envelopes, t,
                                 semantics, progress)
        results = attributed(problem.robot, peaks, t, semantics)
    else:
        results = direct_analysis(problem.robot, problem.configurations, problem.envelopes, t,
                                  semantics, contributions)
    return Analysis(problem, semantics, t, results)


def direct_analysis(robot: Robot, Q: np.ndarray, envelopes: list[Envelope], t,
                    semantics: Semantics | str = "worst-case",
                    contributions: bool = False) -> list[EnvelopeResult]:
    """Worst utilisation of every envelope over the configurations Q (M, N) for tolerances t.

    For envelope rows A (the Jacobian's, divided by their limits) the utilisation at one
    configuration is, in the exact worst case, ``max_i sum_j |A_ij| t_j`` per component and
    ``max_s ||A diag(s) t||`` over sign vectors s for a Euclidean envelope; see
    `model.semantics` for the others. 1.0 is the boundary.

    Parameters
    ----------
    robot, Q, envelopes
        The robot, (M, N) configurations as an ndarray in m / rad, the envelopes.
    t : array_like
        (N,) joint tolerances >= 0, m / rad (not checked here; `Problem.analyze` checks).
    semantics : Semantics or str, default "worst-case"
    contributions : bool, default False
        Also each contributor's share at every configuration, summarised per envelope as
        its median and largest (``.workspace``, see `workspace_contributions`); the
        Jacobians are the analysis's own, the shares one vectorised pass per envelope.

    Returns
    -------
    list of EnvelopeResult
        Per envelope ``.utilisation``, where it peaks (``.configuration_index``), the
        limiting ``.row`` (None if Euclidean), ``.error`` and ``.allowed`` (SI), ``.passed``,
        and ``.contributions``: each contributor's share of ``.error`` there (joints' and
        geometry's: ``.contributions.joints``, ``.geometry``).

    Examples
    --------
    The 2R arm folded back, q = (0, pi): the base-frame dy row is (l1 + l2 cos q2, l2 cos q2)
    = (0.1, -0.3) m; per mrad against 1 mm, |0.1| + |-0.3| worst case, |0.1 - 0.3| paper:

    >>> import numpy as np
    >>> from toldesign import load_problem, prism
    >>> robot, Q = load_problem("planar2r").robot, np.array([[0.0, np.pi]])
    >>> box = [prism("1 mm", frame="base")]
    >>> [(round(r.utilisation, 6), r.row) for s in ("worst-case", "paper")
    ...  for r in direct_analysis(robot, Q, box, [1e-3, 1e-3], s)]
    [(0.4, 'dy'), (0.2, 'dy')]

    Of the worst case's 0.4, q1 gives 0.1 and q2 0.3; of the paper's 0.1 - 0.3, q2 gives
    more than all of it (their errors cancel):

    >>> [r.contributions.shares.round(6).tolist() for s in ("worst-case", "paper")
    ...  for r in direct_analysis(robot, Q, box, [1e-3, 1e-3], s)]
    [[0.25, 0.75], [-0.5, 1.5]]

    Table I's k = 1 on the paper's robot, 500 samples (README: 1.0630, FAIL):

    >>> p = load_problem("benhabib1987")
    >>> t = [0.57e-3] * 3 + [0.57e-3] * 3  # Table I's k = 1, as printed
    >>> round(direct_analysis(p.robot, p.configurations, p.envelopes, t)[0].utilisation, 4)
    1.063
    """
    t = np.asarray(t, dtype=float)
    if t.shape != (robot.dof,) or not np.all(np.isfinite(t)) or np.any(t < 0):
        raise InputError("tolerances", f"need {robot.dof} finite tolerances >= 0, one per "
                                       f"joint; got {t.tolist()}")
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    J = jacobians(robot, Q, envelopes)
    results = []
    for i, envelope in enumerate(envelopes):
        values, rows = envelope.utilisation(envelope.scaled_rows(J[envelope.frame]), t, semantics)
        m = int(np.argmax(values))
        results.append(peak(i, envelope, float(values[m]), int(rows[m]), m, Q[m].copy()))
    results = attributed(robot, results, t, semantics)
    if not contributions:
        return results
    semantics = as_semantics(semantics)
    names = tuple(robot.joint_names)
    return [replace(r, workspace=workspace_shares(r.envelope, r.envelope.scaled_rows(
        J[r.envelope.frame]), t, semantics, names, r.contributions.shares)) for r in results]


def attributed(robot: Robot, results: list[EnvelopeResult], t: np.ndarray,
               semantics: Semantics | str) -> list[EnvelopeResult]:
    """The results with each contributor's share of their error at their worst
    configuration, on the row they report (`contributions.shares`).

    A share needs the Jacobian at that one configuration only: it is evaluated there, so
    that an analysis in memory and a streamed one (which holds no Jacobians) take the same
    path."""
    Q = np.array([r.configuration for r in results]).reshape(len(results), robot.dof)
    J = jacobians(robot, Q, [r.envelope for r in results])
    out = []
    for k, r in enumerate(results):
        e = r.envelope
        row = None if e.euclidean else e.row_names.index(r.row)
        A = e.scaled_rows(J[e.frame][k:k + 1])[0]
        out.append(replace(r, contributions=contributions(robot, e, A, t, semantics, row)))
    return out


def peak(index: int, envelope: Envelope, utilisation: float, row: int, configuration_index: int,
         configuration: np.ndarray) -> EnvelopeResult:
    """An envelope's peak, with its limiting component named and its error in SI."""
    allowed = float(envelope.limits[0] if envelope.euclidean else envelope.limits[row])
    return EnvelopeResult(
        index=index, envelope=envelope, utilisation=utilisation,
        configuration_index=configuration_index, configuration=configuration,
        row=None if envelope.euclidean else ROW_NAMES[envelope.rows[row]],
        error=utilisation * allowed, allowed=allowed)
