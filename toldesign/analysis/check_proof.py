"""Checking a proof file with other interval libraries: every leaf with Codac, a sample with
mpmath's `iv`, and the leaves' cover of the box.

A proof (`synthesis.prove`, `toldesign prove --proof FILE`) claims, per envelope, an upper
bound on the utilisation over a box of configurations x the joint-error box, as the largest
of its leaves' bounds. This module takes the file alone (the robot's chain and joints, the
tolerances, each envelope's pieces and partition) and, for each leaf, recomputes a bound with
another interval arithmetic and confirms it is at most the stored one:

- the chain over the leaf grown by the tolerances, in Codac's (or iv's) intervals, gives the
  derivatives G and V of the error (their formulas are `box_bounds`'; the code here is its
  own, scalar, on numpy object arrays of the library's intervals);
- "natural" leaves: the linear part from G alone; "vertices" leaves (and any row the natural
  bound does not confirm): the Jacobian at every vertex of the polygons that hold each
  varying joint's (cos d - 1, sin d), evaluated by the chain itself at those points (the
  chain is affine in each joint's cosine and sine, so this is the polynomial `box_polynomials`
  represents, had another way), the polygons' hold of their arcs re-verified here in
  interval arithmetic, and the finite maxima over vertices and sign vectors taken on the
  library's interval bounds with outward-rounded floats;
- the cover: the splits are replayed from each root (midpoints as the prover takes them), so
  the leaves tile the root exactly, and every split and bound is used; a joint-box root must
  be the robot's box less what the reductions' rules (re-checked here from the chain) leave
  out.

`check_proof` returns a `ProofCheck`: passed, or the first leaf it could not confirm.
"""

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, install_hint
from .intervals import nearest

__all__ = ["ProofCheck", "check_proof"]

FORMAT = "toldesign-proof/1"
TRIANGLE = 0.15  # the prover's: up to this half-width a triangle, beyond a trapezoid
EXPAND = 1 + 1e-9  # and its polygons' growth about their centre
MODEL_MARGIN = 1e-12  # the prover's allowance for axes unit to a few ulps (`box_bounds`)
SAMPLE = 1000  # leaves re-checked with mpmath's iv (all of them below this)


@dataclass(frozen=True)
class ProofCheck:
    """What a check found: `passed`, each envelope's leaves confirmed by Codac and by iv,
    the time each took, and the first failure (envelope, leaf, why), if any."""

    passed: bool
    envelopes: list[dict]
    codac_seconds: float
    iv_seconds: float
    failure: dict | None = field(default=None)

    def to_dict(self) -> dict:
        return {"passed": self.passed, "envelopes": self.envelopes,
                "codac_seconds": self.codac_seconds, "iv_seconds": self.iv_seconds,
                "failure": self.failure}


class _Failed(Exception):
    def __init__(self, **details):
        super().__init__(details.get("why", ""))
        self.details = details


# --- two interval libraries behind one face ------------------------------------------------

class _Codac:
    name = "codac"

    def __init__(self):
        try:
            import codac
        except ImportError:
            raise InputError("check-proof", f"needs Codac: {install_hint('prove')}") from None
        self.codac = codac

    def interval(self, lo, hi=None):
        return self.codac.Interval(float(lo), float(lo if hi is None else hi))

    def cos(self, x):
        return self.codac.cos(x)

    def sin(self, x):
        return self.codac.sin(x)

    def sqrt(self, x):
        return self.codac.sqrt(x)

    def atan2(self, y, x):
        return self.codac.atan2(y, x)

    def bounds(self, x) -> tuple[float, float]:
        return x.lb(), x.ub()

    # matrices in the library's own (C++) types
    def matrix(self, entries):
        """An exact constant matrix."""
        m = self.codac.Matrix(np.asarray(entries, dtype=float).reshape(
            np.shape(entries) if np.ndim(entries) == 2 else (-1, 1)))
        return self.codac.IntervalMatrix(m, m)

    def times(self, A, B):
        return A * B

    def transpose(self, A):
        return A.transpose()

    def stack(self, blocks: list, vertical: bool):
        rows = sum(b.rows() for b in blocks) if vertical else blocks[0].rows()
        cols = blocks[0].cols() if vertical else sum(b.cols() for b in blocks)
        out = self.codac.IntervalMatrix(rows, cols)
        at = 0
        for b in blocks:
            if vertical:
                out.set_block(at, 0, b.rows(), b.cols(), b)
                at += b.rows()
            else:
                out.set_block(0, at, b.rows(), b.cols(), b)
                at += b.cols()
        return out

    def matrix_bounds(self, A) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = A.lb(), A.ub()
        r, c = A.rows(), A.cols()
        return (np.array([[lo[i, j] for j in range(c)] for i in range(r)]),
                np.array([[hi[i, j] for j in range(c)] for i in range(r)]))


class _Iv:
    name = "mpmath iv"

    def __init__(self):
        try:
            import mpmath
        except ImportError:
            raise InputError("check-proof", f"needs mpmath: {install_hint('prove')}") from None
        self.iv = mpmath.iv
        self.iv.prec = 80  # more than the doubles it starts from: a tighter, other opinion

    def interval(self, lo, hi=None):
        return self.iv.mpf([float(lo), float(lo if hi is None else hi)])

    def cos(self, x):
        return self.iv.cos(x)

    def sin(self, x):
        return self.iv.sin(x)

    def sqrt(self, x):
        return self.iv.sqrt(x)

    def atan2(self, y, x):
        return self.iv.atan2(y, x)

    def bounds(self, x) -> tuple[float, float]:  # outward to doubles
        return (math.nextafter(float(x.a), -math.inf), math.nextafter(float(x.b), math.inf))

    def matrix(self, entries):
        entries = np.asarray(entries, dtype=float)
        entries = entries if entries.ndim == 2 else entries.reshape(-1, 1)
        return self.iv.matrix([[float(x) for x in row] for row in entries])

    def times(self, A, B):
        return A * B

    def transpose(self, A):
        return A.T

    def stack(self, blocks: list, vertical: bool):
        rows = sum(b.rows for b in blocks) if vertical else blocks[0].rows
        cols = blocks[0].cols if vertical else sum(b.cols for b in blocks)
        out = self.iv.matrix(rows, cols)
        at = 0
        for b in blocks:
            for i in range(b.rows):
                for j in range(b.cols):
                    if vertical:
                        out[at + i, j] = b[i, j]
                    else:
                        out[i, at + j] = b[i, j]
            at += b.rows if vertical else b.cols
        return out

    def matrix_bounds(self, A) -> tuple[np.ndarray, np.ndarray]:
        cells = np.array([[self.bounds(A[i, j]) for j in range(A.cols)]
                          for i in range(A.rows)])
        return cells[..., 0], cells[..., 1]


# --- outward-rounded floats, for the finite maxima over vertices and signs -----------------

def _up(x):
    return x + np.abs(x) * 2.0**-51 + 2.0**-1074


def _down(x):
    return x - np.abs(x) * 2.0**-51 - 2.0**-1074


def _sum_up(x, axis):
    """An upper bound of a sum of nonnegative floats (m terms: m 2^-52 relative)."""
    m = int(np.prod([x.shape[a] for a in np.atleast_1d(axis)]))
    return _up(x.sum(axis=axis) * (1 + (m + 1) * 2.0**-51))


# --- the file ---------------------------------------------------------------------------------

class _Chain:
    """The chain of a proof file: transforms (kind, axis, offset, variable) and variables."""

    def __init__(self, data: dict):
        self.transforms = [(k, np.asarray(a, dtype=float), float(o), j)
                           for k, a, o, j in data["chain"]]
        self.joints = data["joints"]
        self.dof = len(self.joints)
        self.names = [j["name"] for j in self.joints]
        self.limits = np.array([[j["lower"], j["upper"]] for j in self.joints], dtype=float)
        place = {j: k for k, (_, _, _, j) in enumerate(self.transforms) if j is not None}
        if sorted(place) != list(range(self.dof)):
            raise InputError("robot.chain", "each variable must appear once in the chain")
        self.position = np.array([place[j] for j in range(self.dof)])
        self.revolute = np.array([self.transforms[place[j]][0] == "r" for j in range(self.dof)])
        self.axes = [self.transforms[place[j]][1] for j in range(self.dof)]


def check_proof(data: dict, sample: int = SAMPLE, progress=None,
                workers: int | None = None) -> ProofCheck:
    """Check a proof file's contents (module docstring); `sample` leaves per envelope get
    mpmath's iv as well (all of them when there are fewer); the leaves are shared among
    `workers` processes (default: one per core). `progress(done, total)` as they finish."""
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise InputError("proof", f"not a {FORMAT} file")
    try:
        _Chain(data["robot"])
        [float(data["tolerances"][j["name"]])
         for j in data["robot"]["joints"]]
        len(data["envelopes"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError("proof", f"malformed: {exc}") from None
    with nearest():  # Codac leaves the processor rounding upward: not past this call
        return _check(data, sample, progress, workers)


def _check(data: dict, sample: int, progress, workers: int | None) -> ProofCheck:
    """`check_proof` (rounding to nearest restored around it)."""
    chain = _Chain(data["robot"])
    t = np.array([float(data["tolerances"][name]) for name in chain.names])
    entries = data["envelopes"]
    _require("codac", "Codac"), _require("mpmath", "mpmath")  # or a clear error now
    reports, failure = [], None
    timings = {"codac": 0.0, "iv": 0.0}
    total = sum(len(e["partition"]["bounds"]) for e in entries)
    done = 0
    for index, entry in enumerate(entries):
        try:
            claimed = float(entry["upper"])
            report = {"index": index, "label": entry.get("label", ""),
                      "leaves": len(entry["partition"]["bounds"]), "upper": claimed,
                      "codac": 0, "iv": 0}
            reports.append(report)
            _check_root(chain, entry, t, index)
            leaves = list(_leaves(entry, index))
            largest = max(bound for _, _, bound, _ in leaves)
            if largest > claimed:
                raise _Failed(envelope=index, why=f"a leaf's bound {largest!r} exceeds the "
                                                  f"claimed upper bound {claimed!r}")
            if entry.get("status") == "proved" and claimed > 1.0:
                raise _Failed(envelope=index, why="claimed proved with an upper bound over 1")
        except _Failed as exc:
            failure = exc.details
            break
        chosen = set(np.linspace(0, len(leaves) - 1, min(sample, len(leaves)))
                     .round().astype(int).tolist())
        work = [(index, chunk, chosen) for chunk in _chunks(len(leaves), workers)]
        found = []
        for result in _run(work, (chain, t, entry, leaves), workers):
            counts, seconds, failed = result
            report["codac"] += counts[0]
            report["iv"] += counts[1]
            timings["codac"] += seconds[0]
            timings["iv"] += seconds[1]
            done += counts[0]
            if failed is not None:
                found.append(failed)
            if progress is not None:
                progress(done, total)
        if found:
            failure = min(found, key=lambda f: f["leaf"])
            break
    return ProofCheck(failure is None, reports, timings["codac"], timings["iv"], failure)


_SHARED: tuple = ()  # what forked workers read: (chain, t, entry, leaves)


def _chunks(count: int, workers: int | None) -> list[range]:
    from ..kinematics.parallel import workers as usable

    parts = max(1, 4 * (workers or usable()))
    size = max(1, -(-count // parts))
    return [range(a, min(a + size, count)) for a in range(0, count, size)]


def _require(module: str, library: str) -> None:
    """The library installed, or a clear error, without importing it here (see `_run`)."""
    import importlib.util

    if importlib.util.find_spec(module) is None:
        raise InputError("check-proof", f"needs {library}: {install_hint('prove')}")


def _run(work: list, shared: tuple, workers: int | None):
    """Each chunk's (counts, seconds, failure), always in forked processes (one at least):
    importing Codac changes the floating point of the process that imports it (rounding
    upward, and later results of other code in their last bits: measured, a certification
    run after it found another worst configuration), and mpmath's iv context is global, so
    neither is loaded into the caller's process."""
    global _SHARED
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from ..kinematics.parallel import workers as usable

    _SHARED = shared
    count = max(1, min(workers or usable(), len(work)))
    with ProcessPoolExecutor(count, mp_context=multiprocessing.get_context("fork")) as pool:
        return list(pool.map(_check_chunk, work))


def _check_chunk(item) -> tuple:
    """Check leaves `chunk` of envelope `index` with Codac (and those `chosen` with iv too):
    counts, seconds and the first failure (a dict) or None."""
    libraries = {"codac": _Codac(), "iv": _Iv()}  # imported first: Codac's import rounds up
    with nearest():
        return _check_leaves(libraries, *item)


def _check_leaves(libraries: dict, index: int, chunk: range, chosen: set) -> tuple:
    chain, t, entry, leaves = _SHARED
    counts, seconds = [0, 0], [0.0, 0.0]
    for k in chunk:
        lo, hi, bound, method = leaves[k]
        for which, name in enumerate(("codac", "iv")):
            if name == "iv" and k not in chosen:
                continue
            arithmetic = libraries[name]
            started = time.perf_counter()
            try:
                found = _leaf_bound(arithmetic, chain, entry["pieces"], t, lo, hi, bound,
                                    method)
            except _Failed as exc:
                return counts, seconds, {**exc.details, "envelope": index, "leaf": k}
            seconds[which] += time.perf_counter() - started
            if not found <= bound:
                return counts, seconds, {
                    "envelope": index, "leaf": k, "lo": lo.tolist(), "hi": hi.tolist(),
                    "stored": bound, "recomputed": found, "library": arithmetic.name,
                    "why": f"{arithmetic.name} bounds leaf {k} by {found!r}, above its "
                           f"stored {bound!r}"}
            counts[which] += 1
    return counts, seconds, None


def _leaves(entry: dict, index: int):
    """(lo, hi, bound, method) of each leaf: the splits replayed from each root; the cover
    is exact by construction, and a split or bound short or left over fails."""
    partition = entry["partition"]
    splits, bounds = partition["splits"], partition["bounds"]
    methods = partition["methods"]
    position = leaf = 0
    for root in partition["roots"]:
        root = np.asarray(root, dtype=float)
        stack = [(root[:, 0].copy(), root[:, 1].copy())]
        while stack:
            lo, hi = stack.pop()
            if position >= len(splits):
                raise _Failed(envelope=index, why="the splits end before the tree does: a "
                                                  "part of the box has no leaf")
            dim = int(splits[position])
            position += 1
            if dim < 0:
                if leaf >= len(bounds):
                    raise _Failed(envelope=index, why="more leaves than bounds")
                yield lo, hi, float(bounds[leaf]), methods[leaf]
                leaf += 1
                continue
            middle = 0.5 * (lo[dim] + hi[dim])
            if not lo[dim] < middle < hi[dim]:
                raise _Failed(envelope=index, why=f"a split along joint {dim} of a box too "
                                                  "thin to split")
            upper_lo, lower_hi = lo.copy(), hi.copy()
            upper_lo[dim], lower_hi[dim] = middle, middle
            stack.append((upper_lo, hi))
            stack.append((lo, lower_hi))
    if position != len(splits) or leaf != len(bounds):
        raise _Failed(envelope=index, why="splits or bounds left over after the tree: the "
                                          "leaves do not tile the boxes")


def _check_root(chain: _Chain, entry: dict, t: np.ndarray, index: int) -> None:
    """A joint-box proof's one root is the robot's box, but for joints held (each by a rule
    of `analysis.reductions`, re-read from the chain here) and revolute joints over one
    turn (their range at least 2 pi, the root's at least 2 pi, inside the range)."""
    reduction = entry.get("reduction")
    roots = np.asarray(entry["partition"]["roots"], dtype=float)
    if reduction is None:  # listed configurations: degenerate roots
        if np.any(roots[:, :, 0] != roots[:, :, 1]):
            raise _Failed(envelope=index, why="a listed configuration's root is not a point")
        return
    if len(roots) != 1:
        raise _Failed(envelope=index, why="a joint-box proof has one root")
    root = roots[0]
    held = {chain.names.index(n) for n in reduction["held"]}
    periodic = {chain.names.index(n) for n in reduction["periodic"]}
    envelope = entry["envelope"]
    pivot = reduction.get("pivot")
    for j in held:
        if not _may_hold(chain, envelope, t, j, pivot):
            raise _Failed(envelope=index, why=f"{chain.names[j]} is held, but no rule "
                                              "shows it does not change this envelope's error")
        if not (root[j, 0] == root[j, 1] and chain.limits[j, 0] <= root[j, 0]
                <= chain.limits[j, 1]):
            raise _Failed(envelope=index, why=f"held {chain.names[j]} is not at one value "
                                              "inside its range")
    turn = 2 * math.pi
    for j in range(chain.dof):
        if j in held:
            continue
        lo, hi = chain.limits[j]
        if j in periodic:
            ok = (chain.revolute[j] and root[j, 0] == lo and root[j, 1] <= hi
                  and _at_least_turn(root[j, 1] - root[j, 0], turn))
        else:
            ok = root[j, 0] == lo and root[j, 1] == hi
        if not ok:
            raise _Failed(envelope=index, why=f"the root does not cover {chain.names[j]}'s "
                                              "range")
    if pivot is not None:
        joint, axis = chain.names.index(pivot["joint"]), "xyz".index(pivot["axis"])
        if joint not in held:
            raise _Failed(envelope=index, why="a pivot joint must be held")
        pieces = entry["pieces"]
        across = [p for p in pieces if p["euclidean"]]
        if (envelope["type"] != "prism" or envelope["frame"] != "base" or len(across) != 1
                or sorted(across[0]["rows"]) != sorted({(axis + 1) % 3, (axis + 2) % 3})):
            raise _Failed(envelope=index, why="a pivot's pieces are not its prism's")


def _at_least_turn(width: float, turn: float) -> bool:
    """width >= 2 pi exactly (mpmath's pi at 80 bits)."""
    import mpmath

    with mpmath.workprec(80):
        return mpmath.mpf(width) >= 2 * mpmath.pi


def _may_hold(chain: _Chain, envelope: dict, t: np.ndarray, j: int, pivot) -> bool:
    """Whether a rule of `analysis.reductions` holds joint j for this envelope."""
    moving = [(k, e) for k, e in enumerate(chain.transforms) if e[3] is not None]
    rotated = False
    for _, (kind, _, _, joint) in moving:
        if joint == j and kind == "t" and not rotated:
            return True  # a translation before any moving rotation
        if kind == "r":
            rotated = True
    leading = None
    for _, (kind, _, _, joint) in moving:
        if kind == "r":
            leading = joint
            break
        if t[joint] > 0:
            break
    if leading == j and (envelope["frame"] == "tool" or envelope["type"] == "sphere"
                         or pivot is not None):
        return True
    rows = [("dx", "dy", "dz", "rx", "ry", "rz").index(r) - 3 for r in envelope["rows"]]
    if envelope["type"] in ("cone", "triangle"):
        axis = ({1, 2}, {2, 0}, {0, 1}).index(set(rows)) if envelope["type"] == "cone" \
            else rows[0]
        for kind, a, _, joint in reversed(chain.transforms):
            if kind == "r":
                return joint == j and np.array_equal(np.abs(a), np.eye(3)[axis])
    return False


# --- one leaf ----------------------------------------------------------------------------------

def _leaf_bound(A, chain: _Chain, pieces: list, t: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                stored: float, method: str) -> float:
    """The leaf's bound (`_bound`), with triangles where the half-width allows them, and if
    that is over `stored`, with trapezoids everywhere (the prover takes triangles only where
    every box of a batch allows them)."""
    found = _bound(A, chain, pieces, t, lo, hi, stored, method, triangles=True)
    if found <= stored:
        return found
    return min(found, _bound(A, chain, pieces, t, lo, hi, stored, method, triangles=False))


def _bound(A, chain: _Chain, pieces: list, t: np.ndarray, lo: np.ndarray, hi: np.ndarray,
           stored: float, method: str, triangles: bool) -> float:
    """The largest of the pieces' bounds over the leaf [lo, hi], recomputed with the
    arithmetic A: each row's natural bound, and where that is over `stored` (or for a
    "vertices" leaf) the vertices' too; each row takes the lesser."""
    N = chain.dof
    revolute = [j for j in range(N) if chain.revolute[j]]
    theta_i = sum((A.interval(t[j]) for j in revolute), A.interval(0.0))
    theta = A.bounds(theta_i * A.interval(1 + 4 * N * 2.0**-52))[1]
    if theta >= math.pi / 2:
        raise _Failed(why="the revolute tolerances add up to pi/2 or more")
    delta = A.bounds(A.interval(theta) + A.interval(theta) * A.interval(theta)
                     * A.interval(0.5))[1]
    if theta < 1e-4:
        factor = A.bounds(A.interval(1.0) + A.interval(theta) * A.interval(theta)
                          * A.interval(0.2))[1]
    else:
        x = A.interval(theta)
        s = A.bounds(A.sin(x))[0]
        factor = A.bounds(x * A.interval(1.0 / s) * A.interval(1 + 2.0**-50))[1] \
            if s > 0 else math.inf
    wide = [A.interval(A.bounds(A.interval(lo[j]) - A.interval(t[j]))[0],
                       A.bounds(A.interval(hi[j]) + A.interval(t[j]))[1]) for j in range(N)]
    frames = {p["frame"] for p in pieces}
    natural_chain = _natural(A, chain, wide, frames)
    worst = -math.inf
    vertices = None
    for piece in pieces:
        G, V = _derivatives(A, chain, piece, natural_chain[piece["frame"]], delta)
        scale = _up(_up(factor * (1 + MODEL_MARGIN)) if piece["quantity"] != "position"
                    else _up(1.0 * (1 + MODEL_MARGIN)))
        limits = np.asarray(piece["limits"], dtype=float)
        G_lo, G_hi = _split(A, G)
        if piece["euclidean"]:
            tail, natural = _euclidean_natural(A, G_lo, G_hi, V, t)
            rows_natural = np.array([_up(_up(_up(natural + tail) * scale) / limits[0])])
        else:
            decided = (t > 0) & ((G_lo > 0) | (G_hi < 0))
            x = np.where(decided, np.where(G_lo > 0, 1.0, -1.0) * t, 0.0)
            second = _second_order(A, V, x, decided, t)
            natural = _sum_up(_up(np.maximum(np.abs(G_lo), np.abs(G_hi)) * t), axis=-1)
            rows_natural = _up(_up(_up(natural + second) * scale) / limits)
        rows = rows_natural
        if method == "vertices" or np.any(rows_natural > stored):
            if vertices is None:
                vertices = _Vertices(A, chain, lo, hi, frames, triangles)
            at = vertices.rows(piece)  # (lo, hi) of the rows' columns at every vertex
            if piece["euclidean"]:
                linear = _euclidean_vertices(at, t)
                exact = np.array([_up(_up(_up(linear + tail) * scale) / limits[0])])
            else:
                linear = _component_vertices(at, x, decided, t)
                exact = _up(_up(_up(linear + second) * scale) / limits)
            rows = np.minimum(rows_natural, exact)
        worst = max(worst, float(np.max(rows)))
    return worst


def _split(A, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The lower and upper bounds (floats) of an object array of intervals."""
    flat = [A.bounds(x) for x in X.ravel()]
    return (np.array([f[0] for f in flat]).reshape(X.shape),
            np.array([f[1] for f in flat]).reshape(X.shape))


def _rotation(A, axis: np.ndarray, c, s) -> np.ndarray:
    """Rodrigues' matrix c I + s K + (1 - c) a a^T; exact structure about a coordinate axis."""
    zero, one = A.interval(0.0), A.interval(1.0)
    R = np.full((3, 3), zero, dtype=object)
    if np.count_nonzero(axis) == 1:
        i = int(np.flatnonzero(axis)[0])
        s = s if axis[i] > 0 else -s
        j, k = (i + 1) % 3, (i + 2) % 3
        R[i, i], R[j, j], R[k, k], R[j, k], R[k, j] = one, c, c, -s, s
        return R
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    for i in range(3):
        for j in range(3):
            outer = A.interval(axis[i]) * A.interval(axis[j])
            R[i, j] = outer + ((one if i == j else zero) - outer) * c + s * A.interval(K[i, j])
    return R


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.array([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                     u[0] * v[1] - u[1] * v[0]], dtype=object)


def _natural(A, chain: _Chain, q: list, frames: set) -> dict:
    """Per frame (omega (N, 3), J (N, 3)) over the joint intervals q: forward rotations for
    the base frame, backward turns and levers (`interval_chain`'s formulas)."""
    N = chain.dof
    zero = A.interval(0.0)
    rotations = {}
    for k, (kind, axis, offset, joint) in enumerate(chain.transforms):
        if kind == "r":
            angle = (q[joint] + A.interval(offset)) if joint is not None else A.interval(offset)
            rotations[k] = _rotation(A, axis, A.cos(angle), A.sin(angle))
    eye = np.array([[A.interval(float(i == j)) for j in range(3)] for i in range(3)],
                   dtype=object)
    lever = np.array([zero] * 3, dtype=object)
    turn = eye
    levers, tool_turns = [None] * N, [None] * N
    for k in range(len(chain.transforms) - 1, -1, -1):
        kind, axis, offset, joint = chain.transforms[k]
        if kind == "t":
            value = (q[joint] + A.interval(offset)) if joint is not None else A.interval(offset)
            lever = lever + np.array([value * A.interval(a) for a in axis], dtype=object)
        else:
            lever = rotations[k] @ lever
            turn = turn @ rotations[k].T
        if joint is not None:
            levers[joint], tool_turns[joint] = lever, turn
    out = {}
    if "tool" in frames:
        out["tool"] = _columns(A, chain, tool_turns, levers)
    if "base" in frames:
        turn, base_turns = eye, [None] * N
        for k, (kind, _, _, joint) in enumerate(chain.transforms):
            if joint is not None:
                base_turns[joint] = turn
            if kind == "r":
                turn = turn @ rotations[k]
        out["base"] = _columns(A, chain, base_turns, levers)
    return out


def _columns(A, chain: _Chain, turns: list, levers: list):
    zero = A.interval(0.0)
    omega, J = [], []
    for j in range(chain.dof):
        a = np.array([A.interval(x) for x in chain.axes[j]], dtype=object)
        u = turns[j] @ a
        if chain.revolute[j]:
            omega.append(u)
            J.append(turns[j] @ _cross(a, levers[j]))
        else:
            omega.append(np.array([zero] * 3, dtype=object))
            J.append(u)
    return np.array(omega, dtype=object), np.array(J, dtype=object)


def _mag(A, x) -> float:
    lo, hi = A.bounds(x)
    return max(abs(lo), abs(hi))


def _turned(A, v: np.ndarray, delta: float) -> np.ndarray:
    """dR v for every rotation dR within delta of the identity entrywise (last axis: 3)."""
    out = np.empty(v.shape, dtype=object)
    for index in np.ndindex(v.shape[:-1]):
        size = _sum_up(np.array([_mag(A, x) for x in v[index]]), axis=0)
        r = A.interval(-_up(delta * size), _up(delta * size))
        for i in range(3):
            out[index + (i,)] = v[index + (i,)] + r
    return out


def _derivatives(A, chain: _Chain, piece: dict, natural, delta: float):
    """G (r, N) and V (r, N, N) of a piece over the leaf x the error box."""
    w, J = natural
    N = chain.dof
    first = np.where(chain.position[:, None] <= chain.position[None, :],
                     np.arange(N)[:, None], np.arange(N)[None, :])
    second = np.where(first == np.arange(N)[:, None], np.arange(N)[None, :],
                      np.arange(N)[:, None])
    zero = A.interval(0.0)
    H = np.empty((N, N, 3), dtype=object)
    for j in range(N):
        for k in range(N):
            a, b = first[j, k], second[j, k]
            H[j, k] = _cross(w[a], J[b]) if chain.revolute[a] else np.array([zero] * 3)
    rows = list(piece["rows"])
    if piece["quantity"] == "position":
        G, V = (J, H) if piece["frame"] == "base" else (_turned(A, J, delta),
                                                        _turned(A, H, delta))
    else:
        bar = _turned(A, w, delta)
        both = chain.revolute[first] & chain.revolute[second]
        V = np.empty((N, N, 3), dtype=object)
        if piece["quantity"] == "rotation":
            G = _turned(A, bar, delta)
            norms = [_sum_up(np.array([_mag(A, x) for x in bar[j]]), axis=0) for j in range(N)]
            for j in range(N):
                for k in range(N):
                    if not both[j, k]:
                        V[j, k] = np.array([zero] * 3)
                        continue
                    half = _turned(A, _cross(w[first[j, k]], w[second[j, k]])[None],
                                   delta)[0] * A.interval(0.5)
                    r = _up(2 * delta * _up(norms[first[j, k]] * norms[second[j, k]]))
                    V[j, k] = half + A.interval(-r, r)
        else:
            e = np.zeros(3)
            e[piece["axis"]] = 1.0
            c = np.array([A.interval(_down(x - delta), _up(x + delta)) for x in e], dtype=object)
            G = np.array([_cross(bar[j], c) for j in range(N)], dtype=object)
            for j in range(N):
                for k in range(N):
                    V[j, k] = (_cross(bar[first[j, k]], _cross(bar[second[j, k]], c))
                               if both[j, k] else np.array([zero] * 3))
            p, q = ((1, 2), (2, 0), (0, 1))[piece["axis"]]
            G = np.stack([-G[..., q], G[..., p]], axis=-1)
            V = np.stack([-V[..., q], V[..., p]], axis=-1)
    return np.moveaxis(G[..., rows], -1, 0), np.moveaxis(V[..., rows], -1, 0)


def _second_order(A, V: np.ndarray, x: np.ndarray, decided: np.ndarray, t: np.ndarray):
    """1/2 |x^T V_i x| + 1/2 sum_{(j,k) not both decided} |V_ijk| t_j t_k per row."""
    r, N = x.shape
    out = np.empty(r)
    for i in range(r):
        total = A.interval(0.0)
        rest = 0.0
        for j in range(N):
            for k in range(N):
                if decided[i, j] and decided[i, k]:
                    total = total + V[i, j, k] * A.interval(x[i, j] * x[i, k])
                elif t[j] > 0 and t[k] > 0:
                    rest = _up(rest + _up(_mag(A, V[i, j, k]) * _up(t[j] * t[k])))
        out[i] = _up(_up(_mag(A, total) / 2) + _up(rest / 2))
    return out


def _signs(count: int) -> np.ndarray:
    if count == 0:
        return np.ones((1, 0))
    bits = np.arange(2 ** (count - 1))[:, None] >> np.arange(count - 1, -1, -1)
    return 1.0 - 2.0 * (bits & 1)


def _euclidean_natural(A, G_lo, G_hi, V, t):
    """The Euclidean natural bound: max over sign vectors of ||sum_j s_j t_j G_j||, and the
    second-order tail 1/2 ||(sum_jk |V_ijk| t_j t_k)_i||."""
    r, N = G_lo.shape
    active = np.flatnonzero(t > 0)
    signs = _signs(len(active))
    lo, hi = _signed_sums(G_lo[:, active], G_hi[:, active], signs * t[active])  # (r, S)
    natural = float(np.max(np.sqrt(_sum_up(_up(np.maximum(np.abs(lo), np.abs(hi)) ** 2),
                                           axis=0)) * (1 + 2.0**-50)))
    second = np.array([_sum_up(np.array([_up(_mag(A, V[i, j, k]) * _up(t[j] * t[k]))
                                         for j in range(N) for k in range(N)]), axis=0)
                       for i in range(r)])
    tail = _up(np.sqrt(_sum_up(_up(second * second), axis=0)) * (1 + 2.0**-50) / 2)
    return tail, natural


def _signed_sums(lo, hi, X):
    """Interval sums sum_j X[s, j] [lo_j, hi_j] over the last axis of lo, hi (..., N), for
    every row s of X (S, N), rounded outward: (..., S) lower and upper."""
    low = np.where(X[None] >= 0, lo[..., None, :] * X, hi[..., None, :] * X)
    high = np.where(X[None] >= 0, hi[..., None, :] * X, lo[..., None, :] * X)
    N = X.shape[1]
    spread = (np.abs(low).sum(axis=-1) + np.abs(high).sum(axis=-1)) * (N + 2) * 2.0**-51
    return _down(low.sum(axis=-1) - spread), _up(high.sum(axis=-1) + spread)


def _component_vertices(at, x, decided, t):
    """Per row, the largest over the vertices of sum_decided x_j A_ij + sum_other t_j |A_ij|
    (on the decided columns |A_ij| = x_j A_ij / t_j: their signs hold over the leaf)."""
    lo, hi = at  # (r, N, V)
    out = np.empty(lo.shape[0])
    for i in range(lo.shape[0]):
        signed = _signed_sums(lo[i].T, hi[i].T, x[i][None])[1][:, 0]  # (V,)
        loose = np.where(decided[i], 0.0, t)
        magnitude = np.maximum(np.abs(lo[i]), np.abs(hi[i]))  # (N, V)
        out[i] = np.max(_up(signed + _sum_up(_up(magnitude * loose[:, None]), axis=0)))
    return out


def _euclidean_vertices(at, t):
    """The largest over the vertices and sign vectors of ||sum_j s_j t_j A_j||."""
    lo, hi = at  # (r, N, V)
    active = np.flatnonzero(t > 0)
    signs = _signs(len(active)) * t[active]
    low, high = _signed_sums(np.swapaxes(lo[:, active], 1, 2),
                             np.swapaxes(hi[:, active], 1, 2), signs)  # (r, V, S)
    size = np.maximum(np.abs(low), np.abs(high))
    return float(np.max(np.sqrt(_sum_up(_up(size * size), axis=0))) * (1 + 2.0**-50))


class _Vertices:
    """The Jacobian's columns at every vertex of the polygons holding each varying joint's
    (cos d - 1, sin d) (or d), the chain evaluated at those points: forward rotations over
    the vertices' prefixes, levers and tool turns over their suffixes (the library's own
    matrices), combined over the vertices in outward-rounded floats."""

    def __init__(self, A, chain: _Chain, lo: np.ndarray, hi: np.ndarray, frames: set,
                 triangles: bool):
        self.A, self.chain = A, chain
        centre = 0.5 * (lo + hi)
        self.varying = [j for j in range(chain.dof) if hi[j] > lo[j]]
        half = {j: A.bounds(_hull(A, A.interval(centre[j]) - A.interval(lo[j]),
                                  A.interval(hi[j]) - A.interval(centre[j])))[1]
                for j in self.varying}
        self.points = {}  # joint -> per vertex: (cos, sin) or the value, intervals
        for j in range(chain.dof):
            kind, axis, offset, _ = chain.transforms[chain.position[j]]
            base = A.interval(centre[j]) + A.interval(offset)
            if kind == "r":
                c0, s0 = A.cos(base), A.sin(base)
                if j not in half:
                    self.points[j] = [(c0, s0)]
                    continue
                polygon = _polygon(half[j], triangles)
                _check_polygon(A, polygon, half[j])
                self.points[j] = [(c0 * A.interval(1.0 + u) - s0 * A.interval(v),
                                   s0 * A.interval(1.0 + u) + c0 * A.interval(v))
                                  for u, v in polygon]
            else:
                self.points[j] = ([base] if j not in half else
                                  [base - A.interval(half[j]), base + A.interval(half[j])])
        self.parts, self.rotations, self.skews = {}, {}, {}
        for k, (kind, axis, _, _) in enumerate(chain.transforms):
            if kind == "r":  # R = a a^T + c (I - a a^T) + s K
                K = A.matrix([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                              [-axis[1], axis[0], 0.0]])
                if np.count_nonzero(axis) == 1:  # a a^T exact: 0 and 1
                    outer = np.diag(np.abs(axis))
                    self.parts[k] = (A.matrix(outer), A.matrix(np.eye(3) - outer), K)
                else:  # the products a_i a_j rounded: enclosed
                    column = A.matrix(axis)
                    outer = A.times(column, A.transpose(column))
                    self.parts[k] = (outer, A.matrix(np.eye(3)) - outer, K)
        self.columns = {frame: self._columns(frame) for frame in frames}

    def _rotation(self, k: int, choice: int):
        """Transform k's rotation at a vertex's choice for its joint (each made once)."""
        key = (k, choice)
        if key not in self.rotations:
            A = self.A
            kind, axis, offset, joint = self.chain.transforms[k]
            if joint is None:
                c, s = A.cos(A.interval(offset)), A.sin(A.interval(offset))
            else:
                c, s = self.points[joint][choice]
            E0, E1, E2 = self.parts[k]
            self.rotations[key] = E0 + E1 * c + E2 * s
        return self.rotations[key]

    def _skew(self, axis) -> object:
        key = tuple(axis)
        if key not in self.skews:
            self.skews[key] = self.A.matrix([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                                             [-axis[1], axis[0], 0.0]])
        return self.skews[key]

    def _columns(self, frame: str):
        """omega and J (N, 3, V) lower and upper bounds over the vertices: the states of
        every suffix (levers 3 x K side by side; tool turns and moments 3K x 3 one above the
        other) and every prefix (base turns, 3P x 3), one matrix product per transform and
        choice."""
        A, chain = self.A, self.chain
        order = sorted(self.varying, key=lambda j: chain.position[j])
        counts = {j: len(self.points[j]) for j in order}
        tool = frame == "tool"
        eye = A.matrix(np.eye(3))
        keys = [()]
        lever, turn, moment = A.matrix(np.zeros((3, 1))), eye, A.matrix(np.zeros((3, 3)))
        at = {}
        revolute_before = [any(chain.revolute[i] and chain.position[i] < k
                               for i in range(chain.dof)) for k in range(len(chain.transforms))]
        for k in range(len(chain.transforms) - 1, -1, -1):
            kind, axis, offset, joint = chain.transforms[k]
            choices = range(counts[joint]) if joint in counts else [0]
            levers, turns, moments = [], [], []
            for choice in choices:
                if kind == "t":
                    value = (self.points[joint][choice] if joint is not None
                             else A.interval(offset))
                    if tool:
                        turns.append(turn)
                        moments.append(moment + A.times(turn, self._skew(axis)) * value
                                       if revolute_before[k] else moment)
                    else:
                        step = A.times(A.matrix(axis), A.matrix(np.ones((1, len(keys))))) * value
                        levers.append(lever + step)
                else:
                    R = self._rotation(k, choice)
                    if tool:
                        back = A.transpose(R)
                        turns.append(A.times(turn, back))
                        moments.append(A.times(moment, back))
                    else:
                        levers.append(A.times(R, lever))
            if joint in counts:
                keys = [(c,) + key for c in choices for key in keys]
            if tool:
                turn, moment = A.stack(turns, True), A.stack(moments, True)
            else:
                lever = A.stack(levers, False)
            if joint is not None:
                at[joint] = (list(keys), lever, turn, moment)
        prefix_keys, W, before_joint = [()], eye, {}
        if not tool:
            for k, (kind, _, _, joint) in enumerate(chain.transforms):
                if joint is not None:
                    before_joint[joint] = (list(prefix_keys), W)
                choices = range(counts[joint]) if joint in counts else [0]
                if kind == "r":
                    W = A.stack([A.times(W, self._rotation(k, c)) for c in choices], True)
                elif joint in counts:  # a varying translation: the same turn for each
                    W = A.stack([W] * len(choices), True)
                if joint in counts:
                    prefix_keys = [key + (c,) for c in choices for key in prefix_keys]
        vertices = list(np.ndindex(*(counts[j] for j in order))) if order else [()]
        V, N = len(vertices), chain.dof
        omega = (np.zeros((N, 3, V)), np.zeros((N, 3, V)))
        J = (np.zeros((N, 3, V)), np.zeros((N, 3, V)))
        for j in range(N):
            a = A.matrix(chain.axes[j])
            split = sum(1 for i in order if chain.position[i] < chain.position[j])
            keys, lever, turn, moment = at[j]
            where = {key: i for i, key in enumerate(keys)}
            which = np.array([where[v[split:]] for v in vertices])
            if tool:  # every column a function of the suffix alone: N a and -Y a
                u = [b.reshape(-1, 3)[which] for b in A.matrix_bounds(A.times(turn, a))]
                if chain.revolute[j]:
                    lo_, hi_ = (b.reshape(-1, 3)[which] for b in A.matrix_bounds(
                        A.times(moment, a)))
                    J[0][j], J[1][j] = -hi_.T, -lo_.T
                    omega[0][j], omega[1][j] = u[0].T, u[1].T
                else:
                    J[0][j], J[1][j] = u[0].T, u[1].T
                continue
            prefixes, stacked = before_joint[j]
            place = {key: i for i, key in enumerate(prefixes)}
            before = np.array([place[v[:split]] for v in vertices])
            W_lo, W_hi = (b.reshape(-1, 3, 3)[before] for b in A.matrix_bounds(stacked))
            exact = np.broadcast_to(np.asarray(chain.axes[j], dtype=float), (V, 3))
            u_lo, u_hi = _matvec(W_lo, W_hi, exact, exact)
            if chain.revolute[j]:
                y_lo, y_hi = (b.T[which] for b in A.matrix_bounds(
                    A.times(self._skew(chain.axes[j]), lever)))  # a x lever
                J[0][j], J[1][j] = (x.T for x in _matvec(W_lo, W_hi, y_lo, y_hi))
                omega[0][j], omega[1][j] = u_lo.T, u_hi.T
            else:
                J[0][j], J[1][j] = u_lo.T, u_hi.T
        return omega, J

    def rows(self, piece: dict):
        """(lo, hi) (r, N, V) of the piece's rows of the linear part at every vertex."""
        omega, J = self.columns[piece["frame"]]
        rows = list(piece["rows"])
        if piece["quantity"] == "position":
            x = J
        elif piece["quantity"] == "rotation":
            x = omega
        else:
            p, q = ((1, 2), (2, 0), (0, 1))[piece["axis"]]
            x = tuple(np.stack([b[:, p], b[:, q]], axis=1) for b in omega)
        return tuple(np.swapaxes(b[:, rows], 0, 1) for b in x)


def _matvec(W_lo, W_hi, y_lo, y_hi):
    """Interval products W y over the vertices, (V, 3, 3) x (V, 3) -> (V, 3), rounded
    outward (each product's four ends, then a sum of three)."""
    corners = np.stack([W_lo * y_lo[:, None, :], W_lo * y_hi[:, None, :],
                        W_hi * y_lo[:, None, :], W_hi * y_hi[:, None, :]])
    low, high = _down(corners.min(axis=0)), _up(corners.max(axis=0))
    spread = (np.abs(low).sum(axis=-1) + np.abs(high).sum(axis=-1)) * 5 * 2.0**-51
    return _down(low.sum(axis=-1) - spread), _up(high.sum(axis=-1) + spread)


def _hull(A, a, b):
    lo = min(A.bounds(a)[0], A.bounds(b)[0])
    hi = max(A.bounds(a)[1], A.bounds(b)[1])
    return A.interval(lo, hi)


def _polygon(h: float, triangle: bool) -> list[tuple[float, float]]:
    """The prover's polygon for half-width h (`box_polynomials`): its vertices (u, v); a
    triangle up to TRIANGLE if `triangle`."""
    if triangle and h <= TRIANGLE:
        chord = -2.0 * math.sin(0.5 * h) ** 2
        points = [(chord, -math.sin(h)), (chord, math.sin(h)), (-chord / math.cos(h), 0.0)]
    elif h >= math.pi:
        points = [(0.0, -1.0), (0.0, 1.0), (-2.0, -1.0), (-2.0, 1.0)]
    else:
        chord = -2.0 * math.sin(0.5 * h) ** 2
        top = 1.0 if h >= math.pi / 2 else math.tan(0.5 * h)
        side = 1.0 if h >= math.pi / 2 else math.sin(h)
        points = [(0.0, -top), (0.0, top), (chord, -side), (chord, side)]
    mu = sum(p[0] for p in points) / len(points)
    mv = sum(p[1] for p in points) / len(points)
    grown = [(mu + (u - mu) * EXPAND, mv + (v - mv) * EXPAND) for u, v in points]
    return [(u + math.copysign(2.0**-1074, u - mu), v + math.copysign(2.0**-1074, v - mv))
            for u, v in grown]


_CHECKED: dict = {}  # (library, polygon) -> True: the polygons already verified


def _check_polygon(A, polygon, h: float) -> None:
    """Every point (cos d - 1, sin d), |d| <= h, on the inner side of each edge of the
    convex polygon: for the edge's outward normal n = R (cos phi, sin phi) and a vertex p
    on it, max over |d| <= h of n . (cos d - 1, sin d) = R max cos(d - phi) - n_u, which
    the library's cos over the interval [-h, h] - phi encloses (its largest 1 where the
    interval holds a multiple of 2 pi), at most n . p."""
    if _CHECKED.get((A.name, tuple(polygon))):
        return
    centre = (sum(p[0] for p in polygon) / len(polygon), sum(p[1] for p in polygon)
              / len(polygon))
    ordered = sorted(polygon, key=lambda p: math.atan2(p[1] - centre[1], p[0] - centre[0]))
    span = A.interval(-min(h, math.pi), min(h, math.pi))
    for a, b in zip(ordered, ordered[1:] + ordered[:1], strict=True):
        n = (b[1] - a[1], a[0] - b[0])
        if n[0] * (a[0] - centre[0]) + n[1] * (a[1] - centre[1]) < 0:
            n = (-n[0], -n[1])
        nu, nv = A.interval(n[0]), A.interval(n[1])
        radius = A.sqrt(nu * nu + nv * nv)
        largest = radius * A.cos(span - A.atan2(nv, nu)) - nu
        limit = nu * A.interval(a[0]) + nv * A.interval(a[1])
        if not A.bounds(largest)[1] <= A.bounds(limit)[0]:
            raise _Failed(why=f"a vertex polygon of half-width {h!r} does not hold its arc")
    _CHECKED[A.name, tuple(polygon)] = True
