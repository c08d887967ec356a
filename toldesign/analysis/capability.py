"""Yield and process capability of given tolerances, as the stack-up tools show them.

The joint errors are random, dq_j = mu_j + sigma_j X_j (`model.joint_errors`: normal or
uniform, sigma_j = t_j / z_t by default, mu_j = shift_j t_j). For each envelope, and for all
of them at once, four answers side by side:

- worst case: the largest linearised utilisation over a box of joint errors
  (`analysis.error_box`): for uniform errors the box they are drawn from, mu +- sqrt(3) sigma
  (inside if <= 1: at every draw); for normal ones, which are unbounded, the tolerances
  |dq_j| <= t_j (`max_i sum_j |A_ij| t_j` or `max_s ||A diag(s) t||`);
- RSS, normal theory (linearised): a component's error e_i = A_i dq is normal with mean
  m_i = A_i mu and standard deviation s_i = ||A_i * sigma|| (A: rows / limits, so the limit
  is 1), inside with probability P_i = 1 - Phi(-(1 - m_i) / s_i) - Phi(-(1 + m_i) / s_i); a
  per-component envelope is taken as the product of its rows' P_i (with no mean shift a
  lower bound, by Sidak's inequality), a Euclidean one by the two-moment chi-square of
  ||e||^2 (E = tr S + |m|^2, V = 2 tr S^2 + 4 m^T S m, S = A diag(sigma^2) A^T:
  ||e||^2 ~ a chi2_k with a = V / 2E, k = 2 E^2 / V; exact for isotropic S and m = 0), all at
  once by Bonferroni's 1 - sum_e (1 - P_e); each averaged over the workspace samples;
- linearised Monte Carlo: the same draws through e = J(q) dq;
- nonlinear Monte Carlo: configurations q drawn uniformly from the workspace samples, joint
  errors dq from the distribution, the real error of fk(q + dq) against fk(q) measured as
  `validate` measures it (`nonlinear_utilisation`); inside if the utilisation is <= 1.

Each Monte Carlo yield Y has a Wilson 95 % interval, and defects per million
DPM = 1e6 (1 - Y) with the interval 1e6 (1 - high), 1e6 (1 - low). The draw count is chosen
to reach the stated precision: batches of BATCH draws until every yield's half-width
(high - low) / 2 is at most `precision` (and, if `relative_precision` r is given, at most
r (1 - Y): a relative precision on DPM), or `max_draws` is reached (`reached` says which).

With zero defects seen, a relative precision on DPM cannot be met (it asks for a
half-width of 0): the note says so and gives the DPM's upper bound instead.

Capability of a per-component row i at a configuration, c the row's half-width (1 once
scaled): Cp = c / (3 s_i), Cpk = (c - |m_i|) / (3 s_i); reported at the worst
configuration (least Cpk), with the signed mean error m_i c there (which way the process is
off centre), and as the 5th percentile and median over the workspace samples (sample
quantiles, method "inverted_cdf": values that occur). Euclidean envelopes have none.
"""

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.special import gammainc, ndtr

from ..errors import InputError
from ..kinematics.robot import Robot
from ..model.envelopes import ROW_NAMES, Envelope
from ..model.joint_errors import JointErrors
from .direct import PASS_SLACK, jacobians
from .error_box import ErrorBox, error_box
from .statistics import Yield, wilson
from .validate import RESOLUTION, ROUNDING, nonlinear_utilisation

if TYPE_CHECKING:
    from ..model.problem import Problem

__all__ = ["BATCH", "MAX_DRAWS", "Capability", "EnvelopeCapability", "RowCapability",
           "Spread", "YieldEstimate", "capability", "capability_problem"]

BATCH = 10_000  # draws per batch: two fk calls of 10,000 configurations, ~15 ms for 6 joints
MAX_DRAWS = 1_000_000  # the default cap: ~2 s for 6 joints and one envelope
DRAW_LIMIT = 100_000_000  # the largest cap accepted (~3 min)


@dataclass(frozen=True)
class YieldEstimate:
    """One envelope's (or all envelopes') yield, four ways."""

    nonlinear: Yield  # Monte Carlo through fk(q + dq), Wilson 95 %
    linear: Yield  # Monte Carlo through J(q) dq, the same draws
    rss: float  # normal theory, linearised, averaged over the workspace samples
    worst_case: float  # largest linearised utilisation over the `ErrorBox`

    @property
    def worst_case_inside(self) -> bool:
        return self.worst_case <= 1 + PASS_SLACK

    def to_dict(self) -> dict:
        return {"nonlinear": _yield_dict(self.nonlinear), "linear": _yield_dict(self.linear),
                "rss": self.rss, "rss_dpm": 1e6 * (1 - self.rss),
                "worst_case": self.worst_case, "worst_case_inside": self.worst_case_inside}


@dataclass(frozen=True)
class Spread:
    """An index over the workspace samples: least, 5th percentile, median."""

    worst: float
    p5: float
    median: float

    @classmethod
    def of(cls, values: np.ndarray) -> "Spread":
        return cls(float(values.min()), *(float(np.quantile(values, q, method="inverted_cdf"))
                                          for q in (0.05, 0.5)))

    def to_dict(self) -> dict:
        return {k: _finite(v) for k, v in (("worst", self.worst), ("p5", self.p5),
                                           ("median", self.median))}


@dataclass(frozen=True)
class RowCapability:
    """Cp and Cpk of one per-component row; inf where the row sees no spread."""

    component: str  # dx .. rz
    cp: Spread
    cpk: Spread
    worst_configuration: int  # where Cpk is least
    cp_at_worst: float  # Cp there
    mean_error_at_worst: float  # the signed mean error m_i c there, SI (m or rad)

    def to_dict(self) -> dict:
        return {"component": self.component, "cp": self.cp.to_dict(),
                "cpk": self.cpk.to_dict(), "worst_configuration_index": self.worst_configuration,
                "cp_at_worst": _finite(self.cp_at_worst),
                "mean_error_at_worst": self.mean_error_at_worst}


@dataclass(frozen=True)
class EnvelopeCapability:
    index: int
    envelope: Envelope
    estimate: YieldEstimate
    rows: tuple[RowCapability, ...]  # per-component envelopes only

    def to_dict(self) -> dict:
        return {"index": self.index, "type": self.envelope.kind, "label": self.envelope.label,
                **self.estimate.to_dict(), "rows": [r.to_dict() for r in self.rows]}


@dataclass(frozen=True)
class Capability:
    """A problem's yield analysis of tolerances t: per envelope and all at once."""

    problem: "Problem"
    tolerances: np.ndarray  # (N,) SI
    mean: np.ndarray  # (N,) mu, SI
    sigma: np.ndarray  # (N,) SI
    distribution: str
    precision: float
    relative_precision: float | None
    max_draws: int
    seed: int
    draws: int  # drawn per yield (all yields share the draws)
    reached: bool  # every interval met the precision; False: max_draws stopped it
    envelopes: list[EnvelopeCapability]
    overall: YieldEstimate  # every envelope at once
    box: ErrorBox  # what the worst case is over

    @property
    def notes(self) -> list[str]:
        """Why the draws stopped short of the precision: the cap, or (asked a precision
        relative to DPM) no defect seen, which no number of draws can make relative."""
        if self.reached:
            return []
        estimates = [e.estimate for e in self.envelopes] + [self.overall]
        yields = [y for e in estimates for y in (e.nonlinear, e.linear)]
        short = [y for y in yields if not _precise(y, self.precision, self.relative_precision)]
        flawless = [y for y in short if y.fraction == 1 and (y.high - y.low) / 2 <= self.precision]
        notes = []
        if flawless:
            bound = max(1e6 * (1 - y.low) for y in flawless)
            notes.append(f"no defect was seen in {self.draws:,} draws, so a precision relative "
                         f"to DPM cannot be met (more draws only lower the bound): DPM < "
                         f"{bound:.3g} (95 %)")
        if len(flawless) < len(short):
            notes.append(f"the cap of {self.max_draws:,} draws stopped the Monte Carlo before "
                         f"every interval reached the precision asked (raise --max-draws)")
        return notes

    def to_dict(self) -> dict:
        names = self.problem.robot.joint_names
        return {"problem": self.problem.name, "configurations": len(self.problem.configurations),
                "distribution": self.distribution,
                "tolerances": dict(zip(names, self.tolerances.tolist(), strict=True)),
                "mean": dict(zip(names, self.mean.tolist(), strict=True)),
                "sigma": dict(zip(names, self.sigma.tolist(), strict=True)),
                "confidence": 0.95, "precision": self.precision,
                "relative_precision": self.relative_precision, "max_draws": self.max_draws,
                "seed": self.seed, "draws": self.draws, "reached": self.reached,
                "worst_case_box": self.box.to_dict(names),
                "overall": self.overall.to_dict(),
                "envelopes": [e.to_dict() for e in self.envelopes]}


def capability_problem(problem: "Problem", t: np.ndarray, precision: float = 1e-3,
                       relative_precision: float | None = None, max_draws: int = MAX_DRAWS,
                       seed: int = 0) -> Capability:
    """`capability` over the problem's configurations (held in memory) with its
    `[allocation.statistical]` joint errors."""
    from ..kinematics.workspace import IN_MEMORY

    if problem.streamed:
        raise InputError("samples", f"a yield analysis holds its configurations: at most "
                                    f"{IN_MEMORY:,}")
    allocation = problem.allocation
    errors = allocation.joint_errors or JointErrors.defaults(allocation.statistical,
                                                             problem.robot.dof)
    mu, sigma = errors.moments(t, problem.robot.joint_names)
    envelopes, overall, draws, reached = capability(
        problem.robot, problem.configurations, problem.envelopes, t, errors, precision,
        relative_precision, max_draws, seed)
    return Capability(problem, t, mu, sigma, errors.distribution, precision,
                      relative_precision, max_draws, seed, draws, reached, envelopes, overall,
                      error_box(errors.distribution, t, mu, sigma))


def capability(robot: Robot, Q, envelopes: list[Envelope], t, errors: JointErrors,
               precision: float = 1e-3, relative_precision: float | None = None,
               max_draws: int = MAX_DRAWS, seed: int = 0):
    """Yields (worst case, RSS, linearised and nonlinear Monte Carlo) and Cp/Cpk of
    tolerances t under the joint errors `errors`, over the configurations Q (M, N).

    Parameters
    ----------
    robot, Q, envelopes
        The robot, (M, N) configurations in m / rad, the envelopes.
    t : array_like
        (N,) joint tolerances >= 0, m / rad (checked by `Problem.tolerances`).
    errors : JointErrors
        The distribution, sigmas and mean shifts (`model.joint_errors`).
    precision : float, default 1e-3
        The largest half-width of a Wilson 95 % interval of a yield, in (0, 0.5].
    relative_precision : float, optional
        Also at most this fraction of DPM, in (0, 1].
    max_draws : int, default MAX_DRAWS
        The cap, BATCH to DRAW_LIMIT.
    seed : int, default 0
        numpy ``default_rng(seed)``: configurations and joint errors, batch after batch.

    Returns
    -------
    (list of EnvelopeCapability, YieldEstimate of all at once, draws, reached)

    Raises
    ------
    InputError
        A precision, cap or seed out of range; an envelope too small for fk(q + dq) - fk(q)
        to resolve in double precision.
    """
    _check(precision, relative_precision, max_draws, seed)
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    t = np.asarray(t, dtype=float)
    mu, sigma = errors.moments(t, robot.joint_names)
    _resolvable(robot, Q, envelopes)
    J = jacobians(robot, Q, envelopes)
    A = [e.scaled_rows(J[e.frame]) for e in envelopes]
    inside, draws, reached = _monte_carlo(robot, Q, envelopes, A, errors, mu, sigma,
                                          precision, relative_precision, max_draws,
                                          np.random.default_rng(seed))
    rss = [_rss(e, a, mu, sigma) for e, a in zip(envelopes, A, strict=True)]
    box = error_box(errors.distribution, t, mu, sigma)
    worst = [box.utilisation(e, a) for e, a in zip(envelopes, A, strict=True)]
    results = []
    for i, (envelope, a) in enumerate(zip(envelopes, A, strict=True)):
        estimate = YieldEstimate(_yield(int(inside[0, i]), draws),
                                 _yield(int(inside[1, i]), draws), float(rss[i].mean()),
                                 float(worst[i].max()))
        rows = () if envelope.euclidean else _row_capabilities(envelope, a, mu, sigma)
        results.append(EnvelopeCapability(i, envelope, estimate, rows))
    bonferroni = np.maximum(0.0, 1 - np.sum([1 - p for p in rss], axis=0))
    overall = YieldEstimate(_yield(int(inside[0, -1]), draws), _yield(int(inside[1, -1]), draws),
                            float(bonferroni.mean()), float(np.max([w.max() for w in worst])))
    return results, overall, draws, reached


def _monte_carlo(robot, Q, envelopes, A, errors, mu, sigma, precision, relative, max_draws,
                 rng):
    """Counts inside, (2, E + 1): nonlinear and linearised, per envelope and all at once;
    the draws; whether every interval reached the precision before the cap."""
    inside = np.zeros((2, len(envelopes) + 1), dtype=np.int64)
    draws = 0
    while True:
        count = min(BATCH, max_draws - draws)
        picks = rng.integers(0, len(Q), count)
        dq = errors.draw(mu, sigma, count, rng)
        nonlinear = nonlinear_utilisation(robot, Q[picks], dq[:, None, :], envelopes)
        ok = np.empty((2, len(envelopes), count), dtype=bool)
        for i, (envelope, a) in enumerate(zip(envelopes, A, strict=True)):
            ok[0, i] = nonlinear[i][:, 0] <= 1
            e = np.einsum("krn,kn->kr", a[picks], dq)
            ok[1, i] = (np.linalg.norm(e, axis=1) if envelope.euclidean
                        else np.abs(e).max(axis=1)) <= 1
        inside[:, :-1] += ok.sum(axis=2)
        inside[:, -1] += ok.all(axis=1).sum(axis=1)
        draws += count
        if all(_precise(_yield(int(k), draws), precision, relative) for k in inside.ravel()):
            return inside, draws, True
        if draws >= max_draws:
            return inside, draws, False


def _yield(inside: int, draws: int) -> Yield:
    """The Wilson 95 % interval, its ends rounded into [0, 1]."""
    y = wilson(inside, draws)
    return Yield(y.fraction, max(0.0, y.low), min(1.0, y.high), draws)


def _precise(y: Yield, precision: float, relative: float | None) -> bool:
    half = (y.high - y.low) / 2
    return half <= precision and (relative is None or half <= relative * (1 - y.fraction))


def _rss(envelope: Envelope, A: np.ndarray, mu: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """(M,) the normal-theory probability that the linearised error stays inside."""
    m = A @ mu  # (M, r)
    if not envelope.euclidean:
        s = np.sqrt((A**2) @ sigma**2)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = ndtr(-(1 - m) / s) + ndtr(-(1 + m) / s)
        out = np.where(s > 0, out, (np.abs(m) > 1).astype(float))
        return np.prod(1 - out, axis=1)
    S = np.einsum("mrn,n,msn->mrs", A, sigma**2, A)
    mean = np.trace(S, axis1=1, axis2=2) + np.einsum("mr,mr->m", m, m)
    var = 2 * np.einsum("mrs,msr->m", S, S) + 4 * np.einsum("mr,mrs,ms->m", m, S, m)
    with np.errstate(divide="ignore", invalid="ignore"):
        k, a = 2 * mean**2 / var, var / (2 * mean)
        p = gammainc(k / 2, 1 / (2 * a))  # the chi2_k CDF at 1 / a
    return np.where(var > 0, p, (mean <= 1).astype(float))


def _row_capabilities(envelope: Envelope, A: np.ndarray, mu: np.ndarray,
                      sigma: np.ndarray) -> tuple[RowCapability, ...]:
    """Cp = 1 / (3 s_i), Cpk = (1 - |m_i|) / (3 s_i) per row, on the scaled rows A."""
    m = A @ mu
    s = np.sqrt((A**2) @ sigma**2)
    with np.errstate(divide="ignore", invalid="ignore"):
        cp = np.where(s > 0, 1 / (3 * s), np.inf)
        cpk = np.where(s > 0, (1 - np.abs(m)) / (3 * s),
                       np.where(np.abs(m) <= 1, np.inf, -np.inf))
    out = []
    for i, row in enumerate(envelope.rows):
        worst = int(np.argmin(cpk[:, i]))
        out.append(RowCapability(ROW_NAMES[row], Spread.of(cp[:, i]), Spread.of(cpk[:, i]),
                                 worst, float(cp[worst, i]),
                                 float(m[worst, i] * envelope.limits[i])))
    return tuple(out)


def _resolvable(robot: Robot, Q: np.ndarray, envelopes: list[Envelope]) -> None:
    """Refuse an envelope whose limit is within 1 / RESOLUTION of fk's rounding there: the
    nonlinear Monte Carlo would count rounding, not error (see `analysis.validate`)."""
    reach = float(np.linalg.norm(robot.fk(Q).reshape(len(Q), 4, 4)[:, :3, 3], axis=-1).max())
    for i, e in enumerate(envelopes):
        scale = reach if e.rows[0] < 3 else 1.0
        if ROUNDING * np.finfo(float).eps * scale > RESOLUTION * min(e.limits):
            raise InputError(f"envelopes[{i}]", f"{e.label}: its limit, {min(e.limits):.2g}, "
                             f"is too small for fk(q + dq) - fk(q) to resolve in double "
                             f"precision at a reach of {reach:.3g} m")


def _check(precision, relative, max_draws, seed) -> None:
    if not _number(precision) or not 0 < precision <= 0.5:
        raise InputError("precision", f"a half-width of the yield's interval, in (0, 0.5]; "
                                      f"got {precision!r}")
    if relative is not None and (not _number(relative) or not 0 < relative <= 1):
        raise InputError("relative_precision", f"a fraction of the defects per million, in "
                                               f"(0, 1]; got {relative!r}")
    if (isinstance(max_draws, bool) or not isinstance(max_draws, int)
            or not BATCH <= max_draws <= DRAW_LIMIT):
        raise InputError("max_draws", f"must be an integer from {BATCH:,} to "
                                      f"{DRAW_LIMIT:,}; got {max_draws!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError("seed", f"must be an integer >= 0; got {seed!r}")


def _number(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(
        value)


def _finite(value: float) -> float | None:
    """JSON has no infinity: a row with no spread has Cp = inf, given as null."""
    return float(value) if math.isfinite(value) else None


def _yield_dict(y: Yield) -> dict:
    """A Monte Carlo yield with its interval, and the defects per million with theirs."""
    return {"fraction": y.fraction, "low": y.low, "high": y.high, "draws": y.draws,
            "dpm": 1e6 * (1 - y.fraction), "dpm_low": 1e6 * (1 - y.high),
            "dpm_high": 1e6 * (1 - y.low)}
