"""Direct error analysis (paper section III): joint tolerances -> worst task-space error.

For each envelope: its largest utilisation (error / allowed; 1.0 is the boundary) over the
sampled configurations, where it peaks, and which component limits it.
"""

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..kinematics.robot import Robot
from ..model.envelopes import ROW_NAMES, Envelope
from ..model.semantics import Semantics

if TYPE_CHECKING:
    from ..model.problem import Problem

__all__ = ["PASS_SLACK", "Analysis", "EnvelopeResult", "analyze_problem", "direct_analysis",
           "jacobians", "peak"]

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

    @property
    def passed(self) -> bool:
        return self.utilisation <= 1.0 + PASS_SLACK

    def to_dict(self) -> dict:
        return {"index": self.index, "type": self.envelope.kind, "label": self.envelope.label,
                "utilisation": self.utilisation, "passed": self.passed,
                "worst_configuration": self.configuration.tolist(),
                "worst_configuration_index": self.configuration_index,
                "limiting_row": self.row, "error": self.error, "allowed": self.allowed}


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
                "envelopes": [e.to_dict() for e in self.envelopes]}


def jacobians(robot: Robot, Q: np.ndarray, envelopes: list[Envelope]) -> dict[str, np.ndarray]:
    """The (M, 6, N) Jacobians in each frame the envelopes need, computed once per frame."""
    return {frame: robot.jacobian(Q, frame) for frame in sorted({e.frame for e in envelopes})}


def analyze_problem(problem: "Problem", t: np.ndarray, semantics: Semantics,
                    progress=None) -> Analysis:
    """The direct analysis of tolerances t (N,) over the problem's workspace, streamed in
    bounded memory (with `progress(stage, done, total)`) when it is too large to hold."""
    if problem.streamed:
        from .streaming import direct_streaming

        results = direct_streaming(problem.robot, problem.sampler, problem.envelopes, t,
                                   semantics, progress)
    else:
        results = direct_analysis(problem.robot, problem.configurations, problem.envelopes, t,
                                  semantics)
    return Analysis(problem, semantics, t, results)


def direct_analysis(robot: Robot, Q: np.ndarray, envelopes: list[Envelope], t,
                    semantics: Semantics | str = "worst-case") -> list[EnvelopeResult]:
    """Worst utilisation of every envelope over the configurations Q (M, N) for tolerances t.

    For envelope rows A (scaled by their limits) the utilisation at one configuration is,
    in the exact worst case, ``max_i sum_j |A_ij| t_j`` per component and
    ``max_s ||A diag(s) t||`` over sign vectors s for a Euclidean envelope; see
    `model.semantics` for the others. 1.0 is the boundary.

    >>> from toldesign import load_problem
    >>> p = load_problem("benhabib1987")
    >>> t = [0.57e-3] * 3 + [0.57e-3] * 3  # Table I's k = 1, as printed
    >>> round(direct_analysis(p.robot, p.configurations, p.envelopes, t)[0].utilisation, 4)
    1.063
    """
    t = np.asarray(t, dtype=float)
    J = jacobians(robot, Q, envelopes)
    results = []
    for i, envelope in enumerate(envelopes):
        values, rows = envelope.utilisation(envelope.scaled_rows(J[envelope.frame]), t, semantics)
        m = int(np.argmax(values))
        results.append(peak(i, envelope, float(values[m]), int(rows[m]), m, Q[m].copy()))
    return results


def peak(index: int, envelope: Envelope, utilisation: float, row: int, configuration_index: int,
         configuration: np.ndarray) -> EnvelopeResult:
    """An envelope's peak, with its limiting component named and its error in SI."""
    allowed = float(envelope.limits[0] if envelope.euclidean else envelope.limits[row])
    return EnvelopeResult(
        index=index, envelope=envelope, utilisation=utilisation,
        configuration_index=configuration_index, configuration=configuration,
        row=None if envelope.euclidean else ROW_NAMES[envelope.rows[row]],
        error=utilisation * allowed, allowed=allowed)
