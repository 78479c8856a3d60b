"""The solution of one controller step before the applied input is chosen (internal)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .qp import SolveStatus

__all__ = ["MoveSolution"]


class MoveSolution(NamedTuple):
    """Optimal moves of one step, as the linear EPSAC, NEPSAC and IPOPT paths return them
    (a named tuple: immutable, and cheap to build at every step).

    Attributes
    ----------
    U : (nu*Nu,) optimal move deviations about the base sequence [input units].
    u_sequence : (N2, nu) the optimised input sequence ``u_base + M U`` [input units].
    y_base : (ny*(N2-N1+1),) base response (model free response + disturbance prediction),
        output-major [output units].
    y_pred : (ny*(N2-N1+1),) predicted outputs under ``u_sequence`` [output units].
    status : outcome of the solve.
    status_text : the back-end's own words.
    iterations : NEPSAC iterations (1 for linear models and IPOPT).
    qp_iterations : back-end iterations summed over the step.
    slack : output-constraint slacks (one per output when soft, else empty).
    cost : value of the cost at the solution.
    """

    U: np.ndarray
    u_sequence: np.ndarray
    y_base: np.ndarray
    y_pred: np.ndarray
    status: SolveStatus
    status_text: str
    iterations: int
    qp_iterations: int
    slack: np.ndarray
    cost: float
