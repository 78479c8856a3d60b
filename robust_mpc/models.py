"""Prediction models: discrete linear state space and nonlinear CasADi ODEs.

Conventions (see ``docs/conventions.md``):

* discrete time ``x(t+1) = A x(t) + B u(t)``, ``y(t) = C x(t) + D u(t)``;
* continuous models are discretised by zero-order hold at the sampling period ``Ts`` [s];
* impulse coefficients ``h_k = C A^(k-1) B`` for ``k >= 1`` and ``h_0 = D``; step coefficients
  ``g_k = h_0 + h_1 + ... + h_k`` (``= h_1 + ... + h_k`` for strictly proper models);
* dead time: seconds on continuous models, whole samples on discrete ones, discretised
  exactly and kept as delay-line states of the realisation (``docs/delays.md``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg
import scipy.signal

from . import _validation as v
from .exceptions import ProblemDefinitionError

__all__ = ["LinearModel", "NonlinearModel", "Model"]


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation through the matrix exponential of ``[[A, B], [0, 0]]``."""
    nx, nu = B.shape
    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx] = A * Ts
    M[:nx, nx:] = B * Ts
    E = scipy.linalg.expm(M)
    return E[:nx, :nx], E[:nx, nx:]


# ---------------------------------------------------------------------------- dead time

#: the longest dead time a model accepts [samples]: each sample of delay line is a state of
#: the realisation (dense matrices), so a longer dead time asks for a slower sampling
MAX_DELAY_SAMPLES = 1000
_INTEGRAL_TOL = 1e-9  # a delay within this many samples of a whole number is that number


def _delay_samples(
    name: str,
    value: Any,
    shape: tuple[int, ...],
    *,
    Ts: float,
    continuous: bool,
) -> np.ndarray:
    """Validated dead time(s) in samples (float array of ``shape``).

    ``value`` is in seconds for a continuous model (divided by ``Ts``), in samples for a
    discrete one (whole numbers only). A value within ``_INTEGRAL_TOL`` of a whole number
    of samples is that number (``0.3 / 0.1`` is 3 samples, not 2.9999999999999996).
    """
    unit = "s" if continuous else "samples"
    try:
        kind = np.asarray(value).dtype.kind
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ProblemDefinitionError(
            f"{name} must be a number of {unit} or an array of them (got {v._short(value)})"
        ) from exc
    if kind not in "iuf":  # booleans, strings and objects are not dead times
        raise ProblemDefinitionError(f"{name} must be a number of {unit} (got {value!r})")
    want = "a scalar" + (f" or an array of shape {shape}" if shape != (1,) else "")
    if arr.ndim == 0:
        arr = np.full(shape, float(arr))
    elif arr.shape != shape and not (
        arr.size == int(np.prod(shape)) and (arr.size == 1 or (arr.ndim == 1 and 1 in shape))
    ):  # a 1x1 in any layout; a plain list for a one-input or one-output transfer matrix
        raise ProblemDefinitionError(f"{name} must be {want} (got shape {arr.shape})")
    arr = arr.reshape(shape)
    if not np.all(np.isfinite(arr)):
        raise ProblemDefinitionError(
            f"{name} must contain only finite numbers of {unit} (got {v._short(value)})"
        )
    if np.any(arr < 0):
        idx = tuple(int(i) for i in np.argwhere(arr < 0)[0])
        raise ProblemDefinitionError(
            f"{name} must be >= 0 {unit} (got {name}{list(idx)}={arr[idx]:g})"
        )
    samples = arr / Ts if continuous else arr
    whole = np.round(samples)
    near = np.abs(samples - whole) <= _INTEGRAL_TOL * np.maximum(1.0, whole)
    if not continuous and not np.all(near):
        idx = tuple(int(i) for i in np.argwhere(~near)[0])
        raise ProblemDefinitionError(
            f"{name} of a discrete model counts samples and must be a whole number "
            f"(got {name}{list(idx)}={arr[idx]:g} samples, i.e. {arr[idx] * Ts:g} s at "
            f"Ts={Ts:g} s); a fraction of a sample needs the delay in seconds on a continuous "
            "model (from_continuous, or from_transfer_function with domain='s')"
        )
    samples = np.where(near, whole, samples)
    if np.any(samples > MAX_DELAY_SAMPLES):
        idx = tuple(int(i) for i in np.argwhere(samples > MAX_DELAY_SAMPLES)[0])
        raise ProblemDefinitionError(
            f"{name} must be at most {MAX_DELAY_SAMPLES} samples, each a state of the model "
            f"(got {name}{list(idx)} = {samples[idx]:g} samples at Ts={Ts:g} s); sample slower"
        )
    return samples


def _delay_Ts(Ts: Any, *names: str) -> float:
    """``Ts`` validated for a model with dead time (the message names the delay)."""
    if Ts is None:
        raise ProblemDefinitionError(
            f"{' / '.join(names)} needs the sampling period: Ts must be a positive number "
            "[s] (got None)"
        )
    return v.positive_float("Ts", Ts, unit=" [s]")


def _split(samples: float) -> tuple[int, float]:
    """Whole samples and fraction of a dead time (the fraction is 0 or in (0, 1))."""
    d = int(np.floor(samples))
    return d, float(samples - d)


@dataclass
class _Tapped:
    """A delay-free part whose inputs enter through taps of per-input delay lines.

    ``x_f(t+1) = Phi x_f(t) + sum_m B[m] u(t-m)``; the pre-output
    ``p(t) = C x_f(t) + sum_m D[m] u(t-m)``; output ``i`` is ``p_i(t - out[i])``.
    """

    Phi: np.ndarray
    C: np.ndarray
    nu: int
    out: np.ndarray
    B: dict[int, np.ndarray] = field(default_factory=dict)
    D: dict[int, np.ndarray] = field(default_factory=dict)

    def add_B(self, tap: int, rows: slice, col: int, vec: np.ndarray) -> None:
        mat = self.B.setdefault(tap, np.zeros((self.Phi.shape[0], self.nu)))
        mat[rows, col] += vec

    def add_D(self, tap: int, row: int, col: int, val: float) -> None:
        if val != 0.0:
            mat = self.D.setdefault(tap, np.zeros((self.C.shape[0], self.nu)))
            mat[row, col] += val

    def assemble(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[int, ...]]:
        """``(A, B, C, D, input_lines)`` of the realisation with the delay lines as states:
        ``[x_f, u_0(t-1..t-L_0), u_1(t-1..), ..., p_0(t-1..t-out_0), ...]``."""
        nf, nu, ny = self.Phi.shape[0], self.nu, self.C.shape[0]
        lines = np.zeros(nu, dtype=int)
        for taps in (self.B, self.D):
            for m, mat in taps.items():
                for col in np.flatnonzero(np.any(mat != 0, axis=0)):
                    lines[col] = max(lines[col], m)
        in_off = nf + np.concatenate([[0], np.cumsum(lines)[:-1]]).astype(int)
        n_in = int(lines.sum())
        out_off = nf + n_in + np.concatenate([[0], np.cumsum(self.out)[:-1]]).astype(int)
        nx = nf + n_in + int(self.out.sum())
        A, B = np.zeros((nx, nx)), np.zeros((nx, nu))
        C, D = np.zeros((ny, nx)), np.zeros((ny, nu))
        A[:nf, :nf] = self.Phi
        Cp, Dp = np.zeros((ny, nx)), np.zeros((ny, nu))
        Cp[:, :nf] = self.C
        for m, mat in self.B.items():
            if m == 0:
                B[:nf] += mat
            else:
                for col in np.flatnonzero(np.any(mat != 0, axis=0)):
                    A[:nf, in_off[col] + m - 1] += mat[:, col]
        for m, mat in self.D.items():
            if m == 0:
                Dp += mat
            else:
                for col in np.flatnonzero(np.any(mat != 0, axis=0)):
                    Cp[:, in_off[col] + m - 1] += mat[:, col]
        for j in range(nu):  # u_j(t-1) <- u_j(t); u_j(t-m-1) <- u_j(t-m)
            if lines[j]:
                B[in_off[j], j] = 1.0
                for m in range(1, lines[j]):
                    A[in_off[j] + m, in_off[j] + m - 1] = 1.0
        for i in range(ny):  # p_i(t-1) <- p_i(t); y_i = p_i(t - out_i)
            L = int(self.out[i])
            if L == 0:
                C[i], D[i] = Cp[i], Dp[i]
                continue
            A[out_off[i]] = Cp[i]
            B[out_off[i]] = Dp[i]
            for m in range(1, L):
                A[out_off[i] + m, out_off[i] + m - 1] = 1.0
            C[i, out_off[i] + L - 1] = 1.0
        return A, B, C, D, tuple(int(x) for x in lines)


def _continuous_input_taps(
    tap: _Tapped,
    A: np.ndarray,
    B: np.ndarray,
    rows: slice,
    cols: Sequence[int],
    delay: Any,
    Ts: float,
) -> list[int]:
    """Add the exact ZOH of ``xdot = A x + sum_j B[:, j] u_cols[j](t - delay[j] Ts)`` to
    ``tap`` (states ``rows``); returns the tap at which each column's feedthrough enters.

    A dead time of ``d + f`` samples (``0 < f < 1``) splits the sample: over its first
    ``f Ts`` the state sees ``u(t-d-1)``, over the remaining ``(1-f) Ts`` it sees
    ``u(t-d)``, so ``x(t+1) = Phi x(t) + Gamma(Ts-fTs) u(t-d) + e^(A(Ts-fTs)) Gamma(fTs)
    u(t-d-1)`` with ``Gamma(s) = int_0^s e^(A r) dr B`` (the modified z-transform).
    """
    _, Gam = zoh(A, B, Ts)
    d_taps = []
    for k, j in enumerate(cols):
        d, f = _split(float(delay[k]))
        if f == 0.0:
            tap.add_B(d, rows, j, Gam[:, k])
            d_taps.append(d)
            continue
        Phi_tau, G_tau = zoh(A, B[:, k : k + 1], (1.0 - f) * Ts)
        _, G_eps = zoh(A, B[:, k : k + 1], f * Ts)
        tap.add_B(d, rows, j, G_tau[:, 0])
        tap.add_B(d + 1, rows, j, (Phi_tau @ G_eps)[:, 0])
        d_taps.append(d + 1)
    return d_taps


@dataclass(frozen=True, eq=False)
class LinearModel:
    """A discrete linear time-invariant model ``x+ = A x + B u``, ``y = C x + D u``.

    Use :meth:`from_continuous` for a continuous model (zero-order hold) and
    :meth:`from_transfer_function` for (MIMO) transfer functions.

    A model with dead time keeps its delay lines as states. ``A``, ``B``, ``C``, ``D`` are
    the realisation the prediction uses (the delay-free states first, then the past inputs
    ``u_j(t-1), ..., u_j(t-L_j)`` of each input, then the past outputs of each delayed
    output), so that the model state holds the inputs already sent and not yet seen.
    :attr:`delay` (per channel), :attr:`delay_free`, :meth:`min_dead_time`,
    :meth:`response_onset` and :meth:`split_state` expose the delay structure.

    Parameters
    ----------
    A, B, C, D : array_like
        discrete-time matrices of shapes (nx, nx), (nx, nu), (ny, nx), (ny, nu). ``D``
        defaults to zeros.
    Ts : float
        sampling period [s], > 0.
    input_delay : int or sequence of int, optional
        dead time of each input [samples], a whole number >= 0 (one for all inputs, or one
        per input).
    output_delay : int or sequence of int, optional
        dead time of each output [samples].
    delay : int, optional
        the same dead time on every channel [samples] (shorthand for ``input_delay``).
    name : str
        label used in logs and plots.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Ts: float
    name: str = ""
    _has_feedthrough: bool = field(init=False, repr=False, compare=False)
    _delay: np.ndarray = field(init=False, repr=False, compare=False)
    _free: LinearModel | None = field(init=False, repr=False, compare=False)
    _lines: tuple[tuple[int, ...], tuple[int, ...]] = field(init=False, repr=False, compare=False)

    def __init__(
        self,
        A: Any,
        B: Any,
        C: Any,
        D: Any = None,
        *,
        Ts: float,
        input_delay: Any = None,
        output_delay: Any = None,
        delay: Any = None,
        name: str = "",
    ) -> None:
        delayed = _any_given(input_delay, output_delay, delay)
        A_ = v.as_matrix("A", A)
        if A_.shape[0] != A_.shape[1]:
            raise ProblemDefinitionError(f"A must be square (got shape {A_.shape})")
        nx = A_.shape[0]
        B_ = v.as_matrix("B", B, (nx, None))
        C_ = v.as_matrix("C", C, (None, nx))
        nu, ny = B_.shape[1], C_.shape[0]
        D_ = np.zeros((ny, nu)) if D is None else v.as_matrix("D", D, (ny, nu))
        Ts_ = _delay_Ts(Ts, *delayed) if delayed else v.positive_float("Ts", Ts, unit=" [s]")
        self._set(A_, B_, C_, D_, Ts_, str(name))
        if delayed:
            din, dout = _state_space_delays(
                input_delay, output_delay, delay, nu, ny, Ts=Ts_, continuous=False
            )
            tap = _Tapped(Phi=A_, C=C_, nu=nu, out=dout.astype(int))
            for j in range(nu):
                tap.add_B(int(din[j]), slice(None), j, B_[:, j])
                for i in range(ny):
                    tap.add_D(int(din[j]), i, j, float(D_[i, j]))
            free = LinearModel(A_, B_, C_, D_, Ts=Ts_, name=str(name))
            self._set_delayed(tap, free, din[None, :] + dout[:, None])

    def _set(
        self, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, Ts: float, name: str
    ) -> None:
        object.__setattr__(self, "A", _readonly(A))
        object.__setattr__(self, "B", _readonly(B))
        object.__setattr__(self, "C", _readonly(C))
        object.__setattr__(self, "D", _readonly(D))
        object.__setattr__(self, "_has_feedthrough", bool(np.any(D)))
        object.__setattr__(self, "Ts", Ts)
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "_delay", _readonly(np.zeros(D.shape)))
        object.__setattr__(self, "_free", None)
        object.__setattr__(self, "_lines", ((0,) * D.shape[1], (0,) * D.shape[0]))

    def _set_delayed(self, tap: _Tapped, free: LinearModel, delay: np.ndarray) -> None:
        """Replace the matrices by the realisation of ``tap`` (delay lines as states)."""
        if not np.any(delay):
            return
        A, B, C, D, lines = tap.assemble()
        self._set(A, B, C, D, self.Ts, self.name)
        object.__setattr__(self, "_delay", _readonly(delay))
        object.__setattr__(self, "_free", free)
        object.__setattr__(self, "_lines", (lines, tuple(int(x) for x in tap.out)))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_discrete(
        cls,
        A: Any,
        B: Any,
        C: Any,
        D: Any = None,
        *,
        Ts: float,
        input_delay: Any = None,
        output_delay: Any = None,
        delay: Any = None,
        name: str = "",
    ) -> LinearModel:
        """The model from discrete-time matrices (same as the constructor); dead times in
        samples (whole numbers)."""
        return cls(
            A,
            B,
            C,
            D,
            Ts=Ts,
            input_delay=input_delay,
            output_delay=output_delay,
            delay=delay,
            name=name,
        )

    @classmethod
    def from_continuous(
        cls,
        A: Any,
        B: Any,
        C: Any,
        D: Any = None,
        *,
        Ts: float,
        input_delay: Any = None,
        output_delay: Any = None,
        delay: Any = None,
        name: str = "",
    ) -> LinearModel:
        """Discretise ``xdot = A x + B u(t - tau_in)``, ``y_i(t) = (C x + D u)_i(t - tau_out_i)``
        by zero-order hold at ``Ts`` [s].

        Parameters
        ----------
        A, B, C, D : array_like
            continuous-time matrices (``D`` defaults to zeros).
        Ts : float
            sampling period [s].
        input_delay : float or sequence of float, optional
            dead time of each input [s], >= 0 (one value or one per input).
        output_delay : float or sequence of float, optional
            dead time of each output [s], >= 0.
        delay : float, optional
            the same dead time on every channel [s] (shorthand for ``input_delay``).

        Notes
        -----
        A dead time that is not a multiple of ``Ts`` is discretised exactly (the input
        held over a sample reaches the state in two parts: the modified z-transform); a
        fractional output dead time samples the delay-free output between two samples.
        """
        delayed = _any_given(input_delay, output_delay, delay)
        A_ = v.as_matrix("A", A)
        if A_.shape[0] != A_.shape[1]:
            raise ProblemDefinitionError(f"A must be square (got shape {A_.shape})")
        B_ = v.as_matrix("B", B, (A_.shape[0], None))
        Ts_ = _delay_Ts(Ts, *delayed) if delayed else v.positive_float("Ts", Ts, unit=" [s]")
        Ad, Bd = zoh(A_, B_, Ts_)
        model = cls(Ad, Bd, C, D, Ts=Ts_, name=name)
        if not delayed:
            return model
        C_, D_ = model.C, model.D
        ny, nu = D_.shape
        din, dout = _state_space_delays(
            input_delay, output_delay, delay, nu, ny, Ts=Ts_, continuous=True
        )
        tap = _Tapped(Phi=Ad, C=np.array(C_), nu=nu, out=np.zeros(ny, dtype=int))
        d_taps = _continuous_input_taps(tap, A_, B_, slice(None), range(nu), din, Ts_)
        for i in range(ny):
            d, f = _split(float(dout[i]))
            if f == 0.0:
                tap.out[i] = d
                for j in range(nu):
                    tap.add_D(d_taps[j], i, j, float(D_[i, j]))
                continue
            _fractional_output(tap, A_, B_, C_[i], D_[i], i, din, d, f, Ts_)
        model._set_delayed(
            tap, cls(Ad, Bd, C_, D_, Ts=Ts_, name=name), din[None, :] + dout[:, None]
        )
        return model

    @classmethod
    def from_transfer_function(
        cls,
        num: Any,
        den: Any,
        *,
        Ts: float,
        domain: str = "s",
        delay: Any = None,
        name: str = "",
    ) -> LinearModel:
        """A model from transfer functions.

        Parameters
        ----------
        num, den : sequence of float, or nested lists ``[ny][nu]`` of them
            polynomial coefficients, highest power first. SISO: ``num=[1, 2]``,
            ``den=[1, 3, 2]``. MIMO: ``num[i][j]``, ``den[i][j]`` from input j to output i.
        Ts : float
            sampling period [s].
        domain : {"s", "z"}
            ``"s"``: continuous transfer functions, discretised by zero-order hold;
            ``"z"``: discrete transfer functions in powers of ``z``.
        delay : float or array_like of shape (ny, nu), optional
            dead time ``e^(-theta s)`` (``z^-d``) of every channel or of each channel
            ``[i][j]``: seconds for ``domain="s"`` (any value >= 0, exact also when not a
            multiple of ``Ts``), samples for ``domain="z"`` (whole numbers).
        """
        domain = v.choice("domain", domain, ("s", "z"))
        Ts_ = (
            _delay_Ts(Ts, "delay") if delay is not None else v.positive_float("Ts", Ts, unit=" [s]")
        )
        num_m, den_m = _tf_matrix("num", num), _tf_matrix("den", den)
        if len(num_m) != len(den_m) or any(
            len(a) != len(b) for a, b in zip(num_m, den_m, strict=True)
        ):
            raise ProblemDefinitionError(
                "num and den must have the same [ny][nu] layout "
                f"(got num {[len(r) for r in num_m]}, den {[len(r) for r in den_m]})"
            )
        ny, nu = len(num_m), len(num_m[0])
        samples = (
            None
            if delay is None
            else _delay_samples("delay", delay, (ny, nu), Ts=Ts_, continuous=domain == "s")
        )
        blocks = _tf_blocks(num_m, den_m)
        A, B, C, D = _block_realisation(blocks, ny, nu)
        if domain == "s":
            free = cls.from_continuous(A, B, C, D, Ts=Ts_, name=name)
        else:
            free = cls(A, B, C, D, Ts=Ts_, name=name)
        if samples is None or not np.any(samples):
            return free
        nf = max(1, sum(b[2].shape[0] for b in blocks))  # the dummy state of a pure gain
        Phi = np.zeros((nf, nf))
        tap = _Tapped(Phi=Phi, C=np.zeros((ny, nf)), nu=nu, out=np.zeros(ny, dtype=int))
        row = 0
        for i, j, a, b, c, d in blocks:
            rows = slice(row, row + a.shape[0])
            tap.C[i, rows] = c[0]
            if domain == "s":
                Phi[rows, rows] = zoh(a, b, Ts_)[0]
                d_tap = _continuous_input_taps(tap, a, b, rows, [j], [samples[i, j]], Ts_)[0]
            else:
                Phi[rows, rows] = a
                d_tap = int(samples[i, j])
                tap.add_B(d_tap, rows, j, b[:, 0])
            tap.add_D(d_tap, i, j, d)
            row += a.shape[0]
        model = cls(free.A, free.B, free.C, free.D, Ts=Ts_, name=name)
        model._set_delayed(tap, free, samples)
        return model

    # ------------------------------------------------------------------ properties
    @property
    def nx(self) -> int:
        return int(self.A.shape[0])

    @property
    def nu(self) -> int:
        return int(self.B.shape[1])

    @property
    def ny(self) -> int:
        return int(self.C.shape[0])

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A`` (discrete poles)."""
        return np.linalg.eigvals(self.A)

    @property
    def is_stable(self) -> bool:
        return bool(np.all(np.abs(self.poles) < 1.0))

    # ------------------------------------------------------------------ dead time
    @property
    def delay(self) -> np.ndarray:
        """Dead time of each channel, (ny, nu) [samples]: from input j to output i.

        Whole numbers for a discrete model; a continuous dead time that is not a multiple
        of ``Ts`` gives a fraction (``theta / Ts``). Zeros without dead time.
        """
        return self._delay

    @property
    def dead_time(self) -> np.ndarray:
        """Dead time of each channel, (ny, nu) [s] (``delay * Ts``)."""
        return _readonly(self._delay * self.Ts)

    @property
    def has_delay(self) -> bool:
        """True when some channel has dead time."""
        return self._free is not None

    @property
    def delay_free(self) -> LinearModel:
        """The model without its dead time (``self`` when it has none); its states are the
        first ``delay_free.nx`` states of this model."""
        return self if self._free is None else self._free

    @property
    def delay_lines(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """Lengths of the delay lines kept as states: ``(per input, per output)``
        [samples]. Input line ``j`` holds ``u_j(t-1), ..., u_j(t-L_j)``."""
        return self._lines

    def min_dead_time(self) -> np.ndarray:
        """Smallest dead time per output over the inputs that act on it, (ny,) int
        [whole samples]. ``y_i(t+k)`` does not depend on ``u(t)`` for any ``k`` up to this
        value, beyond the model's own lag (0 for an output no input moves)."""
        acts = self._acting_channels()
        whole = np.floor(self._delay).astype(int)
        out = np.zeros(self.ny, dtype=int)
        for i in range(self.ny):
            if acts[i].any():
                out[i] = int(whole[i, acts[i]].min())
        return out

    def response_onset(self) -> np.ndarray:
        """Per output, the first ``k >= 0`` at which ``u(t)`` can move ``y_i(t+k)``, (ny,)
        int [samples]; -1 for an output no input moves.

        ``h_k = 0`` exactly for ``k`` below it (``h_0 = D``): a prediction window
        ``y(t+N1..t+N2)`` sees a move of output ``i`` only when ``N2 >= max(1, onset_i)``.
        From the delay structure: a channel with ``d`` whole samples of dead time starts
        ``d`` samples after its delay-free part; a fraction of a sample more starts it at
        ``d + 1`` (the held input reaches the continuous channel within that sample).
        """
        free = self.delay_free
        h = np.concatenate([free.D[None], free.impulse_response(free.nx + 1)], axis=0)
        nz = h != 0.0  # (nx+2, ny, nu); Cayley-Hamilton: all zero means a zero channel
        whole = np.floor(self._delay).astype(int)
        frac = self._delay != whole
        out = np.full(self.ny, -1, dtype=int)
        for i in range(self.ny):
            starts = [
                int(whole[i, j]) + (1 if frac[i, j] else int(np.argmax(nz[:, i, j])))
                for j in range(self.nu)
                if nz[:, i, j].any()
            ]
            if starts:
                out[i] = min(starts)
        return out

    def check_horizon(self, N2: int) -> None:
        """Raise :class:`~robust_mpc.exceptions.ProblemDefinitionError` when the prediction
        window ``y(t+1) .. y(t+N2)`` cannot see a move of some output: ``N2`` must reach
        :meth:`response_onset` of every output an input moves (dead time included)."""
        N2 = v.integer("N2", N2, minimum=1)
        onset = self.response_onset()
        dead = self.min_dead_time()
        for i in range(self.ny):
            need = max(1, int(onset[i]))
            if onset[i] >= 0 and N2 < need:
                raise ProblemDefinitionError(
                    f"prediction horizon must reach past the dead time: N2 >= {need} for "
                    f"output {i} (dead time {int(dead[i])} samples, a move shows first in "
                    f"y(t+{need})) (got N2={N2})"
                )

    def _acting_channels(self) -> np.ndarray:
        """(ny, nu) bool: channel (i, j) of the delay-free part is not identically zero."""
        free = self.delay_free
        h = np.concatenate([free.D[None], free.impulse_response(free.nx + 1)], axis=0)
        return np.asarray(np.any(h != 0.0, axis=0))

    def split_state(
        self, x: Any
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
        """``(x_free, inputs, outputs)``: the delay-free state, the past inputs of each
        input line ``[u_j(t-1), ..., u_j(t-L_j)]`` (sent, not yet seen by the delay-free
        part) and the past delay-free outputs of each output line ``[p_i(t-1), ...,
        p_i(t-L_i)]`` (``y_i(t) = p_i(t-L_i)``)."""
        xs = v.as_vector("x", x, self.nx)
        nf = self.delay_free.nx
        pos = nf
        lines_in, lines_out = [], []
        for L in self._lines[0]:
            lines_in.append(xs[pos : pos + L].copy())
            pos += L
        for L in self._lines[1]:
            lines_out.append(xs[pos : pos + L].copy())
            pos += L
        return xs[:nf].copy(), tuple(lines_in), tuple(lines_out)

    def delayed_state(self, x_free: Any = None, u_past: Any = 0.0) -> np.ndarray:
        """The state of this model after the delay-free state has rested at ``x_free``
        (default zeros) under the constant input ``u_past`` (nu,): every input line holds
        ``u_past``, every output line the output ``x_free`` and ``u_past`` give. With
        ``x_free`` the equilibrium of ``u_past`` this is the model's equilibrium, the
        ``x0`` to give a controller started with ``u0 = u_past``."""
        free = self.delay_free
        xf = np.zeros(free.nx) if x_free is None else v.as_vector("x_free", x_free, free.nx)
        u = v.as_vector("u_past", u_past, self.nu)
        if self._free is None:
            return xf
        x = np.zeros(self.nx)
        x[: free.nx] = xf
        pos = free.nx
        for j, L in enumerate(self._lines[0]):
            x[pos : pos + L] = u[j]
            pos += L
        # the output lines: run the realisation long enough to fill them
        for _ in range(max(self._lines[1], default=0)):
            nxt = self.step(x, u)
            nxt[: free.nx] = xf
            x = nxt
        return x

    # ------------------------------------------------------------------ responses
    def impulse_response(self, n: int) -> np.ndarray:
        """``h_1 .. h_n`` as an array of shape (n, ny, nu), ``h_k = C A^(k-1) B``."""
        n = v.integer("n", n, minimum=1)
        out = np.empty((n, self.ny, self.nu))
        AkB = np.array(self.B)
        for k in range(n):
            out[k] = self.C @ AkB
            AkB = self.A @ AkB
        return out

    def step_response(self, n: int) -> np.ndarray:
        """``g_1 .. g_n`` of shape (n, ny, nu): ``g_k = D + h_1 + ... + h_k``."""
        return np.cumsum(self.impulse_response(n), axis=0) + self.D[None]

    def free_response_matrices(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``(O, T)`` with ``Y = O x(t) + T vec(u)``: outputs ``y(t+1..t+n)`` (stacked
        output-major, shape (ny*n,)) from the state ``x(t)`` and the inputs
        ``u(t..t+n-1)`` (stacked input-major, shape (nu*n,)). ``y(t+k)`` includes
        ``D u(t+k)``, with ``u(t+n) = u(t+n-1)`` (last input held)."""
        n = v.integer("n", n, minimum=1)
        ny, nu, nx = self.ny, self.nu, self.nx
        Obs = np.empty((ny, n, nx))  # the O of Y = O x(t) + T vec(u)
        CAk = self.C @ self.A
        for k in range(n):
            Obs[:, k, :] = CAk
            CAk = CAk @ self.A
        h = np.concatenate([self.D[None], self.impulse_response(n)], axis=0)  # h_0..h_n
        T = np.zeros((ny, n, nu, n))
        for k in range(n):  # y(t+k+1)
            for j in range(k + 2):  # u(t+j), j <= k+1 (j = k+1 is the feedthrough)
                # u(t+n) lies past the sequence: the last input is held
                T[:, k, :, min(j, n - 1)] += h[k + 1 - j]
        return Obs.reshape(ny * n, nx), T.reshape(ny * n, nu * n)

    # ------------------------------------------------------------------ simulation
    def step(self, x: Any, u: Any) -> np.ndarray:
        """The next state ``A x + B u``."""
        return self.A @ np.asarray(x, dtype=float) + self.B @ np.asarray(u, dtype=float)

    def output(self, x: Any, u: Any = None) -> np.ndarray:
        """``C x + D u`` (``u`` may be omitted for strictly proper models)."""
        y = self.C @ np.asarray(x, dtype=float)
        if u is not None and self._has_feedthrough:
            y = y + self.D @ np.asarray(u, dtype=float)
        return y

    def simulate(self, u: Any, x0: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Simulate inputs ``u`` of shape (n, nu) from ``x0``.

        Returns ``(X, Y)``: states of shape (n+1, nx) and outputs ``y(t) = C x(t) + D u(t)``
        of shape (n, ny).
        """
        U = _input_sequence(u, self.nu)
        x = np.zeros(self.nx) if x0 is None else v.as_vector("x0", x0, self.nx)
        X = np.empty((U.shape[0] + 1, self.nx))
        X[0] = x
        for k in range(U.shape[0]):
            X[k + 1] = self.A @ X[k] + self.B @ U[k]
        Y = X[:-1] @ self.C.T + U @ self.D.T
        return X, Y

    def __repr__(self) -> str:
        name = f", name={self.name!r}" if self.name else ""
        delay = f", delay={self._delay.tolist()}" if self._free is not None else ""
        return f"LinearModel(nx={self.nx}, nu={self.nu}, ny={self.ny}, Ts={self.Ts}{delay}{name})"


def _fractional_output(
    tap: _Tapped,
    A: np.ndarray,
    B: np.ndarray,
    c: np.ndarray,
    d_row: np.ndarray,
    i: int,
    din: np.ndarray,
    d: int,
    f: float,
    Ts: float,
) -> None:
    """Output ``i`` with the dead time ``(d + f) Ts``, ``0 < f < 1``: ``y_i(t)`` is the
    delay-free output ``tau = (1-f) Ts`` after the sample ``t-d-1``.

    ``x(m Ts + tau) = e^(A tau) x(m) + int_0^tau e^(A (tau-s)) B u_del(m Ts + s) ds``; input
    ``j`` (dead time ``(d_j + f_j) Ts``) holds ``u_j(m-d_j-1)`` for ``s < f_j Ts`` and
    ``u_j(m-d_j)`` after, so the pre-output ``p_i(m)`` takes ``c e^(A tau) x(m)`` and, per
    input, ``c e^(A(tau-s_j)) Gamma_j(s_j)`` at tap ``d_j+1`` and ``c Gamma_j(tau-s_j)`` at tap
    ``d_j`` (``s_j = min(f_j Ts, tau)``); the feedthrough reads ``u_j`` at
    ``(t-d-d_j) Ts - (f+f_j) Ts``: tap ``d_j`` when ``f + f_j <= 1``, else ``d_j + 1``.
    """
    tau = (1.0 - f) * Ts
    Phi_tau = zoh(A, B[:, :0], tau)[0]
    tap.out[i] = d + 1
    tap.C[i] = c @ Phi_tau
    for j in range(B.shape[1]):
        dj, fj = _split(float(din[j]))
        s_j = min(fj * Ts, tau)
        b = B[:, j : j + 1]
        if s_j > 0.0:
            Phi_rest, _ = zoh(A, b, tau - s_j)
            early = c @ Phi_rest @ zoh(A, b, s_j)[1][:, 0]
            tap.add_D(dj + 1, i, j, float(early))
        if tau - s_j > 0.0:
            tap.add_D(dj, i, j, float(c @ zoh(A, b, tau - s_j)[1][:, 0]))
        tap.add_D(dj if f + fj <= 1.0 + 1e-12 else dj + 1, i, j, float(d_row[j]))


def _any_given(input_delay: Any, output_delay: Any, delay: Any) -> tuple[str, ...]:
    """The names of the delay arguments given (not None)."""
    given = (("input_delay", input_delay), ("output_delay", output_delay), ("delay", delay))
    return tuple(name for name, val in given if val is not None)


def _state_space_delays(
    input_delay: Any,
    output_delay: Any,
    delay: Any,
    nu: int,
    ny: int,
    *,
    Ts: float,
    continuous: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-input and per-output dead times [samples] of a state-space model."""
    if delay is not None:
        if input_delay is not None:
            raise ProblemDefinitionError(
                "delay is a shorthand for input_delay: give one of them "
                f"(got delay={delay!r} and input_delay={input_delay!r})"
            )
        if np.ndim(delay) != 0:
            raise ProblemDefinitionError(
                "delay of a state-space model must be a scalar (the same dead time on every "
                f"channel; got shape {np.shape(delay)}); use input_delay=(nu,) / "
                "output_delay=(ny,), or from_transfer_function for a (ny, nu) matrix"
            )
        input_delay = delay
    din = (
        np.zeros(nu)
        if input_delay is None
        else _delay_samples("input_delay", input_delay, (nu,), Ts=Ts, continuous=continuous)
    )
    dout = (
        np.zeros(ny)
        if output_delay is None
        else _delay_samples("output_delay", output_delay, (ny,), Ts=Ts, continuous=continuous)
    )
    return din, dout


_Block = tuple[int, int, np.ndarray, np.ndarray, np.ndarray, float]


def _tf_blocks(num_m: list[list[np.ndarray]], den_m: list[list[np.ndarray]]) -> list[_Block]:
    """One controllable-canonical realisation ``(i, j, a, b, c, d)`` per channel."""
    blocks: list[_Block] = []
    for i, (n_row, d_row) in enumerate(zip(num_m, den_m, strict=True)):
        for j, (n_ij, d_ij) in enumerate(zip(n_row, d_row, strict=True)):
            if d_ij.size == 0 or d_ij[0] == 0:
                raise ProblemDefinitionError(
                    f"den[{i}][{j}] must have a non-zero leading coefficient (got {d_ij.tolist()})"
                )
            if np.trim_zeros(n_ij, "f").size > d_ij.size:
                raise ProblemDefinitionError(
                    f"transfer function ({i}, {j}) must be proper: deg num <= deg den "
                    f"(got num {n_ij.tolist()}, den {d_ij.tolist()})"
                )
            a, b, c, d = scipy.signal.tf2ss(n_ij, d_ij)
            a = np.asarray(a, dtype=float)
            if a.ndim != 2:
                a = a.reshape(0, 0)
            n = a.shape[0]
            b = np.asarray(b, dtype=float).reshape(n, 1)
            c = np.asarray(c, dtype=float).reshape(1, n)
            blocks.append((i, j, a, b, c, float(d[0, 0]) if np.size(d) else 0.0))
    return blocks


def _block_realisation(
    blocks: list[_Block], ny: int, nu: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The block-diagonal ``(A, B, C, D)`` of the channels (one dummy state for a gain)."""
    nx = sum(b[2].shape[0] for b in blocks)
    A, B = np.zeros((nx, nx)), np.zeros((nx, nu))
    C, D = np.zeros((ny, nx)), np.zeros((ny, nu))
    row = 0
    for i, j, a, b, c, d in blocks:
        n = a.shape[0]
        A[row : row + n, row : row + n] = a
        B[row : row + n, j] = b[:, 0]
        C[i, row : row + n] = c[0]
        D[i, j] = d
        row += n
    if nx == 0:  # static gain: keep one dummy state so that the matrices stay 2-D
        A, B, C = np.zeros((1, 1)), np.zeros((1, nu)), np.zeros((ny, 1))
    return A, B, C, D


def _tf_matrix(name: str, value: Any) -> list[list[np.ndarray]]:
    """Normalise SISO / MIMO polynomial input to a [ny][nu] list of 1-D arrays."""
    if isinstance(value, np.ndarray) and value.ndim == 1:
        value = value.tolist()
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) == 0:
        raise ProblemDefinitionError(
            f"{name} must be a list of coefficients or a [ny][nu] nested list (got {value!r})"
        )
    first = value[0]
    try:
        if np.isscalar(first):
            return [[v.as_vector(name, value)]]
        if isinstance(first, Sequence | np.ndarray) and len(first) and np.isscalar(first[0]):
            # a list of polynomials: one per output, single input ([ny][1])
            return [[v.as_vector(f"{name}[{i}]", row)] for i, row in enumerate(value)]
        rows = [
            [v.as_vector(f"{name}[{i}][{j}]", p) for j, p in enumerate(row)]
            for i, row in enumerate(value)
        ]
    except TypeError as exc:
        raise ProblemDefinitionError(
            f"{name} is not a valid polynomial layout (got {value!r})"
        ) from exc
    if len({len(r) for r in rows}) != 1:
        raise ProblemDefinitionError(
            f"{name} rows must all have nu entries (got {[len(r) for r in rows]})"
        )
    return rows


def _input_sequence(u: Any, nu: int) -> np.ndarray:
    U = np.asarray(u, dtype=float)
    if U.ndim == 1 and nu == 1:
        U = U[:, None]
    if U.ndim != 2 or U.shape[1] != nu:
        raise ProblemDefinitionError(f"u must have shape (n, {nu}) (got {U.shape})")
    if not np.all(np.isfinite(U)):
        raise ProblemDefinitionError("u must contain only finite numbers")
    return U


# ---------------------------------------------------------------------------- nonlinear


def _as_function(name: str, fn: Any, nx: int, nu: int, n_out: int | None) -> ca.Function:
    """A CasADi Function (x, u) -> out from a Function or a Python callable on symbols."""
    if isinstance(fn, ca.Function):
        if fn.n_in() != 2 or fn.n_out() != 1:
            raise ProblemDefinitionError(
                f"{name} must map (x, u) to one output "
                f"(got {fn.n_in()} inputs, {fn.n_out()} outputs)"
            )
        if fn.size1_in(0) != nx or fn.size1_in(1) != nu:
            raise ProblemDefinitionError(
                f"{name} inputs must be x ({nx},) and u ({nu},) "
                f"(got {fn.size_in(0)} and {fn.size_in(1)})"
            )
        return fn
    if not callable(fn):
        raise ProblemDefinitionError(
            f"{name} must be a casadi.Function or a callable f(x, u) (got {fn!r})"
        )
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    try:
        out = fn(x, u)
        out = ca.vertcat(*out) if isinstance(out, (list, tuple)) else ca.SX(out)
    except Exception as exc:
        raise ProblemDefinitionError(
            f"{name}(x, u) could not be evaluated on CasADi symbols: {exc}"
        ) from exc
    if out.size2() != 1 or (n_out is not None and out.size1() != n_out):
        raise ProblemDefinitionError(
            f"{name}(x, u) must return a vector of length {n_out} (got shape {out.shape})"
        )
    return ca.Function(name, [x, u], [out], ["x", "u"], [name])


class NonlinearModel:
    """A nonlinear model ``xdot = f(x, u)``, ``y = h(x, u)`` discretised at ``Ts``.

    Parameters
    ----------
    f : casadi.Function or callable
        continuous dynamics (x, u) -> xdot; a Python callable is evaluated once on CasADi
        symbols (use ``casadi.sin`` etc.).
    h : casadi.Function or callable, optional
        output map (x, u) -> y; defaults to ``y = x``.
    nx, nu : int
        state and input dimensions.
    Ts : float
        sampling period [s].
    integrator : {"rk4", "cvodes", "idas", "collocation"}
        ``"rk4"`` uses ``substeps`` fixed Runge-Kutta 4 steps per sample; the others call
        ``casadi.integrator`` over ``Ts`` with the input held (zero-order hold).
    substeps : int
        RK4 steps per sampling period.
    discrete : bool
        if True, ``f`` already is the discrete map ``x(t+1) = f(x(t), u(t))``.
    integrator_options : dict, optional
        options of ``casadi.integrator`` (default tolerances 1e-10 for CVODES/IDAS).
    """

    def __init__(
        self,
        f: Any,
        h: Any = None,
        *,
        nx: int,
        nu: int,
        Ts: float,
        integrator: str = "rk4",
        substeps: int = 4,
        discrete: bool = False,
        integrator_options: dict[str, Any] | None = None,
        name: str = "",
    ) -> None:
        self.nx = v.integer("nx", nx, minimum=1)
        self.nu = v.integer("nu", nu, minimum=1)
        self.Ts = v.positive_float("Ts", Ts, unit=" [s]")
        self.integrator = v.choice(
            "integrator", integrator, ("rk4", "cvodes", "idas", "collocation")
        )
        self.substeps = v.integer("substeps", substeps, minimum=1)
        self.name = str(name)
        self.f = _as_function("f", f, self.nx, self.nu, self.nx)
        if h is None:
            xs, us = ca.SX.sym("x", self.nx), ca.SX.sym("u", self.nu)
            self.h = ca.Function("h", [xs, us], [xs], ["x", "u"], ["h"])
        else:
            self.h = _as_function("h", h, self.nx, self.nu, None)
        self.ny = int(self.h.size1_out(0))
        x, u = ca.SX.sym("x", self.nx), ca.SX.sym("u", self.nu)
        if discrete:
            x_next = self.f(x, u)
        elif self.integrator == "rk4":
            dt = self.Ts / self.substeps
            xk = x
            for _ in range(self.substeps):
                k1 = self.f(xk, u)
                k2 = self.f(xk + dt / 2 * k1, u)
                k3 = self.f(xk + dt / 2 * k2, u)
                k4 = self.f(xk + dt * k3, u)
                xk = xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            x_next = xk
        else:
            xm, um = ca.MX.sym("x", self.nx), ca.MX.sym("u", self.nu)
            ode = {"x": xm, "p": um, "ode": self.f(xm, um)}
            iopts = (
                {"abstol": 1e-10, "reltol": 1e-10} if self.integrator in ("cvodes", "idas") else {}
            )
            iopts.update(integrator_options or {})
            intg = ca.integrator("integrator", self.integrator, ode, 0.0, self.Ts, iopts)
            self.F = ca.Function("F", [xm, um], [intg(x0=xm, p=um)["xf"]], ["x", "u"], ["x_next"])
            x_next = None
        if x_next is not None:
            self.F = ca.Function("F", [x, u], [x_next], ["x", "u"], ["x_next"])
        self._jac_cache: dict[int, ca.Function] = {}

    # ------------------------------------------------------------------ numeric helpers
    def step(self, x: Any, u: Any) -> np.ndarray:
        """The state one sample later."""
        return np.asarray(self.F(np.asarray(x, float), np.asarray(u, float)), dtype=float).ravel()

    def output(self, x: Any, u: Any = None) -> np.ndarray:
        uu = np.zeros(self.nu) if u is None else np.asarray(u, float)
        return np.asarray(self.h(np.asarray(x, float), uu), dtype=float).ravel()

    def simulate(self, u: Any, x0: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """States (n+1, nx) and outputs ``y(t) = h(x(t), u(t))`` (n, ny) under inputs (n, nu)."""
        U = _input_sequence(u, self.nu)
        x = np.zeros(self.nx) if x0 is None else v.as_vector("x0", x0, self.nx)
        X = np.empty((U.shape[0] + 1, self.nx))
        Y = np.empty((U.shape[0], self.ny))
        X[0] = x
        for k in range(U.shape[0]):
            Y[k] = self.output(X[k], U[k])
            X[k + 1] = self.step(X[k], U[k])
        return X, Y

    def linearize(self, x0: Any, u0: Any) -> LinearModel:
        """The discrete linear model of the deviations about ``(x0, u0)``.

        ``dx(t+1) = A dx + B du``, ``dy = C dx + D du`` with the Jacobians of the
        discretised map ``F`` and of ``h`` (exact, by CasADi's algorithmic differentiation).
        """
        xs = v.as_vector("x0", x0, self.nx)
        us = v.as_vector("u0", u0, self.nu)
        x, u = ca.MX.sym("x", self.nx), ca.MX.sym("u", self.nu)
        J = ca.Function(
            "J",
            [x, u],
            [
                ca.jacobian(self.F(x, u), x),
                ca.jacobian(self.F(x, u), u),
                ca.jacobian(self.h(x, u), x),
                ca.jacobian(self.h(x, u), u),
            ],
        )
        A, B, C, D = (np.asarray(m, dtype=float) for m in J(xs, us))
        return LinearModel(
            A, B, C, D, Ts=self.Ts, name=f"{self.name} linearised" if self.name else "linearised"
        )

    def prediction_function(self, n: int) -> ca.Function:
        """CasADi Function ``(x0, u[n*nu]) -> (Y[n*ny], dY/du)`` of the outputs
        ``y(t+1..t+n)`` under inputs ``u(t..t+n-1)`` (input-major stacking, output-major
        result), built once per horizon and cached."""
        if n in self._jac_cache:
            return self._jac_cache[n]
        x0 = ca.MX.sym("x0", self.nx)
        useq = ca.MX.sym("u", self.nu * n)
        Umat = ca.reshape(useq, n, self.nu).T  # (nu, n): column j is u(t+j)
        sim = self.F.mapaccum("sim", n)
        X = sim(x0, Umat)  # (nx, n): column k is x(t+k+1)
        U_next = ca.horzcat(Umat[:, 1:], Umat[:, n - 1]) if n > 1 else Umat
        hmap = self.h.map(n)
        Ymat = hmap(X, U_next)  # (ny, n): y(t+k+1) with u(t+k+1) (last input held beyond)
        Y = ca.reshape(Ymat.T, self.ny * n, 1)
        fun = ca.Function(
            "prediction", [x0, useq], [Y, ca.jacobian(Y, useq)], ["x0", "u"], ["Y", "dYdu"]
        )
        self._jac_cache[n] = fun
        return fun

    def __repr__(self) -> str:
        return (
            f"NonlinearModel(nx={self.nx}, nu={self.nu}, ny={self.ny}, Ts={self.Ts}, "
            f"integrator={self.integrator!r})"
        )


Model = LinearModel | NonlinearModel
