"""The JSON every result's `to_dict()` gives, as pydantic models: the one statement of its shape.

The CLI's `--json` prints `to_dict()`; an HTTP service states these models in its OpenAPI
document; the tests validate every command's JSON against them (unknown keys refused). All
quantities are SI (m, rad); joints and groups are keyed by name; `row` is a row's index in
its envelope and `component` its name (dx .. rz), both None for a Euclidean envelope.
"""

from typing import Literal

from pydantic import BaseModel, ConfigDict

__all__ = ["RESPONSES", "AnalysisResponse", "CapabilityResponse", "ComparisonResponse",
           "DomainResponse",
           "ParetoResponse", "ProblemListResponse", "ProblemResponse", "ProofResponse",
           "ReproductionResponse",
           "SolutionResponse", "UtilisationMapResponse", "ValidationResponse"]


class Response(BaseModel):
    model_config = ConfigDict(extra="forbid")


# --- show, list ---------------------------------------------------------------------------

class JointOut(Response):
    name: str
    type: Literal["revolute", "prismatic"]
    lower: float
    upper: float


class RobotOut(Response):
    name: str
    source: str
    chain: str  # the elementary transform chain, SI constants
    joints: list[JointOut]


class WorkspaceOut(Response):
    configurations: int
    listed: bool
    method: Literal["random", "sobol", "grid"] | None
    seed: int | None


class UnreachableOut(Response):
    count: int
    first: list[dict[str, float]]  # the first ten: pose index and task coordinates (SI)


class SingularOut(Response):
    count: int  # configurations below `threshold` of the largest manipulability
    threshold: float
    largest_manipulability: float
    first: list[dict[str, float]]  # pose, branch, task coordinates, manipulability


class TaskWorkspaceOut(Response):
    """A task-space workspace: its source (a cell, path, poses or trajectory), and what
    inverse kinematics made of it (poses, configurations, branches per pose, unreachable
    and near-singular ones; `configurations` None while streamed)."""

    kind: Literal["cell", "path", "poses", "trajectory"]
    coordinates: list[str]
    branches_asked: Literal["all", "nearest"]
    unreachable_asked: Literal["refuse", "skip"]
    self_motion: dict[str, str | list[float]] | None
    streamed: bool
    poses: int
    configurations: int | None
    # a cell's
    shape: Literal["box", "cylinder", "sphere"] | None = None
    dimensions: list[float] | None = None
    orientation: Literal["fixed", "axis", "cone", "rpy"] | None = None
    cone_angle: float | None = None
    frame: list[list[float]] | None = None
    samples: int | None = None
    method: Literal["random", "sobol", "grid"] | None = None
    seed: int | None = None
    # a path's
    waypoints: int | None = None
    length: float | None = None
    step: float | None = None
    angle_step: float | None = None
    arcs: int | None = None
    # a trajectory's
    rows: int | None = None
    # once solved
    branches: dict[str, int] | None = None  # branches per pose -> how many poses
    unreachable: UnreachableOut | None = None
    near_singular: SingularOut | None = None


class EnvelopeOut(Response):
    type: Literal["prism", "sphere", "cone", "pyramid", "triangle"]
    frame: Literal["tool", "base"]
    rows: list[str]
    limits: list[float]
    euclidean: bool
    label: str


class SemanticsOut(Response):
    name: Literal["worst-case", "paper", "abs-bound", "statistical"]
    distribution: Literal["normal", "uniform"] | None = None
    z_t: float | None = None
    z_e: float | None = None


class CostOut(Response):
    model: str
    a: float
    b: float
    c: float


class BoundOut(Response):
    min: float
    max: float | None


class OptionOut(Response):
    name: str
    tolerance: float  # SI
    price: float  # per joint
    bits: int | None  # an encoder's resolution, when the option was given by it


class CatalogueSpecOut(Response):
    options: list[OptionOut]


class AllocationOut(Response):
    semantics: SemanticsOut
    objective: Literal["ray", "min-cost", "max-volume"]
    groups: dict[str, list[str]]
    fixed: dict[str, float]
    ratios: list[float] | None
    weights: dict[str, float]
    costs: dict[str, CostOut] | None
    bounds: dict[str, BoundOut]
    catalogues: dict[str, CatalogueSpecOut] | None = None  # only when there are any


class ProblemResponse(Response):
    """`toldesign show --json`: the problem as resolved."""

    name: str
    title: str
    source: str
    robot: RobotOut
    workspace: WorkspaceOut | TaskWorkspaceOut
    envelopes: list[EnvelopeOut]
    allocation: AllocationOut


class ProblemSummary(Response):
    name: str
    joints: int  # the moving joints
    geometric: int  # geometric tolerance contributors
    title: str
    robot: str
    source: str


class ProblemListResponse(Response):
    """`toldesign list --json`: the bundled problems."""

    problems: list[ProblemSummary]


# --- analyze ------------------------------------------------------------------------------

class EnvelopePeak(Response):
    index: int
    type: str
    label: str
    utilisation: float  # error / allowed at the worst configuration; 1 is the boundary
    passed: bool
    worst_configuration: list[float]
    worst_configuration_index: int
    limiting_row: str | None
    error: float
    allowed: float
    # each contributor's share of `error` at the worst configuration (summing to 1, or all 0
    # for a zero error), and the sums over the joints and over the geometric contributors
    contributions: dict[str, float]
    joints_share: float
    geometry_share: float
    # only with `analyze --contributions`: each contributor's median and largest share over
    # the configurations where this envelope's error is not zero (how many: configurations),
    # and the contributor with the largest share at the worst configuration (None: no error)
    contributions_median: dict[str, float] | None = None
    contributions_largest: dict[str, float] | None = None
    contributions_configurations: int | None = None
    tighten_first: str | None = None
    # a task workspace's: the worst configuration's pose, branch and task coordinates (SI)
    worst_pose: dict[str, float] | None = None


class AnalysisResponse(Response):
    """`toldesign analyze --json`: each envelope's worst utilisation over the workspace."""

    problem: str
    semantics: str
    configurations: int
    tolerances: dict[str, float]
    envelopes: list[EnvelopePeak]


# --- solve --------------------------------------------------------------------------------

class ActiveOut(Response):
    envelope: int
    row: int | None
    component: str | None
    configuration: int  # beyond the samples: a configuration certification added
    pose: dict[str, float] | None = None  # a task workspace's: its pose, branch, coordinates


class EnvelopeShadowOut(Response):
    index: int
    utilisation: float
    active: ActiveOut
    saving_per_percent: float  # first-order (dual) estimate of loosening it by 1 %


class CertificateOut(Response):
    """An optimum's own proof (min-cost, max-volume): feasibility at every row and the KKT
    conditions, computed apart from the solver; `solver` the form that produced it."""

    solver: Literal["clarabel", "ipopt-log", "ipopt"]
    passed: bool
    tolerance: float
    feasibility: float  # largest utilisation - 1 over every row
    stationarity: float  # relative KKT residual, log-scaled units
    complementarity: float
    active_pieces: int


class CertificationOut(Response):
    sampled_tolerances: dict[str, float]
    sampled_worst_in_box: list[float]
    certified_worst_in_box: list[float]
    added_configurations: list[list[float]]
    rounds: int


class YieldOut(Response):
    fraction: float
    low: float
    high: float
    draws: int


class YieldReportOut(Response):
    predicted_component: float
    predicted_euclidean: float
    workspace: YieldOut
    worst: YieldOut
    worst_configuration: int


class ChoiceOut(Response):
    option: int  # its index in the group's catalogue
    name: str
    tolerance: float
    price: float  # per joint


class EnvelopeCheckOut(Response):
    index: int
    utilisation: float
    active: ActiveOut


class CatalogueOut(Response):
    """A catalogue choice: the option per group, the relaxation's bound, how it was proven
    exact, and the chosen tolerances analysed directly."""

    choices: dict[str, ChoiceOut]
    relaxation_cost: float | None  # a lower bound on total_cost (None: its program failed)
    method: Literal["milp", "search"]
    combinations: int
    checks: int  # feasibility checks of the search
    subproblems: int  # continuous programs the search solved
    working_set: int  # configurations the MILP's final round held (0: the search)
    passed: bool
    envelopes: list[EnvelopeCheckOut]


class ResultOut(Response):
    """One ray (ratio .. active) or one optimum (objective .. envelopes)."""

    ratio: float | None = None
    direction: dict[str, float] | None = None
    scale: float | None = None  # the convex program's s, where it ran (cross_checked)
    closed_form_scale: float | None = None
    cross_checked: bool | None = None
    active: ActiveOut | None = None
    objective: Literal["min-cost", "max-volume"] | None = None
    costs: dict[str, float] | None = None
    total_cost: float | None = None
    at_bound: dict[str, Literal["lower", "upper"]] | None = None
    envelopes: list[EnvelopeShadowOut] | None = None
    tolerances: dict[str, float]
    utilisation: float
    certificate: CertificateOut | None = None
    certification: CertificationOut | None = None
    catalogue: CatalogueOut | None = None
    # "yield" is a Python keyword: the field is named by its alias
    yield_: YieldReportOut | None = None

    model_config = ConfigDict(extra="forbid", populate_by_name=True,
                              alias_generator=lambda name: "yield" if name == "yield_" else name)


class ScaleOut(Response):
    configurations: int | None = None  # what the workspace holds: configurations,
    poses: int | None = None  # ... or, a task workspace's, poses
    candidates: int
    rounds: int
    method: Literal["one-pass", "screened"]


class SolutionResponse(Response):
    """`toldesign solve --json`: one result per ratio, or the optimum (also at the top level)."""

    problem: str
    objective: Literal["ray", "min-cost", "max-volume"]
    semantics: str
    configurations: int
    results: list[ResultOut]
    scale: list[ScaleOut] | None = None
    costs: dict[str, float] | None = None
    total_cost: float | None = None
    at_bound: dict[str, Literal["lower", "upper"]] | None = None
    envelopes: list[EnvelopeShadowOut] | None = None
    tolerances: dict[str, float] | None = None
    utilisation: float | None = None
    certificate: CertificateOut | None = None
    certification: CertificationOut | None = None
    catalogue: CatalogueOut | None = None
    yield_: YieldReportOut | None = None

    model_config = ResultOut.model_config


class JointBoxLimitOut(Response):
    """Where a joint-box allocation is set: its configuration, tool pose (base frame) and
    manipulability, and whether the pose is one of the task's cell (None: no cell)."""

    configuration: list[float]
    tool_position: list[float]
    tool_axis: list[float]
    manipulability: float
    largest_manipulability: float
    in_the_cell: bool | None
    envelope: int
    component: str | None


class ComparisonResponse(Response):
    """`toldesign solve --versus-joint-box --json`: a task-space allocation beside the joint
    box's, each as `solve --json` gives it; `looser[k][g]`: group g's tolerance on the task
    over the joint box's, result k."""

    task_space: SolutionResponse
    joint_box: SolutionResponse
    looser: list[list[float]]
    joint_box_limit: list[JointBoxLimitOut]


# --- validate, domain, reproduce ----------------------------------------------------------

class NonlinearPeak(Response):
    index: int
    type: str
    label: str
    nonlinear: float
    linear: float
    ratio: float | None
    passed: bool
    worst_configuration_index: int
    worst_configuration: list[float]
    worst_dq: list[float]
    at_vertex: bool


class ValidationResponse(Response):
    """`toldesign validate --json`: nonlinear and linearised worst case per envelope."""

    problem: str
    configurations: int
    uniform_samples: int
    seed: int
    tolerances: dict[str, float]
    envelopes: list[NonlinearPeak]


class PieceOut(Response):
    from_: list[float]
    to: list[float]
    kind: Literal["line", "arc", "bracketed"]
    quadratic: list[list[float]] | None
    envelope: int
    row: int | None
    component: str | None
    configuration: int

    model_config = ConfigDict(extra="forbid", populate_by_name=True,
                              alias_generator=lambda name: "from" if name == "from_" else name)


class DomainResponse(Response):
    """`toldesign domain --json`: the boundary, counter-clockwise from the x axis."""

    problem: str
    x: str
    y: str
    semantics: str
    held: dict[str, float]
    vertices: list[list[float]]
    outer: list[list[float]] | None
    gap: float
    pieces: list[PieceOut]


class PairOut(Response):
    dq_p: float
    dq_r: float


class TableOneOut(Response):
    k: float
    paper: PairOut
    paper_reading: PairOut
    worst_case: PairOut
    paper_overrun: float


class RevoluteOut(Response):
    dq_r: float


class TableTwoOut(Response):
    alpha_e: float
    paper: RevoluteOut
    paper_reading: RevoluteOut
    worst_case: RevoluteOut


class ReproductionResponse(Response):
    """`toldesign reproduce benhabib1987 --json`: Tables I and II."""

    overrun_samples: int
    table1: list[TableOneOut]
    table2: list[TableTwoOut]


# --- yield -------------------------------------------------------------------------------

class MonteCarloYieldOut(Response):
    fraction: float
    low: float  # Wilson 95 %
    high: float
    draws: int
    dpm: float  # 1e6 (1 - fraction), with its interval
    dpm_low: float
    dpm_high: float


class SpreadOut(Response):
    worst: float | None  # None: infinite (a row with no spread)
    p5: float | None
    median: float | None


class RowCapabilityOut(Response):
    component: str
    cp: SpreadOut
    cpk: SpreadOut
    worst_configuration_index: int
    cp_at_worst: float | None
    mean_error_at_worst: float  # signed, SI: which way a mean shift moves the row's error


class YieldEstimateOut(Response):
    nonlinear: MonteCarloYieldOut
    linear: MonteCarloYieldOut
    rss: float
    rss_dpm: float
    worst_case: float
    worst_case_inside: bool


class EnvelopeCapabilityOut(YieldEstimateOut):
    index: int
    type: str
    label: str
    rows: list[RowCapabilityOut]


class ErrorBoxOut(Response):
    """What the worst case is over: "drawn", the box uniform errors are drawn from
    (mu +- sqrt(3) sigma), or "tolerance", |dq| <= t (normal errors, unbounded); SI."""

    over: Literal["drawn", "tolerance"]
    lower: dict[str, float]
    upper: dict[str, float]


class CapabilityResponse(Response):
    """`toldesign yield --json`: worst case, RSS and Monte Carlo yields; Cp/Cpk per row."""

    problem: str
    configurations: int
    distribution: Literal["normal", "uniform"]
    tolerances: dict[str, float]
    mean: dict[str, float]
    sigma: dict[str, float]
    confidence: float
    precision: float
    relative_precision: float | None
    max_draws: int
    seed: int
    draws: int
    reached: bool
    worst_case_box: ErrorBoxOut
    overall: YieldEstimateOut
    envelopes: list[EnvelopeCapabilityOut]


class ParetoPointOut(Response):
    size: float
    status: Literal["optimal", "infeasible", "failed"]
    total_cost: float | None
    group_tolerances: dict[str, float] | None
    tolerances: dict[str, float] | None
    utilisations: list[float] | None
    active: ActiveOut | None
    binding: list[int]
    slope: float | None
    solver: str | None
    message: str


class ParetoResponse(Response):
    """`toldesign pareto --json`: the minimum cost at each size of one envelope."""

    problem: str
    envelope: int
    label: str
    unit: Literal["m", "rad"]
    nominal_size: float
    semantics: str
    configurations: int
    compilations: int
    points: list[ParetoPointOut]


class MapWorstOut(Response):
    x: float
    y: float
    row: int
    column: int
    utilisation: float
    envelope: int


class UtilisationMapResponse(Response):
    """`toldesign map --json`: values[j][i] is the worst utilisation at (ys[j], xs[i])."""

    problem: str
    semantics: str
    tolerances: dict[str, float]
    x: str
    y: str
    xs: list[float]
    ys: list[float]
    held: dict[str, float]
    sampled: list[str]
    samples_per_cell: int
    seed: int
    values: list[list[float | None]]  # None: a cell of a task map no pose of reaches
    envelope: list[list[int]]
    per_envelope: list[list[list[float | None]]]
    worst: MapWorstOut
    passed: bool


class PivotOut(Response):
    joint: str
    axis: Literal["x", "y", "z"]


class ReductionOut(Response):
    """The box an envelope was proved over: the joints held (they do not change its
    error), those proved over one period, and a base joint turned about an axis."""

    box: list[list[float]]
    held: list[str]
    periodic: list[str]
    pivot: PivotOut | None


class EnvelopeProofOut(Response):
    index: int
    type: str
    label: str
    status: Literal["proved", "disproved", "open"]
    upper: float  # proved: the utilisation is at most this over the whole box
    lower: float  # reached at worst_configuration + worst_dq (fk in floating point)
    gap: float | None  # (upper - lower) / lower; None when lower is 0 and upper is not
    worst_configuration: list[float]
    worst_dq: list[float]
    worst_error: list[float]
    boxes: int
    evaluated: int
    seconds: float
    reduction: ReductionOut | None  # None: listed configurations
    notes: list[str]


class ProofResponse(Response):
    """`toldesign prove --json`: each envelope's proved upper bound and best lower bound
    over the whole joint box (or each listed configuration) x the whole joint-error box."""

    problem: str
    status: Literal["proved", "disproved", "open"]
    tolerances: dict[str, float]
    budget: float
    gap_target: float
    seconds: float
    domain: str
    envelopes: list[EnvelopeProofOut]


RESPONSES = {"list": ProblemListResponse, "show": ProblemResponse, "analyze": AnalysisResponse,
             "solve": SolutionResponse, "validate": ValidationResponse,
             "domain": DomainResponse, "reproduce": ReproductionResponse,
             "yield": CapabilityResponse, "pareto": ParetoResponse,
             "map": UtilisationMapResponse}
