"""The input and rate bounds of the EPSAC moves, grouped once (:class:`InputRows`).

With ``du(t+j|t) = (M U)_j`` (move basis ``M``, N2 x Nu per input), the bound of
``u(t+j|t) = u_base(t+j) + M_j U`` is a row ``M_j`` of the moves of one input, and the
bound of the rate ``u(t+j) - u(t+j-1)`` a row ``M_j - M_{j-1}``. Many of those rows are
identical (the paper's last move is held to the end of the horizon): they form one group,
whose bound is the tightest over its samples. A group whose row is one move with
coefficient 1 becomes a variable bound of that move; the others are linear rows. Rows
that ``U`` cannot change are dropped. With soft input bounds (``soft``), every ``u`` group
is a linear row relaxed by the slack of its input (``a U + s_i >= lo``, ``a U - s_i <= hi``);
rate rows stay hard.

The structure is built once; :meth:`InputRows.bounds` computes the numbers of one step
with two ``reduceat`` calls.
"""

from __future__ import annotations

import numpy as np

__all__ = ["InputRows"]


class InputRows:
    """The grouped input and rate rows of the moves (see the module docstring).

    Parameters
    ----------
    M : (N2, Nu) move basis of one input.
    nu : number of inputs.
    u_min, u_max : (nu,) input bounds of the first sample [input unit].
    du_min, du_max : (nu,) rate bounds [input unit per sample].
    u_lo_h, u_hi_h : (N2, nu) input bounds over the horizon, when they vary (else None).
    declared : input bounds were declared (every input gets its rows, so that per-step
        bounds can act).
    soft : relax the input bounds (not the rates) with one slack per input.
    """

    def __init__(
        self,
        M: np.ndarray,
        nu: int,
        *,
        u_min: np.ndarray,
        u_max: np.ndarray,
        du_min: np.ndarray,
        du_max: np.ndarray,
        u_lo_h: np.ndarray | None = None,
        u_hi_h: np.ndarray | None = None,
        declared: bool = False,
        soft: bool = False,
    ) -> None:
        self.M = M
        self.N2, self.Nu = M.shape
        self.nu = nu
        self.nU = nu * self.Nu
        self.u_min, self.u_max, self.du_min, self.du_max = u_min, u_max, du_min, du_max
        self.u_lo_h, self.u_hi_h = u_lo_h, u_hi_h
        self.declared = declared
        self.soft = soft
        self._free_bounds: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        #: the last (ub, u_prev, nz, bounds) of :meth:`bounds`, reused while they repeat
        self._last: tuple[np.ndarray, np.ndarray, int, tuple[np.ndarray, ...]] | None = None
        N2, Nu = self.N2, self.Nu
        D = np.vstack([M[:1], np.diff(M, axis=0)])  # rate rows: M_j - M_{j-1}, M_{-1} = 0
        self.groups: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
        for kind, R in (("u", M), ("du", D)):
            groups: dict[bytes, list[int]] = {}
            for j in range(N2):
                if not np.any(R[j]):
                    continue  # a row that U cannot change
                groups.setdefault(np.round(R[j], 14).tobytes(), []).append(j)
            self.groups[kind] = [(R[idx[0]].copy(), np.array(idx)) for idx in groups.values()]
        # per (kind, input): unit rows become variable bounds, the others linear rows.
        # Flattened so that a step computes every group's offset with two reduceat calls.
        soft_u = self.soft
        kinds: list[int] = []
        inputs: list[int] = []
        targets: list[int] = []
        is_bound: list[bool] = []
        samples: list[np.ndarray] = []
        lin_rows: list[np.ndarray] = []
        lin_soft: list[int] = []  # per linear row: the input whose slack relaxes it, or -1
        for code, kind in enumerate(("u", "du")):
            if kind == "u":
                lo = self.u_min if self.u_lo_h is None else self.u_lo_h.min(axis=0)
                hi = self.u_max if self.u_hi_h is None else self.u_hi_h.max(axis=0)
            else:
                lo, hi = self.du_min, self.du_max
            for i in range(self.nu):
                declared = kind == "u" and self.declared
                if not (declared or np.isfinite(lo[i]) or np.isfinite(hi[i])):
                    continue
                for row, idx in self.groups[kind]:
                    nz = np.nonzero(row)[0]
                    kinds.append(code)
                    inputs.append(i)
                    samples.append(idx)
                    if nz.size == 1 and row[nz[0]] == 1.0 and not (soft_u and kind == "u"):
                        is_bound.append(True)
                        targets.append(i * Nu + int(nz[0]))
                    else:
                        is_bound.append(False)
                        targets.append(len(lin_rows))
                        full = np.zeros(self.nU)
                        full[i * Nu : (i + 1) * Nu] = row
                        lin_rows.append(full)
                        lin_soft.append(i if (soft_u and kind == "u") else -1)
        self.kind = np.array(kinds, dtype=int)
        self.input = np.array(inputs, dtype=int)
        self.target = np.array(targets, dtype=int)
        self.is_bound = np.array(is_bound, dtype=bool)
        lengths = np.array([len(x) for x in samples], dtype=int)
        self.starts = (
            np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(int)
            if samples
            else np.zeros(0, int)
        )
        self.samples = np.concatenate(samples) if samples else np.zeros(0, int)
        self.kind_rep = np.repeat(self.kind, lengths)
        self.input_rep = np.repeat(self.input, lengths)
        lims_lo = np.stack([self.u_min, self.du_min])
        lims_hi = np.stack([self.u_max, self.du_max])
        self.lo = lims_lo[self.kind, self.input] if samples else np.zeros(0)
        self.hi = lims_hi[self.kind, self.input] if samples else np.zeros(0)
        self.flat = (self.kind_rep * self.N2 + self.samples) * self.nu + self.input_rep
        # bounds per sample (horizon-varying input bounds, per-step bounds): the entries of
        # kind u index the (N2, nu) arrays at _ig_u_flat
        self.u_mask = self.kind_rep == 0
        self.u_flat = (self.samples * self.nu + self.input_rep)[self.u_mask]
        self.lo_rep: np.ndarray | None = None
        self.hi_rep: np.ndarray | None = None
        if self.u_lo_h is not None and self.u_hi_h is not None:
            self.lo_rep, self.hi_rep = self.per_sample_limits(self.u_lo_h, self.u_hi_h)
        bnd_idx = np.flatnonzero(self.is_bound)
        order = bnd_idx[np.argsort(self.target[bnd_idx], kind="stable")]
        tgt = self.target[order]
        first = np.r_[True, tgt[1:] != tgt[:-1]] if tgt.size else np.zeros(0, bool)
        self.bt_order, self.bt_starts, self.bt_targets = order, np.flatnonzero(first), tgt[first]
        self.lin_idx = np.flatnonzero(~self.is_bound)
        self.lin_targets = self.target[self.lin_idx]
        self.n_lin_base = len(lin_rows)
        self.A_static = np.array(lin_rows).reshape(self.n_lin_base, self.nU)
        soft_rows = np.array(lin_soft, dtype=int)
        self.soft_idx = np.flatnonzero(soft_rows >= 0)
        self.soft_input = soft_rows[self.soft_idx]
        self.n_in_slack = self.nu if self.soft_idx.size else 0
        # soft rows appear twice in the QP: a U + s_i >= lo and a U - s_i <= hi
        self.A_lin = np.vstack([self.A_static, self.A_static[self.soft_idx]])
        self.n_lin = self.A_lin.shape[0]
        self.n_bound_groups = int(self.is_bound.sum())
        self.has_rate = bool(np.any(self.kind_rep == 1))  # rows that depend on u_prev

    def per_sample_limits(
        self, lo_h: np.ndarray, hi_h: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The limit of every (group, sample) entry for (N2, nu) input bounds."""
        lo_rep = np.where(self.kind_rep == 0, 0.0, self.du_min[self.input_rep])
        hi_rep = np.where(self.kind_rep == 0, 0.0, self.du_max[self.input_rep])
        lo_rep[self.u_mask] = lo_h.reshape(-1)[self.u_flat]
        hi_rep[self.u_mask] = hi_h.reshape(-1)[self.u_flat]
        return lo_rep, hi_rep

    def static_rows(self, nz: int, n_slack: int) -> np.ndarray:
        """The input/rate rows that are not plain variable bounds, (n_lin, nz): the moves'
        columns, zero output-slack columns (``n_slack``), and the input-slack columns of the
        soft rows (after the output slacks)."""
        A_s = np.zeros((self.n_lin, nz))
        A_s[:, : self.nU] = self.A_lin
        if self.soft_idx.size:
            n_base, col = self.n_lin_base, self.nU + n_slack + self.soft_input
            A_s[self.soft_idx, col] = 1.0  # a U + s_i >= lo
            A_s[n_base + np.arange(self.soft_idx.size), col] = -1.0  # a U - s_i <= hi
        return A_s

    def bounds(
        self,
        ub: np.ndarray,
        u_prev: np.ndarray,
        nz: int,
        step_limits: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Variable bounds ``(lbx, ubx)`` of ``z`` (``nz`` variables: the moves, then slacks
        >= 0) and the bounds ``(lba, uba)`` of :meth:`static_rows` for the base sequence
        ``ub`` (N2, nu) after ``u_prev``; ``step_limits``: per-sample limits of this step
        (from :meth:`per_sample_limits`)."""
        if self.samples.size == 0:
            # no input or rate bound: the same (read-only) arrays at every step
            if self._free_bounds is None or self._free_bounds[0].size != nz:
                lbx = np.full(nz, -np.inf)
                lbx[self.nU :] = 0.0  # slacks
                parts = (lbx, np.full(nz, np.inf), np.empty(0), np.empty(0))
                for a in parts:
                    a.flags.writeable = False
                self._free_bounds = parts
            return self._free_bounds
        last = self._last
        if (
            step_limits is None
            and last is not None
            and last[2] == nz
            and (last[0] == ub).all()
            and (not self.has_rate or (last[1] == u_prev).all())
        ):
            return last[3]  # type: ignore[return-value]
        out = self._compute_bounds(ub, u_prev, nz, step_limits)
        for a in out:
            a.flags.writeable = False
        self._last = (ub.copy(), u_prev.copy(), nz, out) if step_limits is None else None
        return out

    def _compute_bounds(
        self,
        ub: np.ndarray,
        u_prev: np.ndarray,
        nz: int,
        step_limits: tuple[np.ndarray, np.ndarray] | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        lbx = np.full(nz, -np.inf)
        ubx = np.full(nz, np.inf)
        if nz > self.nU:
            lbx[self.nU :] = 0.0
        n_lin = self.n_lin_base
        lba = np.empty(n_lin)
        uba = np.empty(n_lin)
        offs = np.empty((2, self.N2, self.nu))
        offs[0] = ub
        offs[1, 0] = ub[0] - u_prev
        offs[1, 1:] = ub[1:] - ub[:-1]
        vals = offs.ravel().take(self.flat)
        limits = (
            step_limits
            if step_limits is not None
            else ((self.lo_rep, self.hi_rep) if self.lo_rep is not None else None)
        )
        if limits is None:
            lo = self.lo - np.minimum.reduceat(vals, self.starts)
            hi = self.hi - np.maximum.reduceat(vals, self.starts)
        else:  # per-sample limits: the tightest of the group's samples
            lo = np.maximum.reduceat(limits[0] - vals, self.starts)
            hi = np.minimum.reduceat(limits[1] - vals, self.starts)
        if self.bt_targets.size:
            order = self.bt_order
            lbx[self.bt_targets] = np.maximum(
                lbx[self.bt_targets], np.maximum.reduceat(lo[order], self.bt_starts)
            )
            ubx[self.bt_targets] = np.minimum(
                ubx[self.bt_targets], np.minimum.reduceat(hi[order], self.bt_starts)
            )
        lba[self.lin_targets] = lo[self.lin_idx]
        uba[self.lin_targets] = hi[self.lin_idx]
        if self.soft_idx.size:
            soft = self.soft_idx
            uba_soft = uba[soft].copy()
            uba[soft] = np.inf
            lba = np.concatenate([lba, np.full(soft.size, -np.inf)])
            uba = np.concatenate([uba, uba_soft])
        return lbx, ubx, lba, uba
