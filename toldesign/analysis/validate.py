"""Nonlinear validation: an allocation's real errors through the exact kinematics.

Everything else in toldesign is linearised, e = J(q) dq. Here the joint errors go through fk
itself: for each sampled configuration q and joint error dq, the actual pose fk(q + dq) is
compared with the desired fk(q), and each envelope measures the real error:

- position: e = p(q + dq) - p(q) in the base frame, R(q)^T e in the tool frame;
- orientation: the rotation vector (exact matrix log) of R(q)^T R(q + dq) in the tool frame,
  of R(q + dq) R(q)^T in the base frame;
- prism, pyramid, triangle: max over the envelope's rows of |component| / limit (rows 0-2
  position, 3-5 rotation vector); sphere: ||position error|| / radius;
- cone about a tool axis a: the exact tilt of that axis, the angle between R(q) a and
  R(q + dq) a, divided by alpha.

The joint errors tried at each configuration are every sign vertex dq = s * t of the box
|dq_j| <= t_j (joints with t_j = 0 stay exact and add no vertices) and, optionally, uniform
samples inside the box. That is 2**n vertices for n nonzero tolerances, up to MAX_JOINTS;
beyond (up to MAX_SEARCHED), only the vertices worst to first order are tried, for each
envelope at each configuration: with A its scaled rows there, s = sign(A_i) and -s for each
row i of a per-component envelope, and for a Euclidean one the exact linearised worst s
(`model.semantics.worst_vertex`) and -s. The nonlinear worst may then sit at another vertex
(the terms of second order pick it), which `ValidationResult.every_vertex` and
`Validation.notes` say. The linearised worst case over the same configurations is computed
alongside (`Envelope.utilisation`, worst-case semantics, exact at any n), so the two can be
compared.

Double precision bounds what fk(q + dq) - fk(q) can measure: coordinates of size S (the
largest tool-point distance from the base origin over the configurations; 1 for rotations)
round to about ROUNDING * eps * S, which in an envelope of limit c is a utilisation of
`rounding` = ROUNDING * eps * S / c. An envelope whose linearised utilisation is not at
least rounding / RESOLUTION (errors below a million roundings) has no measurable ratio
(`ratio` is nan, and `Validation.notes` says why); if moreover the rounding is more than
RESOLUTION of the limit itself, the nonlinear utilisation is not resolved (a false FAIL
is possible: tolerances of 1e-16 in an envelope of 1e-16), and `validate` refuses the
tolerances.
"""

import itertools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..kinematics.robot import Robot
from ..model.envelopes import AXIS_INDEX, PERPENDICULAR, Envelope
from ..model.semantics import MAX_SEARCH_JOINTS, worst_vertex
from .direct import PASS_SLACK

if TYPE_CHECKING:
    from ..model.problem import Problem

__all__ = ["MAX_JOINTS", "MAX_SEARCHED", "Validation", "ValidationResult", "box_vertices",
           "first_order_vertices", "nonlinear_errors", "nonlinear_utilisation",
           "rotation_vector", "validate", "validate_problem"]

MAX_JOINTS = 16  # 2**16 = 65536 sign vertices per configuration is the most we evaluate
MAX_SEARCHED = MAX_SEARCH_JOINTS  # beyond MAX_JOINTS: the first-order worst vertices, up to 64
EVALUATIONS = 2**17  # fk evaluations per batch: ~2000 configurations x 64 vertices, or a part
# of one configuration's 2**16
SMALL_ANGLE = 1e-4  # below it theta / sin(theta) is its series, 1 + theta^2 / 6 (error ~theta^4)
CONE_AXES = {tuple(3 + i for i in rows): axis for axis, rows in PERPENDICULAR.items()}
# fk's coordinates of size S round to about ROUNDING eps S (measured: 0.5 to 2 eps S)
ROUNDING = 8.0
RESOLUTION = 1e-6  # the relative resolution a ratio (printed to 1e-6) and a verdict need


@dataclass(frozen=True)
class ValidationResult:
    """One envelope: its largest nonlinear utilisation, where, and the linearised one."""

    index: int  # the envelope's position in the list given
    envelope: Envelope
    nonlinear: float  # largest utilisation through the exact kinematics, vertices and samples
    configuration_index: int  # the configuration (row of Q) where it is reached
    dq: np.ndarray  # (N,) the joint error that reaches it, SI
    at_vertex: bool  # dq is a sign vertex s * t; otherwise one of the uniform samples
    vertex_utilisation: float  # largest over the sign vertices only
    uniform_utilisation: float  # largest over the uniform samples only; nan without samples
    linear: float  # largest linearised worst-case utilisation on the same configurations
    linear_configuration_index: int
    rounding: float = 0.0  # fk's rounding of the errors, as a utilisation of this envelope
    vertices: int = 1  # sign vertices tried per configuration
    every_vertex: bool = True  # all 2**n of them; else the first-order worst ones only

    @property
    def resolved(self) -> bool:
        """The envelope sees linearised errors of at least a million roundings of fk."""
        return self.linear > 0 and self.rounding <= RESOLUTION * self.linear

    @property
    def ratio(self) -> float:
        """nonlinear / linear; nan when the envelope sees no linearised error, or errors too
        small for double precision to resolve (see `resolved`)."""
        return self.nonlinear / self.linear if self.resolved else math.nan

    @property
    def passed(self) -> bool:
        return self.nonlinear <= 1 + PASS_SLACK

    def to_dict(self, Q: np.ndarray) -> dict:
        """SI; `Q` the configurations validated, to name the worst one."""
        return {"index": self.index, "type": self.envelope.kind, "label": self.envelope.label,
                "nonlinear": self.nonlinear, "linear": self.linear,
                "ratio": None if np.isnan(self.ratio) else self.ratio, "passed": self.passed,
                "worst_configuration_index": self.configuration_index,
                "worst_configuration": Q[self.configuration_index].tolist(),
                "worst_dq": self.dq.tolist(), "at_vertex": self.at_vertex}


@dataclass(frozen=True)
class Validation:
    """A problem's nonlinear validation of tolerances t: every envelope's worst, both ways."""

    problem: "Problem"
    tolerances: np.ndarray
    uniform_samples: int
    seed: int
    envelopes: list[ValidationResult]

    @property
    def passed(self) -> bool:
        return all(e.passed for e in self.envelopes)

    @property
    def notes(self) -> list[str]:
        """Which sign vertices were tried, when not all of them; why an envelope's ratio is
        not given, when its errors are too small to resolve."""
        searched = [_first_order_note(self.envelopes[0])] if (
            self.envelopes and not self.envelopes[0].every_vertex) else []
        return searched + ["the tolerances are " + _unresolved(e, "its ratio is not given")
                           for e in self.envelopes if e.linear > 0 and not e.resolved]

    def to_dict(self) -> dict:
        p = self.problem
        Q = p.configurations
        return {"problem": p.name, "configurations": len(Q),
                "uniform_samples": self.uniform_samples, "seed": self.seed,
                "tolerances": dict(zip(p.robot.joint_names, self.tolerances.tolist(),
                                       strict=True)),
                "envelopes": [e.to_dict(Q) for e in self.envelopes]}


def validate_problem(problem: "Problem", t: np.ndarray, uniform_samples: int = 0,
                     seed: int = 0) -> Validation:
    """`validate` over the problem's configurations, which must be held in memory."""
    from ..kinematics.workspace import IN_MEMORY

    if problem.streamed:
        raise InputError("samples", f"validate holds its configurations: at most "
                                    f"{IN_MEMORY:,}")
    results = validate(problem.robot, problem.configurations, problem.envelopes, t,
                       uniform_samples, seed)
    return Validation(problem, t, uniform_samples, seed, results)


def validate(robot: Robot, Q, envelopes: list[Envelope], t, uniform_samples: int = 0,
             seed: int = 0, chunk: int | None = None) -> list[ValidationResult]:
    """Worst nonlinear and linearised utilisation of every envelope over the configurations Q.

    The nonlinear error of a joint error dq at q is measured on fk(q + dq) against fk(q):
    the position difference (tool or base frame) and the rotation vector log(R(q)^T
    R(q + dq)) (a cone: the exact tilt of its axis); the linearised one is the exact worst
    case of J(q) dq over the box.

    Parameters
    ----------
    robot, Q, envelopes
        The robot, (M, N) configurations in m / rad, the envelopes.
    t : array_like
        (N,) joint tolerances >= 0, m / rad. Up to MAX_JOINTS = 16 nonzero, every one of
        the 2**n sign vertices is tried; beyond, up to MAX_SEARCHED = 64, the first-order
        worst vertices of each envelope (`first_order_vertices`).
    uniform_samples, seed : int, default 0
        Uniform draws in the box per configuration, besides the sign vertices: numpy
        ``default_rng(seed)``, configuration by configuration (independent of `chunk`).
    chunk : int, optional
        Configurations per batch; by default about 2**17 fk evaluations' worth.

    Returns
    -------
    list of ValidationResult
        Per envelope ``.nonlinear``, ``.linear``, ``.ratio``, the worst ``.dq``, ``.passed``,
        and which vertices were tried (``.vertices`` per configuration, ``.every_vertex``).

    Raises
    ------
    InputError
        Bad or more than MAX_SEARCHED nonzero tolerances, negative `uniform_samples`,
        `chunk` < 1.

    Examples
    --------
    The 2R arm stretched out, dq = (d, d): the tool point moves from (0.7, 0) to
    l1 (cos d, sin d) + l2 (cos 2d, sin 2d); linearised, by (l1 + 2 l2) d.

    >>> import numpy as np
    >>> from toldesign import load_problem, sphere
    >>> robot, d = load_problem("planar2r").robot, 1e-3
    >>> (r,) = validate(robot, np.zeros((1, 2)), [sphere("1 mm")], [d, d])
    >>> exact = np.hypot(0.4 * np.cos(d) + 0.3 * np.cos(2 * d) - 0.7,
    ...                  0.4 * np.sin(d) + 0.3 * np.sin(2 * d)) / 1e-3
    >>> round(r.nonlinear, 9), round(float(exact), 9), round(r.linear, 9)
    (0.999999853, 0.999999853, 1.0)
    """
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    t = np.asarray(t, dtype=float)
    if t.shape != (robot.dof,) or not np.all(np.isfinite(t)) or np.any(t < 0):
        raise InputError("tolerances", f"need {robot.dof} finite tolerances >= 0, got {t}")
    if uniform_samples < 0:
        raise InputError("uniform_samples", "cannot be negative")
    nonzero = int(np.count_nonzero(t))
    if nonzero > MAX_SEARCHED:
        raise InputError("tolerances", f"{nonzero} joints with nonzero tolerance; validate "
                                       f"takes at most {MAX_SEARCHED}")
    every = nonzero <= MAX_JOINTS
    vertices = box_vertices(t) if every else None
    count = len(vertices) if every else sum(2 if e.euclidean else 2 * len(e.rows)
                                            for e in envelopes)
    if chunk is None:
        chunk = max(1, EVALUATIONS // (count + uniform_samples))
    elif chunk < 1:
        raise InputError("chunk", "must be at least one configuration")
    rng = np.random.default_rng(seed)
    frames = sorted({e.frame for e in envelopes})
    trackers = [_Tracker() for _ in envelopes]
    reach = 0.0  # the largest tool-point distance from the base origin: fk's rounding scale
    for start in range(0, len(Q), chunk):
        block = Q[start:start + chunk]
        uniform = t * rng.uniform(-1.0, 1.0, (len(block), uniform_samples, robot.dof))
        J = {frame: robot.jacobian(block, frame) for frame in frames}
        A = [envelope.scaled_rows(J[envelope.frame]) for envelope in envelopes]
        for envelope, tracker, rows in zip(envelopes, trackers, A, strict=True):
            tracker.update_linear(start, envelope.utilisation(rows, t, "worst-case")[0])
        tried = vertices if every else first_order_vertices(envelopes, A, t)
        width = max(1, EVALUATIONS // len(block))  # a batch's fk evaluations, at most ~that
        for lo in range(0, count + uniform_samples, width):
            dQ = _perturbations(tried, uniform, lo, lo + width)
            values, desired = _measure(robot, block, dQ, envelopes)
            reach = max(reach, float(np.linalg.norm(desired[:, :3, 3], axis=-1).max(initial=0.0)))
            for tracker, value in zip(trackers, values, strict=True):
                tracker.update(start, lo, value, count, dQ)
    results = [tracker.result(i, envelope, _rounding(envelope, reach), count, every)
               for i, (envelope, tracker) in enumerate(zip(envelopes, trackers, strict=True))]
    for r in results:
        if not r.resolved and max(r.linear, r.nonlinear) > 0 and r.rounding > RESOLUTION:
            raise InputError("tolerances", _unresolved(r, "validating them would measure "
                                                          "rounding, not error"))
    return results


def first_order_vertices(envelopes: list[Envelope], A: list[np.ndarray], t) -> np.ndarray:
    """The sign vertices worst to first order at each configuration: (M, K, N) joint errors.

    For each envelope with scaled rows A (M, r, N) at the configurations: per component, for
    each row i, dq = s * t and -s * t with s = sign(A_i) (+1 where A_ij = 0), where the
    linearised |A_i dq| = sum_j |A_ij| t_j peaks; Euclidean, the exact linearised worst
    s = argmax ||A diag(s) t|| (`worst_vertex`) and -s. K = sum of 2 r (per component) and
    2 (Euclidean) over the envelopes; every envelope is measured at all of them."""
    t = np.asarray(t, dtype=float)
    signs = []
    for envelope, rows in zip(envelopes, A, strict=True):
        if envelope.euclidean:
            signs.append(worst_vertex(rows, t)[1][:, None])
        else:
            signs.append(np.where(rows >= 0, 1.0, -1.0))
    s = np.concatenate(signs, axis=1) if signs else np.zeros((0, 0, len(t)))
    return np.concatenate([s, -s], axis=1) * t


def _perturbations(vertices: np.ndarray, uniform: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """Joint errors lo..hi of each configuration of a batch, (m, <= hi - lo, N): the vertices
    ((K, N) shared or (m, K, N) each) first, then the uniform draws (m, U, N)."""
    m, _, N = uniform.shape
    K = vertices.shape[-2]
    parts = []
    if lo < K:
        parts.append(np.broadcast_to(vertices[..., lo:hi, :], (m, min(hi, K) - lo, N)))
    if hi > K:
        parts.append(uniform[:, max(lo - K, 0):hi - K])
    return np.concatenate(parts, axis=1)


def _first_order_note(r: ValidationResult) -> str:
    return (f"with more than {MAX_JOINTS} nonzero tolerances, validate tried {r.vertices} of "
            "the sign vertices at each configuration: those worst to first order for each "
            "envelope (+-sign of each row of a per-component envelope; a Euclidean one's "
            "linearised worst and its opposite), not all of them: the nonlinear worst may sit "
            "at another vertex")


def _rounding(envelope: Envelope, reach: float) -> float:
    """fk's rounding of this envelope's errors, as a utilisation: ROUNDING eps S / c."""
    scale = reach if envelope.rows[0] < 3 else 1.0  # positions in m; rotations ~1
    return ROUNDING * np.finfo(float).eps * scale / float(np.min(envelope.limits))


def _unresolved(r: ValidationResult, consequence: str) -> str:
    """Why an envelope's errors are too small for fk(q + dq) - fk(q) in double precision."""
    unit = "m" if r.envelope.rows[0] < 3 else "rad"
    limit = float(np.min(r.envelope.limits))
    return (f"too small for fk(q + dq) - fk(q) to resolve in double precision: in envelope "
            f"[{r.index}] ({r.envelope.label}) their largest error, {r.linear * limit:.2g} "
            f"{unit}, is less than {1 / RESOLUTION:.0e} times fk's rounding there "
            f"({r.rounding * limit:.2g} {unit}); {consequence} (the linearised worst case is "
            "exact to first order at this size)")


def nonlinear_errors(robot: Robot, Q, dQ, frame: str) -> np.ndarray:
    """The real errors of joint errors dQ (M, K, N) at configurations Q (M, N): (M, K, 6),
    the position error and the rotation vector in `frame`, SI (as the envelopes measure
    them)."""
    Q, dQ = np.asarray(Q, dtype=float), np.asarray(dQ, dtype=float)
    M, K, N = dQ.shape
    desired = robot.fk(Q).reshape(M, 4, 4)
    actual = robot.fk((Q[:, None, :] + dQ).reshape(M * K, N)).reshape(M, K, 4, 4)
    return _Errors(desired, actual).vector(frame)


def nonlinear_utilisation(robot: Robot, Q, dQ, envelopes: list[Envelope]) -> list[np.ndarray]:
    """Per envelope, the (M, K) utilisations of the joint errors dQ (M, K, N) at Q (M, N)."""
    return _measure(robot, Q, dQ, envelopes)[0]


def _measure(robot: Robot, Q, dQ, envelopes: list[Envelope]):
    """`nonlinear_utilisation`, and the desired poses fk(Q) (M, 4, 4)."""
    Q = np.asarray(Q, dtype=float)
    dQ = np.asarray(dQ, dtype=float)
    M, K, N = dQ.shape
    desired = robot.fk(Q).reshape(M, 4, 4)
    actual = robot.fk((Q[:, None, :] + dQ).reshape(M * K, N)).reshape(M, K, 4, 4)
    errors = _Errors(desired, actual)
    return [errors.utilisation(envelope) for envelope in envelopes], desired


def box_vertices(t) -> np.ndarray:
    """(2**n, N) sign vertices s * t of the box |dq| <= t, n the joints with t_j > 0.

    Every sign vector, not half of them: the nonlinear error is not odd in dq.
    """
    t = np.asarray(t, dtype=float)
    active = np.flatnonzero(t > 0)
    if len(active) > MAX_JOINTS:
        raise InputError("tolerances", f"{len(active)} joints with nonzero tolerance have "
                                       f"2**{len(active)} sign vertices; all of them are "
                                       f"enumerated for at most {MAX_JOINTS} (beyond, "
                                       "`validate` tries the first-order worst ones)")
    n = len(active)
    signs = np.array(list(itertools.product((1.0, -1.0), repeat=n)), dtype=float).reshape(2**n, n)
    vertices = np.zeros((len(signs), len(t)))
    vertices[:, active] = signs * t[active]
    return vertices


def rotation_vector(R) -> np.ndarray:
    """The rotation vector (matrix log) of rotation matrices R (..., 3, 3): (..., 3).

    theta = atan2(sin, cos) from the antisymmetric part and the trace, exact at every angle.
    Up to pi/2 the vector is theta / sin(theta) times the antisymmetric part's axial vector
    (the ratio by its series near 0); beyond, where sin(theta) loses the axis, the axis is
    read from the symmetric part, R + R^T = 2 cos(theta) I + 2 (1 - cos(theta)) k k^T.
    """
    R = np.asarray(R, dtype=float)
    w = 0.5 * np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                        R[..., 1, 0] - R[..., 0, 1]], axis=-1)  # sin(theta) k
    s = np.linalg.norm(w, axis=-1)
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    theta = np.arctan2(s, c)
    small = theta < SMALL_ANGLE
    factor = np.where(small, 1.0 + theta**2 / 6.0, theta / np.where(small, 1.0, s))
    out = factor[..., None] * w
    wide = c < 0.0  # theta > pi/2
    if np.any(wide):
        Rw, cw, ww = R[wide], c[wide], w[wide]
        S = 0.5 * (Rw + np.swapaxes(Rw, -1, -2)) - cw[:, None, None] * np.eye(3)  # (1-c) k k^T
        i = np.argmax(np.diagonal(S, axis1=-2, axis2=-1), axis=-1)
        column = np.take_along_axis(S, i[:, None, None], axis=-1)[..., 0]  # (1-c) k_i k
        k = column / np.linalg.norm(column, axis=-1, keepdims=True)
        sign = np.where(np.einsum("ni,ni->n", k, ww) < 0, -1.0, 1.0)
        out[wide] = (sign * theta[wide])[:, None] * k
    return out


class _Errors:
    """The real errors of one batch, each computed once, on first use."""

    def __init__(self, desired: np.ndarray, actual: np.ndarray):
        self.R = desired[:, :3, :3]  # (M, 3, 3)
        self.actual = actual[:, :, :3, :3]  # (M, K, 3, 3)
        self.dp = actual[:, :, :3, 3] - desired[:, None, :3, 3]  # (M, K, 3), base frame
        self._cache: dict = {}

    def utilisation(self, envelope: Envelope) -> np.ndarray:
        rows = tuple(envelope.rows)
        limits = np.asarray(envelope.limits)
        if envelope.kind == "cone" and envelope.frame == "tool" and rows in CONE_AXES:
            return self.tilt(AXIS_INDEX[CONE_AXES[rows]]) / limits[0]
        error = self.vector(envelope.frame)[..., list(rows)]
        if envelope.euclidean:
            return np.linalg.norm(error, axis=-1) / limits[0]
        return (np.abs(error) / limits).max(axis=-1)

    def vector(self, frame: str) -> np.ndarray:
        """(M, K, 6): position error and rotation vector in `frame`."""
        if frame not in self._cache:
            if frame == "tool":
                dp = np.einsum("mji,mkj->mki", self.R, self.dp)
                relative = np.einsum("mji,mkjl->mkil", self.R, self.actual)
            else:
                dp = self.dp
                relative = np.einsum("mkij,mlj->mkil", self.actual, self.R)
            self._cache[frame] = np.concatenate([dp, rotation_vector(relative)], axis=-1)
        return self._cache[frame]

    def tilt(self, axis: int) -> np.ndarray:
        """(M, K): the angle between the desired and the actual tool axis `axis`."""
        desired = self.R[:, None, :, axis]
        actual = self.actual[..., axis]
        return np.arctan2(np.linalg.norm(np.cross(desired, actual), axis=-1),
                          np.einsum("mki,mki->mk", desired, actual))


class _Tracker:
    """The running maxima of one envelope over the chunks."""

    def __init__(self):
        self.vertex = self.uniform = self.linear = -math.inf
        self.where = (0, 0)  # (configuration, perturbation)
        self.dq = None
        self.at_vertex = True
        self.linear_at = 0

    def update(self, start: int, offset: int, values: np.ndarray, vertices: int,
               dQ: np.ndarray) -> None:
        """Joint errors offset.. of configurations start.. (values, dQ: (m, K', ...)); the
        first `vertices` of each configuration's are sign vertices."""
        best_before = max(self.vertex, self.uniform)
        split = min(max(vertices - offset, 0), values.shape[1])  # columns < split: vertices
        if split:
            self.vertex = max(self.vertex, float(values[:, :split].max()))
        if split < values.shape[1]:
            self.uniform = max(self.uniform, float(values[:, split:].max()))
        m, k = np.unravel_index(int(np.argmax(values)), values.shape)
        if values[m, k] > best_before:
            self.where, self.dq = (start + m, offset + k), dQ[m, k].copy()
            self.at_vertex = k < split

    def update_linear(self, start: int, linear: np.ndarray) -> None:
        m = int(np.argmax(linear))
        if linear[m] > self.linear:
            self.linear, self.linear_at = float(linear[m]), start + m

    def result(self, index: int, envelope: Envelope, rounding: float, vertices: int,
               every_vertex: bool) -> ValidationResult:
        if self.dq is None:  # no configurations, or every value nan
            raise InputError("configurations", "nothing to validate: no finite utilisation")
        return ValidationResult(
            index=index, envelope=envelope, nonlinear=max(self.vertex, self.uniform),
            configuration_index=int(self.where[0]), dq=self.dq, at_vertex=bool(self.at_vertex),
            vertex_utilisation=self.vertex,
            uniform_utilisation=self.uniform if self.uniform > -math.inf else math.nan,
            linear=self.linear, linear_configuration_index=self.linear_at, rounding=rounding,
            vertices=vertices, every_vertex=every_vertex)
