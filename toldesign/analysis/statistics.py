"""Yield of a statistical allocation: predicted, and measured by Monte Carlo.

Under `Statistical` semantics a component's linearised error at any configuration has
standard deviation at most 1 / z_e of its limit, so with normal joint errors each component
stays inside with probability at least 2 Phi(z_e) - 1 = erf(z_e / sqrt 2) (with uniform
errors the sum is only close to normal). A Euclidean envelope bounds E ||e||^2 by
R^2 / z_e^2; all that guarantees is Markov's 1 - 1 / z_e^2 (two isotropic components give
1 - exp(-z_e^2), less than 2 Phi(z_e) - 1 for z_e < 1.2). The Monte Carlo draws joint
errors from the stated distribution at sampled configurations and counts how often every
envelope holds at once, with Wilson 95 % intervals.
"""

import math
from dataclasses import dataclass

import numpy as np

from ..kinematics.robot import Robot
from ..model.envelopes import Envelope
from ..model.semantics import Statistical
from .direct import jacobians

__all__ = ["Yield", "YieldReport", "joint_errors", "wilson", "yield_report"]


@dataclass(frozen=True)
class Yield:
    fraction: float
    low: float  # Wilson 95 % interval
    high: float
    draws: int

    def to_dict(self) -> dict:
        return {"fraction": self.fraction, "low": self.low, "high": self.high,
                "draws": self.draws}


@dataclass(frozen=True)
class YieldReport:
    statistical: Statistical
    predicted_component: float  # each per-component limit, everywhere (normal errors)
    predicted_euclidean: float  # each Euclidean limit, everywhere: Markov's bound
    workspace: Yield  # all envelopes at once, configurations drawn from the samples
    worst: Yield  # all envelopes at once, at the configuration of highest utilisation
    worst_configuration: int

    def to_dict(self) -> dict:
        return {"predicted_component": self.predicted_component,
                "predicted_euclidean": self.predicted_euclidean,
                "workspace": self.workspace.to_dict(), "worst": self.worst.to_dict(),
                "worst_configuration": self.worst_configuration}


def yield_report(robot: Robot, Q: np.ndarray, envelopes: list[Envelope], t: np.ndarray,
                 statistical: Statistical, draws: int = 200_000, seed: int = 0) -> YieldReport:
    """Predicted and Monte Carlo yields of tolerances t (SI) under `statistical` errors."""
    rng = np.random.default_rng(seed)
    J = jacobians(robot, Q, envelopes)
    utilisation = np.max([e.utilisation(e.scaled_rows(J[e.frame]), t, statistical)[0]
                          for e in envelopes], axis=0)
    worst = int(np.argmax(utilisation))
    picks = rng.integers(0, len(Q), draws)
    workspace = _count(J, picks, envelopes, t, statistical, rng)
    at_worst = _count(J, np.full(draws, worst), envelopes, t, statistical, rng)
    return YieldReport(statistical, math.erf(statistical.z_e / math.sqrt(2)),
                       max(0.0, 1 - 1 / statistical.z_e**2), workspace, at_worst, worst)


def joint_errors(t: np.ndarray, statistical: Statistical, count: int, rng) -> np.ndarray:
    """(count, N) joint errors drawn from the semantics' distribution."""
    if statistical.distribution == "normal":
        return rng.standard_normal((count, len(t))) * (t / statistical.z_t)
    return rng.uniform(-1.0, 1.0, (count, len(t))) * t


def _count(J, picks, envelopes, t, statistical, rng, chunk: int = 50_000) -> Yield:
    inside = 0
    for start in range(0, len(picks), chunk):
        m = picks[start:start + chunk]
        dq = joint_errors(t, statistical, len(m), rng)
        ok = np.ones(len(m), dtype=bool)
        for envelope in envelopes:
            e = np.einsum("krn,kn->kr", envelope.scaled_rows(J[envelope.frame][m]), dq)
            ok &= (np.linalg.norm(e, axis=1) if envelope.euclidean
                   else np.abs(e).max(axis=1)) <= 1
        inside += int(ok.sum())
    return wilson(inside, len(picks))


def wilson(successes: int, n: int, z: float = 1.959964) -> Yield:
    """The Wilson score interval of a binomial proportion (95 % for z = 1.959964)."""
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return Yield(p, float(centre - half), float(centre + half), n)
