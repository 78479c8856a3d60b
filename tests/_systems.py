"""Small systems shared by the tests (not a test module)."""

from __future__ import annotations

import numpy as np

from robust_mpc import LinearModel


def cart_table(zc: float = 0.41, Ts: float = 0.005) -> LinearModel:
    return LinearModel.from_continuous(
        [[0, 1, 0], [0, 0, 1], [0, 0, 0]], [[0], [0], [1]], [[1, 0, -zc / 9.81]], Ts=Ts
    )


def second_order(Ts: float = 0.1) -> LinearModel:
    return LinearModel.from_transfer_function([1.0], [1.0, 1.2, 1.0], Ts=Ts)


def mimo(Ts: float = 0.1) -> LinearModel:
    """2 inputs, 2 outputs, with a direct feedthrough."""
    A = np.array([[0.9, 0.1, 0.0], [0.0, 0.8, 0.2], [0.0, 0.0, 0.7]])
    B = np.array([[1.0, 0.0], [0.5, 1.0], [0.0, 0.3]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]])
    D = np.array([[0.0, 0.0], [0.2, 0.0]])
    return LinearModel(A, B, C, D, Ts=Ts)
