"""robust-mpc: EPSAC and Robust EPSAC model predictive control on CasADi.

Names follow the paper: ``N1``, ``N2`` (prediction window), ``Nu`` (control horizon),
``alpha`` (reference filter), ``G`` (effect of the moves), ``u_base`` / ``y_base``
(base input and base response).
"""

from . import codegen
from ._version import __version__
from .condensed_qp import CondensedQp, ParametricQp, build_qp, parametric_qp
from .controllers import Epsac
from .disturbance import DisturbanceModel
from .epsac_spec import EpsacSpec
from .exceptions import (
    InfeasibleProblemError,
    MeasurementError,
    ProblemDefinitionError,
    RobotDescriptionError,
    RobustMPCError,
    SolverError,
    SolverNotAvailableError,
)
from .models import LinearModel, NonlinearModel
from .observers import ExtendedKalmanFilter, KalmanFilter
from .prediction import EpsacMoves, Laguerre, MoveBlocking
from .qp import BACKENDS, SolveStatus, available_backends
from .results import ClosedLoopResult, StepResult
from .robust_epsac import RobustEpsac
from .simulation import simulate

__all__ = [
    "BACKENDS",
    "ClosedLoopResult",
    "CondensedQp",
    "DisturbanceModel",
    "Epsac",
    "EpsacMoves",
    "EpsacSpec",
    "ExtendedKalmanFilter",
    "InfeasibleProblemError",
    "KalmanFilter",
    "Laguerre",
    "LinearModel",
    "MeasurementError",
    "MoveBlocking",
    "NonlinearModel",
    "ParametricQp",
    "ProblemDefinitionError",
    "RobotDescriptionError",
    "RobustEpsac",
    "RobustMPCError",
    "SolveStatus",
    "SolverError",
    "SolverNotAvailableError",
    "StepResult",
    "__version__",
    "available_backends",
    "build_qp",
    "codegen",
    "parametric_qp",
    "simulate",
]
