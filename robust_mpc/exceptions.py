"""One exception tree for the whole library.

Every error raised on purpose by :mod:`robust_mpc` derives from :class:`RobustMPCError`.
Problems in what the user asked for are also :class:`ValueError` (so ``except ValueError``
keeps working), solver trouble never leaks out as a raw CasADi ``RuntimeError``.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "RobustMPCError",
    "ProblemDefinitionError",
    "MeasurementError",
    "SolverError",
    "InfeasibleProblemError",
    "SolverNotAvailableError",
    "RobotDescriptionError",
    "RobustMPCWarning",
    "StabilityWarning",
]


class RobustMPCError(Exception):
    """Base class of every error raised by robust-mpc."""


class ProblemDefinitionError(RobustMPCError, ValueError):
    """A model, horizon, weight, bound or option is not valid.

    Raised at construction time; the message names the parameter, what was expected and
    what was received.
    """


class MeasurementError(RobustMPCError, ValueError):
    """A measurement handed to a controller is not usable (NaN, infinite, wrong shape)."""


class SolverError(RobustMPCError):
    """A QP/NLP back-end failed.

    Attributes
    ----------
    solver : str
        back-end name (``"qpoases"``, ``"osqp"``, ...).
    status : str
        status string reported by the back-end.
    qp_data : dict
        the numeric problem the back-end was given (``H``, ``g``, ``A``, ``lba``, ``uba``,
        ``lbx``, ``ubx``) so that the failure can be reproduced outside the controller.
    """

    def __init__(
        self,
        message: str,
        *,
        solver: str = "",
        status: str = "",
        qp_data: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(message)
        self.solver = solver
        self.status = status
        self.qp_data = dict(qp_data or {})


class InfeasibleProblemError(SolverError):
    """The hard-constrained problem of this step has no feasible point."""


class SolverNotAvailableError(ProblemDefinitionError):
    """The requested back-end is unknown or its plugin cannot be loaded."""


class RobotDescriptionError(RobustMPCError, ValueError):
    """A robot name is unknown or a description file cannot be read."""


class RobustMPCWarning(UserWarning):
    """Base class of every warning issued by robust-mpc."""


class StabilityWarning(RobustMPCWarning):
    """A controller was built whose unconstrained closed loop is unstable on a model it was
    checked against (see :mod:`robust_mpc.stability`)."""
