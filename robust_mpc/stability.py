"""Closed-loop poles of the unconstrained EPSAC law of a linear controller.

Without active constraints one EPSAC step is linear in what the loop remembers: the plant
state, the model state (independent structure), the previous input sequence (the base of
the next step) and the memory of the ``C/D`` disturbance filters. :func:`closed_loop_matrix`
builds that transition matrix for a set-point of zero (the set-point only adds a forcing
term), so its eigenvalues are the closed-loop poles of the law as built, against the
nominal model or against another plant of the same sizes (a member of an uncertainty set).

Two loops are distinguished:

* the **nominal** loop (``plant=None``): the plant is the model itself and starts in the
  model's state, so the disturbance ``n(t) = y - x`` stays zero; its poles are those of the
  law on the model (the independent-structure error dynamics, which are the plant's own
  open-loop poles, do not appear);
* the loop against a **plant**: the plant state, the model state and the disturbance
  filters all take part, so a mismatch that the ``C/D`` filter cannot absorb shows up as a
  pole outside the unit circle.

The law is the one :meth:`~robust_mpc.Epsac.step` applies when no bound is active: the base
``u_base`` of the controller's ``base`` option (``"hold"``: the last input; ``"shifted"``:
the previous optimal sequence shifted by one sample), ``U = K (R - Ybar)`` with the gain of
the cost matrix (``G`` for EPSAC, ``G_C`` for Robust EPSAC) and the input weight, and the
reference filter ``alpha`` started from the measured output. Feed-forward base sequences
passed to ``step(u_base=...)`` are outside this analysis.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .exceptions import ProblemDefinitionError
from .models import LinearModel

__all__ = ["ClosedLoopPoles", "closed_loop_matrix", "closed_loop_poles", "unconstrained_gain"]

STABILITY_TOL = 1e-9  # spectral radius above 1 + this counts as unstable


@dataclass(frozen=True)
class ClosedLoopPoles:
    """Poles of one closed loop.

    Attributes
    ----------
    poles : (n,) complex eigenvalues of the closed-loop transition matrix.
    spectral_radius : largest pole modulus.
    stable : ``spectral_radius <= 1 + 1e-9`` (poles on the unit circle, from integrators the
        law cannot move, count as stable).
    plant : ``"nominal"`` or the name / index of the plant it was computed against.
    """

    poles: np.ndarray
    spectral_radius: float
    stable: bool
    plant: str


def unconstrained_gain(cost_G: np.ndarray, row_weights: np.ndarray, input_weight: Any) -> Any:
    """``K`` of ``U = K (R - Ybar)``: the weighted least-squares solution, as
    :class:`~robust_mpc.Epsac` computes it. ``input_weight``: one number or one per move
    (``nu*Nu``, input-major like ``U``)."""
    sqrt_w = np.sqrt(np.asarray(row_weights, dtype=float))
    lam = np.broadcast_to(np.asarray(input_weight, dtype=float), (cost_G.shape[1],))
    A = sqrt_w[:, None] * cost_G
    if np.any(lam > 0):
        A = np.vstack([A, np.diag(np.sqrt(lam))])
    return np.linalg.pinv(A)[:, : cost_G.shape[0]] * sqrt_w[None, :]


def _move_weights(controller: Any) -> Any:
    """The controller's weight of each move (``nu*Nu``)."""
    lam = getattr(controller, "_lam_vec", None)
    return controller.input_weight if lam is None else lam


def _check(controller: Any, plant: LinearModel | None) -> LinearModel:
    model = getattr(controller, "model", None)
    if not isinstance(model, LinearModel):
        raise ProblemDefinitionError(
            f"closed-loop poles need a controller with a LinearModel (got {type(model).__name__})"
        )
    if plant is not None:
        if not isinstance(plant, LinearModel):
            raise ProblemDefinitionError(
                f"plant must be a LinearModel (got {type(plant).__name__})"
            )
        if (plant.nu, plant.ny) != (model.nu, model.ny):
            raise ProblemDefinitionError(
                f"plant must have the model's nu={model.nu}, ny={model.ny} "
                f"(got nu={plant.nu}, ny={plant.ny})"
            )
        if controller.structure == "realigned" and plant.nx != model.nx:
            raise ProblemDefinitionError(
                "the realigned structure needs a plant state of the model's size "
                f"nx={model.nx} (got {plant.nx})"
            )
    return model


def closed_loop_matrix(
    controller: Any, plant: LinearModel | None = None, *, gain: np.ndarray | None = None
) -> np.ndarray:
    """Transition matrix of the unconstrained closed loop (set-point zero).

    Parameters
    ----------
    controller : Epsac or RobustEpsac with a :class:`~robust_mpc.LinearModel`.
    plant : LinearModel, optional
        the process; ``None`` is the nominal loop (see the module doc).
    gain : (nU, rows) array, optional
        the law's ``K``; default: the controller's own (from its cost matrix).

    Returns
    -------
    (n, n) array acting on the stacked plant state, model state, previous input and
    disturbance filter memories: the previous input is the whole previous sequence
    (N2, nu), row-major, with the shifted base and the last input (nu,) with the held one;
    the plant state is left out of the nominal loop and the model state out of the
    realigned structure.
    """
    model = _check(controller, plant)
    nu, ny, N1, N2 = model.nu, model.ny, controller.N1, controller.N2
    realigned = controller.structure == "realigned"
    K = (
        unconstrained_gain(controller.cost_G, controller.row_weights, _move_weights(controller))
        if gain is None
        else np.asarray(gain, dtype=float)
    )
    Obs, T = model.free_response_matrices(N2)
    rows = np.concatenate([i * N2 + np.arange(N1 - 1, N2) for i in range(ny)])
    Obs, T = Obs[rows], T[rows]
    Mfull = np.kron(np.eye(nu), controller.M)
    n_rows = N2 - N1 + 1
    alpha_pow = np.asarray(controller.alpha)[:, None] ** np.arange(N1, N2 + 1)[None, :]
    filters = [d.predictor(N2).linear_form() for d in controller.disturbance]
    nominal = plant is None
    p = model if plant is None else plant
    sizes = {
        "xp": p.nx if (realigned or not nominal) else 0,
        "xm": 0 if realigned else model.nx,
        "mem": (N2 if controller.base == "shifted" else 1) * nu,
        "s": 0 if nominal else sum(A.shape[0] for A, _, _ in filters),
    }
    n = sum(sizes.values())
    Z = np.eye(n)
    parts, at = {}, 0
    for key, size in sizes.items():
        parts[key] = Z[at : at + size]
        at += size
    mem = parts["mem"].reshape(-1, nu, n)
    u_prev = mem[0]
    x_model = parts["xp"] if realigned else parts["xm"]
    x_out = model.C @ x_model + model.D @ u_prev
    if nominal:
        y = x_out
        n_pred = np.zeros((ny * n_rows, n))
        s_next = np.zeros((0, n))
    else:
        y = p.C @ parts["xp"] + p.D @ u_prev
        dist = y - x_out
        blocks, preds, at = [], [], 0
        for i, (A, B, P) in enumerate(filters):
            s_i = parts["s"][at : at + A.shape[0]]
            at += A.shape[0]
            s_new = A @ s_i + np.outer(B, dist[i])
            blocks.append(s_new)
            preds.append((P @ s_new)[N1 - 1 :])
        s_next = np.vstack(blocks)
        n_pred = np.vstack(preds)
    R = np.vstack([alpha_pow[i][:, None] * y[i][None, :] for i in range(ny)])
    if controller.base == "shifted":
        ub = np.concatenate([mem[1:], mem[-1:]], axis=0)
    else:
        ub = np.repeat(u_prev[None], N2, axis=0)
    ub_vec = ub.transpose(1, 0, 2).reshape(nu * N2, n)  # input-major, as T expects
    ybar = Obs @ x_model + T @ ub_vec + n_pred
    du = (Mfull @ (K @ (R - ybar))).reshape(nu, N2, n).transpose(1, 0, 2)
    useq = ub + du
    u = useq[0]
    nxt = []
    if sizes["xp"]:
        nxt.append(p.A @ parts["xp"] + p.B @ u)
    if sizes["xm"]:
        nxt.append(model.A @ parts["xm"] + model.B @ u)
    nxt.append(useq.reshape(N2 * nu, n) if controller.base == "shifted" else u)
    if sizes["s"]:
        nxt.append(s_next)
    return np.vstack(nxt)


def closed_loop_poles(
    controller: Any,
    plant: LinearModel | None = None,
    *,
    gain: np.ndarray | None = None,
    name: str = "",
) -> ClosedLoopPoles:
    """Poles of :func:`closed_loop_matrix` (same arguments) with their spectral radius."""
    poles = np.linalg.eigvals(closed_loop_matrix(controller, plant, gain=gain))
    rho = float(np.max(np.abs(poles))) if poles.size else 0.0
    label = name or ("nominal" if plant is None else (plant.name or "plant"))
    poles.flags.writeable = False
    return ClosedLoopPoles(
        poles=poles, spectral_radius=rho, stable=rho <= 1.0 + STABILITY_TOL, plant=label
    )
