"""gpmpc from Python: GP models, their moments at uncertain inputs, and LPV-MPC.

The C++ library gpmpc (exact moments of SE-ARD Gaussian processes, iterated LPV-MPC with its
own QP solvers) as a native module: numpy arrays in and out, Python callables for the
nominal dynamics and the plant. docs/python.md is the guide; every class and function has a
docstring, and gpmpc/_gpmpc.pyi the types.
"""

from . import _gpmpc
from ._gpmpc import (
    ClosedLoopLog,
    ClosedLoopMetrics,
    ClosedLoopResult,
    ColdStart,
    CondensingSolver,
    DenseQp,
    DenseQpResult,
    DenseQpSolver,
    GpModel,
    GpSystem,
    LpvMpc,
    LpvResult,
    LpvSettings,
    LpvStatus,
    MomentEvaluator,
    MomentMethod,
    Moments,
    MomentStatus,
    MpcProblem,
    NominalDynamics,
    Polytope,
    QpSettings,
    QpStage,
    QpStatus,
    QpTerminalStage,
    RiccatiSolver,
    StageQp,
    StageQpSolution,
    StageQpSolver,
    ZohPlant,
    __version__,
    fit_model,
    fit_model_with_report,
    load_model,
    run_closed_loop,
)

# The Ipopt NMPC, in a module built with Ipopt: it runs on the C++ example systems'
# dynamics (gpmpc.examples), which are compiled for its AD scalars.
if hasattr(_gpmpc, "NmpcController"):
    from ._gpmpc import NmpcController, NmpcHessian, NmpcResult, NmpcSettings, NmpcStatus


def from_sklearn(regressors):
    """A GpModel from fitted scikit-learn GaussianProcessRegressors.

    `regressors` is one fitted regressor or a list of them (one model output per regressor
    and per target column, in order, all on the same inputs), each with the kernel
    ConstantKernel * RBF [+ WhiteKernel]: the conversion of scripts/import_sklearn.py
    (docs/model-format.md). Raises ValueError naming an unsupported kernel or regressor.
    """
    from . import _import_sklearn

    listed = regressors if isinstance(regressors, (list, tuple)) else [regressors]
    try:
        text = _import_sklearn.convert_regressors(list(listed))
    except _import_sklearn.InputError as e:
        raise ValueError(str(e)) from None
    return GpModel.from_json(text)


__all__ = [name for name in dir() if not name.startswith("_")]
