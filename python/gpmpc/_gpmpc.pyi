# Types of gpmpc's native module (python/src/*.cpp); the docstrings are the module's own.
from enum import Enum
from typing import Any, Callable, Optional, Sequence, Tuple, Union, overload

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
Array = npt.NDArray[np.float64]
VectorFunction = Callable[[Array, Array], ArrayLike]

__version__: str

class GpModel:
    @staticmethod
    def from_json(text: str) -> GpModel: ...
    def to_json(self) -> str: ...
    def save(self, path: str) -> None: ...
    @property
    def input_dim(self) -> int: ...
    @property
    def output_dim(self) -> int: ...
    def output(self, i: int) -> dict[str, Any]: ...
    def predict(self, X: ArrayLike, noise: bool = False) -> Tuple[Array, Array]: ...

def load_model(path: str) -> GpModel: ...
def fit_model(W: ArrayLike, Z: ArrayLike, *, max_iterations: int = ..., restarts: int = ...,
              seed: int = ..., max_points: int = ..., min_noise_ratio: float = ...,
              gradient_tolerance: float = ..., min_points: int = ...,
              min_signal_ratio: float = ..., min_signal_std: float = ...,
              min_lengthscale_ratio: float = ..., max_lengthscale_ratio: float = ...,
              accuracy_tolerance: float = ..., variance_threshold: float = ...,
              max_dictionary_size: int = ..., dictionary_time_budget: float = ...,
              reference_size: int = ..., dictionary_sizes: Sequence[int] = ...,
              sparse: Optional[str] = ..., inducing: int = ...,
              optimize_inducing: bool = ...) -> GpModel: ...
def fit_model_with_report(
        W: ArrayLike, Z: ArrayLike, *, max_iterations: int = ..., restarts: int = ...,
        seed: int = ..., max_points: int = ..., min_noise_ratio: float = ...,
        gradient_tolerance: float = ..., min_points: int = ..., min_signal_ratio: float = ...,
        min_signal_std: float = ..., min_lengthscale_ratio: float = ...,
        max_lengthscale_ratio: float = ..., accuracy_tolerance: float = ...,
        variance_threshold: float = ..., max_dictionary_size: int = ...,
        dictionary_time_budget: float = ..., reference_size: int = ...,
        dictionary_sizes: Sequence[int] = ..., sparse: Optional[str] = ..., inducing: int = ...,
        optimize_inducing: bool = ...) -> Tuple[GpModel, list[dict[str, Any]]]: ...

class MomentMethod(Enum):
    exact = ...
    taylor = ...
    mean = ...

MethodLike = Union[MomentMethod, str]  # 'exact', 'taylor' or 'mean'

class MomentStatus(Enum):
    success = ...
    input_not_finite = ...
    covariance_not_symmetric = ...
    covariance_not_psd = ...
    numerical_failure = ...
    inaccurate = ...

class Moments:
    @property
    def mean(self) -> Array: ...
    @property
    def cov(self) -> Array: ...
    @property
    def cross_cov(self) -> Array: ...
    @property
    def cross_gain(self) -> Array: ...
    @property
    def variance_error_bound(self) -> Array: ...
    @property
    def status(self) -> MomentStatus: ...

class MomentEvaluator:
    def __init__(self, model: GpModel, noise: bool = False) -> None: ...
    def evaluate(self, method: MethodLike, mean: ArrayLike, cov: ArrayLike,
                 out: Optional[Moments] = None) -> Moments: ...
    def make_result(self) -> Moments: ...
    @property
    def model(self) -> GpModel: ...
    @property
    def noise(self) -> bool: ...

class QpStatus(Enum):
    optimal = ...
    infeasible = ...
    max_iterations = ...
    not_set_up = ...
    not_convex = ...
    invalid_data = ...

class QpSettings:
    max_iterations: int
    primal_tolerance: float
    dual_tolerance: float
    singular_tolerance: float
    definite_tolerance: float
    ignored_resets: int
    ignored_violation_factor: float
    refinement_steps: int
    refinement_threshold: float
    implicit_decoupled_bounds: bool
    def __init__(self, **fields: Any) -> None: ...

class DenseQp:
    def __init__(self, H: ArrayLike, f: ArrayLike, A: Optional[ArrayLike] = None,
                 lower: Optional[ArrayLike] = None, upper: Optional[ArrayLike] = None,
                 lb: Optional[ArrayLike] = None, ub: Optional[ArrayLike] = None,
                 constant: float = 0.0) -> None: ...
    H: Array
    f: Array
    A: Array
    lower: Array
    upper: Array
    lb: Array
    ub: Array
    constant: float
    @property
    def n(self) -> int: ...
    @property
    def m(self) -> int: ...

class DenseQpResult:
    status: QpStatus
    x: Array
    objective: float
    iterations: int
    y_bounds: Array
    y_rows: Array

class DenseQpSolver:
    def __init__(self, qp: DenseQp, settings: Optional[QpSettings] = None) -> None: ...
    def update(self, qp: DenseQp, matrices: bool = True) -> None: ...
    def solve(self, warm: bool = False) -> DenseQpResult: ...
    @property
    def n(self) -> int: ...
    @property
    def m(self) -> int: ...

class QpStage:
    A: Array
    B: Array
    c: Array
    Q: Array
    R: Array
    S: Array
    q: Array
    r: Array
    D: Array
    E: Array
    lower: Array
    upper: Array
    u_lower: Array
    u_upper: Array
    x_lower: Array
    x_upper: Array
    soft_linear: Array
    soft_quadratic: Array

class QpTerminalStage:
    Q: Array
    q: Array
    D: Array
    lower: Array
    upper: Array
    x_lower: Array
    x_upper: Array
    soft_linear: Array
    soft_quadratic: Array

class StageQp:
    def __init__(self, nx: int, nu: int, horizon: int) -> None: ...
    @property
    def nx(self) -> int: ...
    @property
    def nu(self) -> int: ...
    x0: Array
    @property
    def horizon(self) -> int: ...
    def stage(self, i: int) -> QpStage: ...
    terminal: QpTerminalStage
    def validate(self) -> None: ...

class StageQpSolution:
    status: QpStatus
    u: Array
    x: Array
    objective: float
    iterations: int
    slack: Array
    max_slack: float

class StageQpSolver:
    def setup(self, qp: StageQp, settings: Optional[QpSettings] = None) -> None: ...
    def update(self, qp: StageQp, matrices: bool = True) -> None: ...
    def solve(self, warm: bool = False) -> StageQpSolution: ...

class RiccatiSolver(StageQpSolver):
    def __init__(self) -> None: ...

class CondensingSolver(StageQpSolver):
    def __init__(self) -> None: ...

class NominalDynamics:
    def __init__(self, nx: int, nu: int, f: VectorFunction,
                 jac: Optional[VectorFunction] = None) -> None: ...
    @property
    def state_dim(self) -> int: ...
    @property
    def input_dim(self) -> int: ...
    def evaluate(self, x: ArrayLike, u: ArrayLike) -> Array: ...
    def linearize(self, x: ArrayLike, u: ArrayLike) -> Tuple[Array, Array]: ...

class Polytope:
    def __init__(self, normals: ArrayLike, bounds: ArrayLike) -> None: ...
    @staticmethod
    def box(lower: ArrayLike, upper: ArrayLike) -> Polytope: ...
    @property
    def normals(self) -> Array: ...
    @property
    def bounds(self) -> Array: ...

class GpSystem:
    @overload
    def __init__(self, dynamics: NominalDynamics) -> None: ...
    @overload
    def __init__(self, dynamics: NominalDynamics, gp: GpModel, bd: ArrayLike,
                 selection: ArrayLike) -> None: ...
    def set_output_matrix(self, C: ArrayLike) -> GpSystem: ...
    def set_feedback_gain(self, K: ArrayLike) -> GpSystem: ...
    def set_process_noise(self, cov: ArrayLike) -> GpSystem: ...
    def set_gp_noise(self, include: bool) -> GpSystem: ...
    @property
    def state_dim(self) -> int: ...
    @property
    def input_dim(self) -> int: ...
    @property
    def output_dim(self) -> int: ...
    @property
    def has_gp(self) -> bool: ...
    @property
    def output_matrix(self) -> Array: ...
    @property
    def feedback_gain(self) -> Array: ...

class MpcProblem:
    def __init__(self, system: GpSystem, horizon: int) -> None: ...
    def set_weights(self, Q: ArrayLike, R: ArrayLike) -> MpcProblem: ...
    def set_variance_cost(self, include: bool) -> MpcProblem: ...
    def set_state_constraints(self, polytope: Polytope, probability: float,
                              soft: Optional[Tuple[float, float]] = None) -> MpcProblem: ...
    def set_input_constraints(self, polytope: Polytope, probability: float) -> MpcProblem: ...
    def set_input_rate_limits(self, delta: ArrayLike) -> MpcProblem: ...
    @property
    def horizon(self) -> int: ...
    @property
    def system(self) -> GpSystem: ...

class ColdStart(Enum):
    rest = ...
    nominal_plan = ...

class LpvStatus(Enum):
    converged = ...
    not_converged = ...
    qp_failed = ...
    propagation_failed = ...
    invalid_input = ...
    deadline = ...

class LpvSettings:
    method: MomentMethod  # also set from 'exact' or 'taylor'
    scheduling_tolerance: float
    max_iterations: int
    acceleration_iterations: int
    acceleration_tolerance: float
    em_mean_gradient: bool
    line_search_trials: int
    constraint_penalty: float
    cold_start: ColdStart
    cold_start_iterations: int
    time_budget_s: float
    qp: QpSettings
    def __init__(self, **fields: Any) -> None: ...

class LpvResult:
    status: LpvStatus
    qp_status: QpStatus
    input: Array
    plan: Array
    iterations: int
    scheduling_difference: list[float]
    accelerated: list[bool]
    step_length: list[float]
    merit: float
    nominal_start: bool
    max_slack: float
    inaccurate_stages: int
    chance_level_capped: list[bool]
    qp_time_s: float
    simulation_time_s: float
    total_time_s: float

class LpvMpc:
    def __init__(self, problem: MpcProblem, settings: Optional[LpvSettings] = None) -> None: ...
    def step(self, x: ArrayLike, reference: ArrayLike) -> LpvResult: ...
    def reset(self) -> None: ...
    def set_previous_input(self, u: ArrayLike) -> None: ...
    def set_plan(self, plan: ArrayLike) -> None: ...
    def prediction(self) -> dict[str, Any]: ...
    @property
    def settings(self) -> LpvSettings: ...

# The Ipopt NMPC: in a module built with Ipopt only, for dynamics compiled in C++ (the
# example systems of gpmpc.examples); dynamics from Python callables raise ValueError.
class NmpcHessian(Enum):
    limited_memory = 0
    gauss_newton = 1

class NmpcStatus(Enum):
    success = 0
    acceptable = 1
    max_iterations = 2
    infeasible = 3
    solver_failed = 4
    invalid_input = 5

class NmpcSettings:
    method: MomentMethod  # also set from 'exact' or 'taylor'
    max_iterations: int
    tolerance: float
    max_cpu_time_s: float
    print_level: int
    hessian: NmpcHessian
    initial_barrier: float
    string_options: dict[str, str]
    integer_options: dict[str, int]
    numeric_options: dict[str, float]
    def __init__(self, **fields: Any) -> None: ...

class NmpcResult:
    status: NmpcStatus
    solver_message: str
    input: Array
    plan: Array
    cost: float
    iterations: int
    total_time_s: float
    used_fallback: bool
    max_slack: float
    chance_level_capped: list[bool]

class NmpcController:
    def __init__(self, problem: MpcProblem, settings: Optional[NmpcSettings] = None) -> None: ...
    def step(self, x: ArrayLike, reference: ArrayLike) -> NmpcResult: ...
    def set_initial_plan(self, plan: ArrayLike) -> None: ...
    def reset(self) -> None: ...
    @property
    def problem(self) -> MpcProblem: ...

class ZohPlant:
    def __init__(self, nx: int, nu: int, rhs: Callable[[float, Array, Array], ArrayLike],
                 ts: float, substeps: int = 10) -> None: ...
    def step(self, t: float, x: ArrayLike, u: ArrayLike) -> Array: ...
    @property
    def state_dim(self) -> int: ...
    @property
    def input_dim(self) -> int: ...
    @property
    def sampling_period(self) -> float: ...
    @property
    def substeps(self) -> int: ...

class ClosedLoopLog:
    sampling_period: float
    time: Array
    states: Array
    inputs: Array
    references: Array
    final_state: Array
    iterations: list[int]
    qp_time_s: list[float]
    simulation_time_s: list[float]
    total_time_s: list[float]
    ok: list[bool]
    rejected: list[bool]
    converged: list[bool]
    status: list[str]
    completed: bool

class ClosedLoopMetrics:
    tracking_error_max: float
    cycle_time_mean_s: float
    cycle_time_max_s: float
    cycle_time_p99_s: float
    iterations_mean: float
    iterations_std: float
    qp_time_mean_s: float
    simulation_time_mean_s: float
    steps: int
    controller_failures: int
    rejected_inputs: int
    not_converged_steps: int

class ClosedLoopResult:
    log: ClosedLoopLog
    metrics: ClosedLoopMetrics

ControllerLike = Union[LpvMpc, NmpcController, Callable[[int, Array, Array], ArrayLike]]
ReferenceLike = Union[Callable[[int], ArrayLike], ArrayLike]

def run_closed_loop(plant: ZohPlant, controller: ControllerLike, reference: ReferenceLike,
                    x0: ArrayLike, steps: int, horizon: int = 0, k0: int = 0,
                    initial_input: Optional[ArrayLike] = None) -> ClosedLoopResult: ...
