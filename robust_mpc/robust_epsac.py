"""Robust EPSAC: EPSAC with the SVD-conditioned cost matrix (paper section 3).

:class:`RobustEpsac` differs from :class:`~robust_mpc.Epsac` only by the conditioning hook
:meth:`~robust_mpc.Epsac._cost_matrix`: the Hessian and gradient of the cost use
``G_C = T diag(sigma_C) V'`` (see :mod:`robust_mpc.conditioning`), while the predictions
``Y = Ybar + G U`` and the output constraints keep the nominal ``G`` (soft by default,
as the paper advises). Constrained and clipping modes and every QP back-end work as in
EPSAC; with a nonlinear model the conditioning is redone at every NEPSAC iteration.

With output weights ``Q`` the decomposition is applied to ``Q^(1/2) G``, the matrix whose
Gram matrix is the Hessian; with unit weights that is ``G`` itself.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from . import _validation as v
from .conditioning import SIGMA_MAPS, ConditionedG, condition, set_singular_values
from .controllers import Epsac
from .exceptions import ProblemDefinitionError
from .models import LinearModel, NonlinearModel
from .prediction import EpsacMoves, build_G

__all__ = ["RobustEpsac"]


class RobustEpsac(Epsac):
    """EPSAC whose cost uses the SVD-conditioned ``G_C`` (Robust EPSAC).

    Parameters
    ----------
    model, N2, Nu, N1, **kwargs :
        as :class:`~robust_mpc.Epsac`.
    sigma_map : {"affine", "identity"}
        ``"affine"`` (default): the map of eq. (12) keeping ``sigma_C1`` and ``sigma_CNu``;
        ``"identity"``: ``G_C = G``, i.e. plain EPSAC.
    clamp : bool
        never lower a singular value: ``sigma_C = max(sigma_C, sigma)``.
    uncertainty : sequence of LinearModel, optional
        the models of the uncertainty set (parameter samples or box vertices, same ``nu``,
        ``ny``, ``Ts`` as ``model``): ``sigma_C1`` becomes the largest ``sigma_1`` of the
        set and the nominal model.
    last_singular_value : {"nominal", "max"}
        ``sigma_CNu`` with an uncertainty set: the nominal ``sigma_Nu`` or the largest one.
    """

    def __init__(
        self,
        model: LinearModel | NonlinearModel,
        N2: int,
        Nu: int = 1,
        N1: int = 1,
        *,
        sigma_map: str = "affine",
        clamp: bool = False,
        uncertainty: Sequence[LinearModel] | None = None,
        last_singular_value: str = "nominal",
        **kwargs: Any,
    ) -> None:
        # attributes first: Epsac.__init__ calls _cost_matrix (linear models)
        self.sigma_map = v.choice("sigma_map", sigma_map, SIGMA_MAPS)
        if not isinstance(clamp, (bool, np.bool_)):
            raise ProblemDefinitionError(f"clamp must be a bool (got {clamp!r})")
        self.clamp = bool(clamp)
        self.last_singular_value = v.choice(
            "last_singular_value", last_singular_value, ("nominal", "max")
        )
        if self.sigma_map == "affine":
            if getattr(model, "nu", 1) != 1:
                raise ProblemDefinitionError(
                    f"sigma_map='affine' (eq. 12) needs a single-input model (got nu={model.nu}); "
                    "use sigma_map='identity'"
                )
            par = kwargs.get("parameterization")
            if par is not None and not isinstance(par, EpsacMoves):
                raise ProblemDefinitionError(
                    "sigma_map='affine' (eq. 12) assumes the paper's moves (EpsacMoves) "
                    f"(got parameterization={type(par).__name__})"
                )
        self.uncertainty: tuple[LinearModel, ...] | None = None
        if uncertainty is not None:
            if self.sigma_map != "affine":
                raise ProblemDefinitionError(
                    "uncertainty (the hypersphere) needs sigma_map='affine' (got 'identity')"
                )
            models = tuple(uncertainty)
            if not models:
                raise ProblemDefinitionError(
                    "uncertainty must hold at least one LinearModel (got an empty sequence)"
                )
            for i, m in enumerate(models):
                if not isinstance(m, LinearModel):
                    raise ProblemDefinitionError(
                        f"uncertainty[{i}] must be a LinearModel (got {type(m).__name__})"
                    )
                if (m.nu, m.ny) != (model.nu, model.ny):
                    raise ProblemDefinitionError(
                        f"uncertainty[{i}] must have nu={model.nu}, ny={model.ny} "
                        f"(got nu={m.nu}, ny={m.ny})"
                    )
                if abs(m.Ts - model.Ts) > 1e-12 * model.Ts:
                    raise ProblemDefinitionError(
                        f"uncertainty[{i}].Ts must equal the model's Ts={model.Ts} (got {m.Ts})"
                    )
            self.uncertainty = models
        self._sigma_set: np.ndarray | None = None
        self._conditioning: ConditionedG | None = None
        super().__init__(model, N2, Nu, N1, **kwargs)

    # ------------------------------------------------------------------ the hooks
    def _retune_hook(self) -> None:
        self._sigma_set = None  # derived from the row weights, which retune may change
        self._conditioning = None

    def _cost_matrix(self, G: np.ndarray) -> np.ndarray:
        if self.sigma_map == "identity":
            self._conditioning = condition(
                G * self._sqrt_w[:, None], ny=self.ny, sigma_map="identity"
            )
            return G  # plain EPSAC, bit for bit
        if self.uncertainty is not None and self._sigma_set is None:
            self._sigma_set = self._uncertainty_singular_values()
        cond = condition(
            G * self._sqrt_w[:, None],
            ny=self.ny,
            sigma_map="affine",
            clamp=self.clamp,
            sigma_set=self._sigma_set,
            last=self.last_singular_value,
        )
        self._conditioning = cond
        return cond.G_C / self._sqrt_w[:, None]

    def _uncertainty_singular_values(self) -> np.ndarray:
        Gs = []
        for m in self.uncertainty or ():
            _, T = m.free_response_matrices(self.N2)
            G = build_G(T, self.M, ny=self.ny, nu=self.nu, N1=self.N1, N2=self.N2)
            Gs.append(G * self._sqrt_w[:, None])
        return set_singular_values(Gs)

    # ------------------------------------------------------------------ diagnostics
    @property
    def conditioning(self) -> ConditionedG:
        """The last decomposition (``T``, ``sigma``, ``V``, ``cp``, ``sigma_C``, ``G_C`` of the
        weighted ``G``); for nonlinear models, the one of the last NEPSAC iteration."""
        if self._conditioning is None:
            raise ProblemDefinitionError(
                "the conditioning of a nonlinear model exists only after the first step()"
            )
        return self._conditioning

    @property
    def singular_values(self) -> np.ndarray:
        """Nominal singular values of (the weighted) ``G``, decreasing."""
        return self.conditioning.sigma

    @property
    def robust_singular_values(self) -> np.ndarray:
        """``sigma_C``, the singular values of (the weighted) ``G_C``."""
        return self.conditioning.sigma_C

    @property
    def uncertainty_singular_values(self) -> np.ndarray | None:
        """Singular values (n_models, Nu) of the uncertainty set, if one was given."""
        if self.uncertainty is not None and self._sigma_set is None:
            self._sigma_set = self._uncertainty_singular_values()
        return None if self._sigma_set is None else self._sigma_set.copy()

    @property
    def condition_number(self) -> float:
        """``sigma_1 / sigma_Nu`` of ``G`` (the Hessian's is its square)."""
        return self.conditioning.condition_number

    @property
    def robust_condition_number(self) -> float:
        """``sigma_C1 / sigma_CNu`` of ``G_C``."""
        return self.conditioning.robust_condition_number
