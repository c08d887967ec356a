"""Direct error analysis (paper section III): joint tolerances -> worst task-space error.

For each envelope: its largest utilisation (error / allowed; 1.0 is the boundary) over the
sampled configurations, where it peaks, and which component limits it.
"""

from dataclasses import dataclass

import numpy as np

from .envelopes import ROW_NAMES, Envelope, Semantics
from .robot import Robot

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


def jacobians(robot: Robot, Q: np.ndarray, envelopes: list[Envelope]) -> dict[str, np.ndarray]:
    """The (M, 6, N) Jacobians in each frame the envelopes need, computed once per frame."""
    return {frame: robot.jacobian(Q, frame) for frame in sorted({e.frame for e in envelopes})}


def direct_analysis(robot: Robot, Q: np.ndarray, envelopes: list[Envelope], t,
                    semantics: Semantics = "worst-case") -> list[EnvelopeResult]:
    """Worst utilisation of every envelope over the configurations Q (M, N) for tolerances t."""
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
