"""The condensed QP of one EPSAC step, as data: :func:`build_qp` and :func:`parametric_qp`.

EPSAC condenses the prediction ``Y = Ybar + G U`` into a dense QP in the moves ``U``
(``nu*Nu`` numbers, input-major: ``U[i*Nu + k]`` is move ``k`` of input ``i``) and the
slack variables::

    minimise    0.5 z' H z + g' z          z = [U, s_y, s_u]
    subject to  lbx <= z <= ubx,   lba <= A z <= uba

with ``s_y`` one slack per output (soft output bounds) and ``s_u`` one per input (soft
input bounds). Predicted rows are stacked output-major over the samples ``N1..N2``.

* :func:`build_qp` returns the numeric QP the controller's next step would solve for a
  measurement and a set-point (without changing the controller's state), as a frozen
  :class:`CondensedQp` that any QP solver can take. Input bounds whose row is one move
  appear as variable bounds (as the controller passes them to its back-end).
* :func:`parametric_qp` returns the same QP in parametric form (linear models, base
  ``"hold"``): ``H`` and ``A`` are constant and ``g``, ``lba``, ``uba`` are affine in the
  step's numbers (:data:`PARAMETERS`)::

      g   = g_const   + sum_p g_params[p]   @ theta[p]
      lba = lba_const + sum_p lba_params[p] @ theta[p]      (uba alike)

  Every input and rate bound there is a row of ``A`` (a variable bound that merges two
  rows would not be affine), so its ``A`` has more rows than :func:`build_qp`'s; the
  solution is the same. The input bounds are the declared ones (per-step input bounds of
  :meth:`~robust_mpc.Epsac.step` are not parameters: the tightest bound of a group of
  samples is not affine in them).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .exceptions import ProblemDefinitionError
from .models import LinearModel

if TYPE_CHECKING:
    from .controllers import Epsac

__all__ = ["PARAMETERS", "RowBlock", "CondensedQp", "ParametricQp", "build_qp", "parametric_qp"]

#: the step's numbers of the parametric form, in this order (``x_d``, ``d``: only with a
#: measured disturbance). ``n_rows = ny*(N2-N1+1)``.
#:
#: * ``x`` (nx,): the model state ``x(t)``;
#: * ``u_prev`` (nu,): the last applied input ``u(t-1)`` (the base sequence holds it);
#: * ``n`` (n_rows,): the disturbance prediction ``n(t+k|t)``, k = N1..N2;
#: * ``r`` (n_rows,): the filtered reference ``r(t+k|t)``;
#: * ``y_min``, ``y_max`` (n_rows,): the output bounds of the step;
#: * ``x_d`` (nx_d,): the state of the measured-disturbance model;
#: * ``d`` (N2*nd,): the measured disturbance sequence ``d(t..t+N2-1)``, input-major.
PARAMETERS = ("x", "u_prev", "n", "r", "y_min", "y_max", "x_d", "d")


@dataclass(frozen=True)
class RowBlock:
    """A block of rows of ``A``: ``rows = A[start:stop]``."""

    name: str
    start: int
    stop: int
    description: str


def _readonly(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.flags.writeable = False


@dataclass(frozen=True, eq=False)
class CondensedQp:
    """``min 0.5 z'Hz + g'z`` s.t. ``lbx <= z <= ubx``, ``lba <= A z <= uba``.

    Attributes
    ----------
    H : (nz, nz) Hessian [cost / variable unit^2].
    g : (nz,) gradient.
    A : (m, nz) rows.
    lba, uba : (m,) row bounds (``-inf``/``inf`` where a side is free).
    lbx, ubx : (nz,) variable bounds.
    variables : names of the ``nz`` variables (``U[i,k]``: move ``k`` of input ``i``
        [input unit]; ``s_y[i]``: slack of output ``i``; ``s_u[i]``: slack of input ``i``).
    row_blocks : what each block of rows of ``A`` is.
    n_moves : the number of moves ``nu*Nu`` (the first variables).
    """

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    lba: np.ndarray
    uba: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    variables: tuple[str, ...]
    row_blocks: tuple[RowBlock, ...]
    n_moves: int

    def __post_init__(self) -> None:
        _readonly(self.H, self.g, self.A, self.lba, self.uba, self.lbx, self.ubx)

    @property
    def nz(self) -> int:
        return int(self.H.shape[0])

    def cost(self, z: np.ndarray) -> float:
        """``0.5 z'Hz + g'z``."""
        z = np.asarray(z, dtype=float)
        return float(0.5 * z @ self.H @ z + self.g @ z)

    def violation(self, z: np.ndarray) -> float:
        """The largest violation of a bound or row by ``z`` (0 when feasible)."""
        z = np.asarray(z, dtype=float)
        viol = float(np.max(np.maximum(self.lbx - z, z - self.ubx), initial=0.0))
        if self.A.shape[0]:
            Az = self.A @ z
            viol = max(viol, float(np.max(np.maximum(self.lba - Az, Az - self.uba), initial=0.0)))
        return max(viol, 0.0)


@dataclass(frozen=True, eq=False)
class ParametricQp:
    """The condensed QP with ``g``, ``lba``, ``uba`` affine in the step's numbers.

    Attributes
    ----------
    H, A, lbx, ubx : constant parts, as in :class:`CondensedQp`.
    g_const, lba_const, uba_const : the parts that do not depend on the step.
    g_params, lba_params, uba_params : mapping parameter name -> matrix (rows of ``g``
        / ``lba`` / ``uba`` by the parameter's size); a parameter that does not act on a
        vector is absent from its mapping.
    parameters : ``(name, size)`` of each parameter, in :data:`PARAMETERS` order.
    defaults : the controller's value of ``y_min`` and ``y_max`` (declared bounds).
    K : (nu*Nu, n_rows) the unconstrained law ``U = K (r - ybase)``.
    ybase_params : mapping parameter -> matrix of ``ybase = sum_p Y_p theta[p]``
        (the base response: free response under the held input plus the disturbances).
    variables, row_blocks, n_moves : as in :class:`CondensedQp`.
    """

    H: np.ndarray
    A: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    g_const: np.ndarray
    g_params: Mapping[str, np.ndarray]
    lba_const: np.ndarray
    lba_params: Mapping[str, np.ndarray]
    uba_const: np.ndarray
    uba_params: Mapping[str, np.ndarray]
    parameters: tuple[tuple[str, int], ...]
    defaults: Mapping[str, np.ndarray]
    K: np.ndarray
    ybase_params: Mapping[str, np.ndarray]
    variables: tuple[str, ...]
    row_blocks: tuple[RowBlock, ...]
    n_moves: int

    def __post_init__(self) -> None:
        _readonly(self.H, self.A, self.lbx, self.ubx, self.g_const, self.lba_const, self.uba_const)
        _readonly(self.K, *self.defaults.values())
        for m in (self.g_params, self.lba_params, self.uba_params, self.ybase_params):
            _readonly(*m.values())

    def _theta(self, theta: Mapping[str, Any]) -> dict[str, np.ndarray]:
        sizes = dict(self.parameters)
        unknown = sorted(set(theta) - set(sizes))
        if unknown:
            raise ProblemDefinitionError(
                f"unknown parameter(s) {', '.join(map(repr, unknown))}; "
                f"the parameters are {', '.join(sizes)}"
            )
        out: dict[str, np.ndarray] = {}
        for name, size in self.parameters:
            if name in theta:
                val = np.asarray(theta[name], dtype=float).reshape(-1)
            elif name in self.defaults:
                val = np.asarray(self.defaults[name])
            else:
                raise ProblemDefinitionError(f"parameter {name!r} ({size} numbers) is missing")
            if val.size != size:
                raise ProblemDefinitionError(
                    f"parameter {name!r} must have {size} entries (got {val.size})"
                )
            out[name] = val
        return out

    @staticmethod
    def _affine(const: np.ndarray, mats: Mapping[str, np.ndarray], th: dict) -> np.ndarray:
        out = const.copy()
        for name, mat in mats.items():
            val = th[name]
            finite = np.isfinite(val)
            if finite.all():
                out = out + mat @ val
            else:  # an infinite bound passes through its identity block only
                out = out + mat[:, finite] @ val[finite]
                for j in np.flatnonzero(~finite):
                    col = mat[:, j]
                    hit = col != 0
                    out[hit] = out[hit] + col[hit] * val[j]
        return out

    def evaluate(self, **theta: Any) -> CondensedQp:
        """The numeric QP for the given parameters (``y_min``/``y_max`` default to the
        controller's declared bounds)."""
        th = self._theta(theta)
        return CondensedQp(
            H=self.H.copy(),
            g=self._affine(self.g_const, self.g_params, th),
            A=self.A.copy(),
            lba=self._affine(self.lba_const, self.lba_params, th),
            uba=self._affine(self.uba_const, self.uba_params, th),
            lbx=self.lbx.copy(),
            ubx=self.ubx.copy(),
            variables=self.variables,
            row_blocks=self.row_blocks,
            n_moves=self.n_moves,
        )

    def base_response(self, **theta: Any) -> np.ndarray:
        """``ybase`` for the given parameters."""
        th = self._theta(theta)
        return self._affine(np.zeros(self.K.shape[1]), self.ybase_params, th)


# ---------------------------------------------------------------------- helpers
def _variables(ctrl: Epsac, n_slack: int, n_in_slack: int) -> tuple[str, ...]:
    names = [f"U[{i},{k}]" for i in range(ctrl.nu) for k in range(ctrl.Nu)]
    names += [f"s_y[{i}]" for i in range(n_slack)]
    names += [f"s_u[{i}]" for i in range(n_in_slack)]
    return tuple(names)


def _output_blocks(ctrl: Epsac, start: int, kind: str | None) -> list[RowBlock]:
    n = ctrl.ny * ctrl.n_rows
    if kind is None:
        return []
    if kind == "hard":
        return [RowBlock("outputs", start, start + n, "y_min - ybase <= G U <= y_max - ybase")]
    return [
        RowBlock("outputs_lower", start, start + n, "G U + s_y >= y_min - ybase"),
        RowBlock("outputs_upper", start + n, start + 2 * n, "G U - s_y <= y_max - ybase"),
    ]


def _require_linear(ctrl: Epsac, what: str) -> None:
    if not isinstance(ctrl.model, LinearModel):
        raise ProblemDefinitionError(
            f"{what} needs a controller of a LinearModel (got a NonlinearModel: NEPSAC "
            "linearises its QP anew at every iteration)"
        )


def build_qp(
    ctrl: Epsac,
    y: Any,
    w: Any,
    *,
    x: Any = None,
    u_base: Any = None,
    y_min: Any = None,
    y_max: Any = None,
    u_min: Any = None,
    u_max: Any = None,
    d: Any = None,
) -> CondensedQp:
    """The condensed QP that ``ctrl.step(y, w, **same arguments)`` would solve now.

    The controller's state (model state, disturbance filters, warm starts) is left as
    it was. In ``mode="clipping"`` the QP has no rows: its solution is the unconstrained
    law that the step then saturates.

    Parameters
    ----------
    ctrl : Epsac
        a controller of a :class:`~robust_mpc.LinearModel`.
    y, w, x, u_base, y_min, y_max, u_min, u_max, d :
        as :meth:`robust_mpc.Epsac.step`.
    """
    _require_linear(ctrl, "build_qp")
    st = ctrl.__dict__
    saved = {k: st[k] for k in ("_xm", "_n_prev", "_predictors", "_step_limits", "_step_bounds_h")}
    st["_predictors"] = copy.deepcopy(saved["_predictors"])
    try:
        (_, _, n_pred, R, ub, held, ylo, yhi, _, _, _, _) = ctrl._prepare(
            y, w, x, u_base, y_min, y_max, u_min, u_max, d
        )
        ybase = ctrl._base_response(ub, held) + n_pred
        e = R - ybase
        constrained = ctrl.mode == "constrained" and ctrl._constrained
        H, g = ctrl._qp_gradient(e)
        if constrained:
            lbx, ubx, lba_s, uba_s = ctrl._input_bounds(ub)
            A_s = ctrl._static_rows()
            A_c, lba_c, uba_c = ctrl._output_rows(ybase, ylo, yhi)
        else:
            nz = ctrl._nz
            lbx, ubx = np.full(nz, -np.inf), np.full(nz, np.inf)
            lbx[ctrl.nU :] = 0.0
            A_s = A_c = np.zeros((0, nz))
            lba_s = uba_s = lba_c = uba_c = np.zeros(0)
    finally:
        st.update(saved)
    n_s = A_s.shape[0]
    blocks = []
    if n_s:
        blocks.append(
            RowBlock(
                "inputs",
                0,
                n_s,
                "input and rate rows that are not plain variable bounds (soft input rows "
                "twice: a U + s_u >= lo, a U - s_u <= hi), offsets of the base sequence removed",
            )
        )
    kind = ctrl.output_constraints if (constrained and ctrl._has_out_rows) else None
    blocks += _output_blocks(ctrl, n_s, kind)
    return CondensedQp(
        H=np.array(H),
        g=np.array(g),
        A=np.vstack([A_s, A_c]),
        lba=np.concatenate([lba_s, lba_c]),
        uba=np.concatenate([uba_s, uba_c]),
        lbx=np.array(lbx),
        ubx=np.array(ubx),
        variables=_variables(ctrl, ctrl._n_slack, ctrl._n_in_slack),
        row_blocks=tuple(blocks),
        n_moves=ctrl.nU,
    )


def parametric_qp(ctrl: Epsac) -> ParametricQp:
    """The controller's condensed QP in parametric form (see the module docstring).

    Needs a :class:`~robust_mpc.LinearModel`, ``base="hold"``, the independent or
    realigned structure alike (``x`` is the model state either way).
    """
    _require_linear(ctrl, "parametric_qp")
    if ctrl.base != "hold":
        raise ProblemDefinitionError(
            f"parametric_qp needs base='hold' (got base={ctrl.base!r}: the shifted base "
            "depends on the previous optimum)"
        )
    nU, nz, nu = ctrl.nU, ctrl._nz, ctrl.nu
    n = ctrl.ny * ctrl.n_rows
    constrained = ctrl.mode == "constrained" and ctrl._constrained
    H, _ = ctrl._qp_gradient(np.zeros(n))
    Gc, W = ctrl.cost_G, ctrl.row_weights
    F = 2.0 * Gc.T * W[None, :]  # g_U = -F (r - ybase)

    def pad(mat: np.ndarray) -> np.ndarray:  # moves' rows -> all nz rows of g
        out = np.zeros((nz, mat.shape[1]))
        out[:nU] = mat
        return out

    ybase_params: dict[str, np.ndarray] = {"x": ctrl._O, "u_prev": ctrl._S_hold, "n": np.eye(n)}
    params: list[tuple[str, int]] = [
        ("x", ctrl.model.nx),
        ("u_prev", nu),
        ("n", n),
        ("r", n),
        ("y_min", n),
        ("y_max", n),
    ]
    if ctrl.measured_disturbance is not None:
        ybase_params["x_d"] = ctrl._Od
        ybase_params["d"] = ctrl._Td
        params += [("x_d", ctrl.measured_disturbance.nx), ("d", ctrl.N2 * ctrl.nd)]
    g_params = {"r": pad(-F), **{p: pad(F @ Y) for p, Y in ybase_params.items()}}
    g_const = np.zeros(nz)
    g_const[nU : nU + ctrl._n_slack] = ctrl.slack_weight[1]
    g_const[nU + ctrl._n_slack :] = ctrl.input_slack_weight[1]

    lbx, ubx = np.full(nz, -np.inf), np.full(nz, np.inf)
    lbx[nU:] = 0.0
    rows, lo0, hi0, lo_u, hi_u, blocks = _input_rows_affine(ctrl) if constrained else _none(nz, nu)
    m_in = rows.shape[0]
    blocks_all = list(blocks)
    A_parts, lba_c, uba_c = [rows], [lo0], [hi0]
    lba_p = {p: [np.zeros((m_in, sz))] for p, sz in params}
    uba_p = {p: [np.zeros((m_in, sz))] for p, sz in params}
    lba_p["u_prev"][0] = lo_u
    uba_p["u_prev"][0] = hi_u
    kind = ctrl.output_constraints if (constrained and ctrl._has_out_rows) else None
    if kind is not None:
        G = ctrl.G
        S = np.zeros((n, ctrl._n_slack))
        if ctrl._n_slack:
            S[np.arange(n), np.repeat(np.arange(ctrl.ny), ctrl.n_rows)] = 1.0
        tail = np.zeros((n, ctrl._n_in_slack))

        def part(p: str, sz: int, own: str) -> np.ndarray:
            """The block of parameter ``p`` in ``own - ybase`` (own: y_min or y_max)."""
            if p == own:
                return np.eye(n)
            Y = ybase_params.get(p)
            return np.zeros((n, sz)) if Y is None else -Y

        if kind == "hard":
            A_parts.append(np.hstack([G, S, tail]))
            lba_c.append(np.zeros(n))
            uba_c.append(np.zeros(n))
            for p, sz in params:
                lba_p[p].append(part(p, sz, "y_min") if p != "y_max" else np.zeros((n, sz)))
                uba_p[p].append(part(p, sz, "y_max") if p != "y_min" else np.zeros((n, sz)))
        else:  # G U + s >= y_min - ybase;  G U - s <= y_max - ybase
            A_parts += [np.hstack([G, S, tail]), np.hstack([G, -S, tail])]
            lba_c += [np.zeros(n), np.full(n, -np.inf)]
            uba_c += [np.full(n, np.inf), np.zeros(n)]
            for p, sz in params:
                zero = np.zeros((n, sz))
                lba_p[p] += [part(p, sz, "y_min") if p != "y_max" else zero, zero]
                uba_p[p] += [zero, part(p, sz, "y_max") if p != "y_min" else zero]
        blocks_all += _output_blocks(ctrl, m_in, kind)
    lba_params = {p: np.vstack(v) for p, v in lba_p.items() if any(np.any(b) for b in v)}
    uba_params = {p: np.vstack(v) for p, v in uba_p.items() if any(np.any(b) for b in v)}
    return ParametricQp(
        H=np.array(H),
        A=np.vstack(A_parts),
        lbx=lbx,
        ubx=ubx,
        g_const=g_const,
        g_params=g_params,
        lba_const=np.concatenate(lba_c),
        lba_params=lba_params,
        uba_const=np.concatenate(uba_c),
        uba_params=uba_params,
        parameters=tuple(params),
        defaults={"y_min": ctrl._ylo_default.copy(), "y_max": ctrl._yhi_default.copy()},
        K=np.array(ctrl._K),
        ybase_params={p: np.array(Y) for p, Y in ybase_params.items()},
        variables=_variables(ctrl, ctrl._n_slack, ctrl._n_in_slack),
        row_blocks=tuple(blocks_all),
        n_moves=nU,
    )


def _none(nz: int, nu: int) -> tuple[Any, ...]:
    z = np.zeros(0)
    return np.zeros((0, nz)), z, z, np.zeros((0, nu)), np.zeros((0, nu)), []


def _input_rows_affine(ctrl: Epsac) -> tuple[Any, ...]:
    """Every input/rate group as a row of ``A``, with bounds affine in ``u_prev`` under the
    held base: ``lo = lo_const + lo_u @ u_prev`` (``hi`` alike)."""
    nU, nz, nu, Nu = ctrl.nU, ctrl._nz, ctrl.nu, ctrl.Nu
    ir = ctrl._inrows
    n_groups = ir.kind.size
    if n_groups == 0:
        return _none(nz, nu)
    # the limit of each group: the tightest of its samples
    if ir.lo_rep is not None and ir.hi_rep is not None:
        lo = np.maximum.reduceat(ir.lo_rep, ir.starts)
        hi = np.minimum.reduceat(ir.hi_rep, ir.starts)
    else:
        lo, hi = ir.lo.copy(), ir.hi.copy()
    rows = np.zeros((n_groups, nz))
    soft_col = np.full(n_groups, -1)
    lin_of_group = {int(g): int(t) for g, t in zip(ir.lin_idx, ir.lin_targets, strict=True)}
    soft_lin = dict(zip(ir.soft_idx.tolist(), ir.soft_input.tolist(), strict=True))
    for gi in range(n_groups):
        if ir.is_bound[gi]:
            rows[gi, ir.target[gi]] = 1.0
        else:
            t = lin_of_group[gi]
            rows[gi, :nU] = ir.A_static[t]
            if t in soft_lin:
                soft_col[gi] = nU + ctrl._n_slack + soft_lin[t]
    # u rows: u_base = u_prev held, so the offset is u_prev[i]; rate rows: offset 0
    off = np.zeros((n_groups, nu))
    u_groups = np.flatnonzero(ir.kind == 0)
    off[u_groups, ir.input[u_groups]] = 1.0
    soft = np.flatnonzero(soft_col >= 0)
    hard_rows = rows.copy()
    lo_h, hi_h, lo_u, hi_u = lo.copy(), hi.copy(), -off, -off.copy()
    if soft.size:
        hard_rows[soft, soft_col[soft]] = 1.0  # a U + s >= lo
        hi_h[soft] = np.inf
        hi_u[soft] = 0.0
        extra = rows[soft].copy()
        extra[np.arange(soft.size), soft_col[soft]] = -1.0  # a U - s <= hi
        hard_rows = np.vstack([hard_rows, extra])
        lo_h = np.concatenate([lo_h, np.full(soft.size, -np.inf)])
        hi_h = np.concatenate([hi_h, hi[soft]])
        lo_u = np.vstack([lo_u, np.zeros((soft.size, nu))])
        hi_u = np.vstack([hi_u, -off[soft]])
    inf_lo, inf_hi = ~np.isfinite(lo_h), ~np.isfinite(hi_h)
    lo_u[inf_lo] = 0.0
    hi_u[inf_hi] = 0.0
    blocks = [
        RowBlock(
            "inputs",
            0,
            hard_rows.shape[0],
            "every input and rate bound group as a row (u rows: u_min - u_prev <= M_j U "
            f"<= u_max - u_prev; rate rows: du_min <= (M_j - M_j-1) U <= du_max); Nu={Nu}",
        )
    ]
    return hard_rows, lo_h, hi_h, lo_u, hi_u, blocks
