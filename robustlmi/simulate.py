"""Integral-RL data from python-control plants or any ODE plant.

An *environment* applies ``u = -K x`` in continuous time and records, for each interval of
length ``T``, the states at its two ends and the exact integral of the cost
``x^T Q x + u^T R u`` (errata E3). Two ways of integrating are used:

* a linear ``control.StateSpace`` plant with no noise and no input limits is propagated
  *exactly*: the state by ``expm((A - BK) T)`` and the cost by Van Loan's block exponential;
* otherwise the ODE, augmented with the running cost as an extra state, is integrated with
  :func:`scipy.integrate.solve_ivp` (tolerances ``rtol=1e-9``, ``atol=1e-12`` by default)
  over sub-steps of ``T / substeps`` on which the process noise is held constant.

Noise model (documented choice, not the paper's, which does not specify one):

* process noise ``w``: a zero-order-hold Gaussian signal with standard deviation
  ``process_noise``, redrawn every sub-step and added to ``xdot``;
* measurement noise ``v``: Gaussian, standard deviation ``measurement_noise``, added to the
  *recorded* states at each sampling instant (the end of interval ``k`` and the start of
  interval ``k + 1`` are the same measurement); the feedback itself uses the true state;
* cost noise: optional Gaussian noise on each recorded cost integral, for studies in which the
  least-squares model must hold exactly.

Bounded simulation (documented choice): a run stops with a :class:`~robustlmi.exceptions.
SimulationError` that carries the time and the norm as soon as ``||x||_2`` exceeds
``max_state_norm`` (default :data:`MAX_STATE_NORM`), checked at every sub-step of the exact
path and by a terminal event of the ODE solver, so that a destabilising gain neither returns
overflowed data nor integrates an exploding ODE for minutes; and ``run`` refuses, before
allocating, a request whose data would exceed ``max_data_bytes`` (default
:data:`MAX_DATA_BYTES`), naming ``n_intervals``. Both are arguments of
:class:`PlantEnvironment` and :func:`collect_irl_data`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np
from scipy import linalg

from ._linalg import integral_gramian
from ._validation import (
    as_callable,
    as_count,
    as_float_array,
    as_generator,
    as_matrix,
    as_positive_scalar,
    as_symmetric,
    check_allocation,
)
from .exceptions import InputTypeError, InvalidInputError, ShapeError, SimulationError
from .intervals import sign_pattern

__all__ = [
    "IRLData",
    "SimulatedEnvironment",
    "PlantEnvironment",
    "collect_irl_data",
    "MAX_STATE_NORM",
    "MAX_DATA_BYTES",
    "irl_data_bytes",
]

#: Default bound on ``||x||_2`` beyond which a simulated run is stopped as diverged. The cost
#: integrals grow with ``||x||^2`` and the critic's Gram matrix with ``||x||^4``; at this bound
#: every number stays far from overflow.
MAX_STATE_NORM = 1e10

#: Default bound on the bytes of the :class:`IRLData` one call of ``run`` may allocate (256 MB:
#: about two million intervals of a plant with two states and one input).
MAX_DATA_BYTES = 256e6


def irl_data_bytes(n: int, m: int) -> int:
    """Bytes of one interval (one row) of :class:`IRLData` with every integral recorded.

    Parameters
    ----------
    n, m : int
        Numbers of states and inputs.

    Returns
    -------
    int
        ``8 (3 n + 2 + m + n^2 + n m + m^2) + 3``: ``x_start``, ``x_end``, ``x_integral``,
        ``cost``, ``t_start``, ``u_applied`` and the three integral matrices in float64, and
        three boolean flags.

    Examples
    --------
    >>> irl_data_bytes(2, 1)
    131
    """
    return 8 * (3 * n + 2 + m + n * n + n * m + m * m) + 3


@dataclass(frozen=True)
class IRLData:
    """Integral-RL samples: one row per interval of length ``T``.

    Attributes
    ----------
    x_start, x_end : ndarray, shape (N, n)
        Measured states at the start and the end of each interval.
    cost : ndarray, shape (N,)
        Integral of ``x^T Q x + u^T R u`` over each interval.
    t_start : ndarray, shape (N,)
        Start time of each interval.
    T : float
        Interval length.
    saturated : ndarray of bool, shape (N,)
        The applied input differed from ``-K x`` somewhere in the interval.
    sign_changed : ndarray of bool, shape (N,)
        The sign pattern of the true state changed within the interval.
    u_applied : ndarray, shape (N, m), optional
        Mean applied input over each interval, where recorded.
    xx_integral : ndarray, shape (N, n, n), optional
        ``∫ x x^T dt`` over each interval, for the off-policy critic. :class:`PlantEnvironment`
        integrates the true state; an environment may integrate the measured state it feeds
        back instead (the glucose environment does) and must say so.
    xu_integral : ndarray, shape (N, n, m), optional
        ``∫ x u^T dt`` with the applied input.
    uu_integral : ndarray, shape (N, m, m), optional
        ``∫ u u^T dt``.
    x_integral : ndarray, shape (N, n), optional
        ``∫ x dt``, with which the data can be shifted to another operating point.
    probed : ndarray of bool, shape (N,), optional
        A probing signal was added to ``-K x`` in the interval.
    """

    x_start: np.ndarray
    x_end: np.ndarray
    cost: np.ndarray
    t_start: np.ndarray
    T: float
    saturated: np.ndarray
    sign_changed: np.ndarray
    u_applied: np.ndarray | None = None
    xx_integral: np.ndarray | None = None
    xu_integral: np.ndarray | None = None
    uu_integral: np.ndarray | None = None
    x_integral: np.ndarray | None = None
    probed: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.cost.shape[0])

    @property
    def on_policy(self) -> np.ndarray:
        """Rows in which the applied input was exactly ``-K x`` (no saturation, no probing)."""
        probed = np.zeros(len(self), dtype=bool) if self.probed is None else self.probed
        return ~(self.saturated | probed)

    @property
    def has_integrals(self) -> bool:
        """Whether the integrals needed by the off-policy critic were recorded."""
        return self.xx_integral is not None and self.xu_integral is not None

    def select(self, mask) -> IRLData:
        """The rows where ``mask`` is True."""
        mask = np.asarray(mask, dtype=bool)
        values = {}
        for item in fields(self):
            value = getattr(self, item.name)
            values[item.name] = value if item.name == "T" or value is None else value[mask]
        return IRLData(**values)

    @staticmethod
    def concatenate(parts: list[IRLData]) -> IRLData:
        """Stack several batches with the same ``T``."""
        if not parts:
            raise InvalidInputError("parts must hold at least one IRLData")
        values = {"T": parts[0].T}
        for item in fields(IRLData):
            if item.name == "T":
                continue
            pieces = [getattr(p, item.name) for p in parts]
            values[item.name] = (None if any(v is None for v in pieces)
                                 else np.concatenate(pieces, axis=0))
        return IRLData(**values)

    def shifted(self, offset, input_offset=None) -> IRLData:
        """The same data in the deviation ``x - c`` (and ``u - d``) from an operating point.

        Parameters
        ----------
        offset : array_like, shape (n,)
            The state ``c`` of the operating point.
        input_offset : array_like, shape (m,), optional
            Its input ``d`` (default 0).

        Returns
        -------
        IRLData
            Needs ``x_integral`` (and ``u_applied`` for the input terms); the integrals are
            shifted exactly: ``∫(x - c)(x - c)^T = XX - c ∫x^T - ∫x c^T + T c c^T`` and
            ``∫(x - c)(u - d)^T = XU - c ∫u^T - ∫x d^T + T c d^T``. The cost is left as
            recorded; recompute it from the integrals with the shifted problem's weights.

        Raises
        ------
        ShapeError
            If ``offset`` or ``input_offset`` has the wrong size.
        InvalidInputError
            If the integrals are present but ``x_integral`` is not.
        """
        c = as_float_array("offset", offset, ndim=1)
        if c.shape != (self.x_start.shape[1],):
            raise ShapeError(f"offset must have shape ({self.x_start.shape[1]},)")
        m = None if self.xu_integral is None else self.xu_integral.shape[2]
        d = None
        if input_offset is not None:
            d = as_float_array("input_offset", input_offset, ndim=1)
            if m is not None and d.shape != (m,):
                raise ShapeError(f"input_offset must have shape ({m},)")
        values = {item.name: getattr(self, item.name) for item in fields(self)}
        values["x_start"] = self.x_start - c
        values["x_end"] = self.x_end - c
        if self.x_integral is not None:
            xi = self.x_integral
            if self.xx_integral is not None:
                values["xx_integral"] = (self.xx_integral - c[None, :, None] * xi[:, None, :]
                                         - xi[:, :, None] * c[None, None, :]
                                         + self.T * np.outer(c, c)[None])
            if self.xu_integral is not None and self.u_applied is not None:
                u_int = self.u_applied * self.T
                shifted_xu = self.xu_integral - c[None, :, None] * u_int[:, None, :]
                if d is not None:
                    shifted_xu = (shifted_xu - xi[:, :, None] * d[None, None, :]
                                  + self.T * np.outer(c, d)[None])
                values["xu_integral"] = shifted_xu
            values["x_integral"] = xi - self.T * c
        elif self.xx_integral is not None:
            raise InvalidInputError("shifting the integrals needs x_integral")
        if d is not None and self.u_applied is not None:
            if self.uu_integral is not None:
                u_int = self.u_applied * self.T
                values["uu_integral"] = (self.uu_integral - d[None, :, None] * u_int[:, None, :]
                                         - u_int[:, :, None] * d[None, None, :]
                                         + self.T * np.outer(d, d)[None])
            values["u_applied"] = self.u_applied - d
        return IRLData(**values)


def _noise_vector(name: str, value, n: int) -> np.ndarray:
    array = as_float_array(name, value)
    if array.ndim == 0:
        array = np.full(n, float(array))
    if array.shape != (n,):
        raise ShapeError(f"{name} must be a scalar or have shape ({n},), got {array.shape}")
    if np.any(array < 0):
        raise InvalidInputError(f"{name} must be non-negative")
    return array


def _input_bounds(input_bounds, m: int):
    """``(lower, upper)`` as two length-``m`` arrays (``±inf`` allowed), or None."""
    if input_bounds is None:
        return None
    if isinstance(input_bounds, (str, bytes)) or not hasattr(input_bounds, "__len__") or len(
            input_bounds) != 2:
        raise InputTypeError(f"input_bounds must be a pair (lower, upper), got {input_bounds!r}")
    pair = []
    for side, value in zip(("lower", "upper"), input_bounds, strict=True):
        raw = np.asarray(value)
        if raw.dtype.kind not in "biuf":
            raise InputTypeError(f"input_bounds: {side} must be real numbers, got dtype "
                                 f"{raw.dtype}")
        try:
            pair.append(np.broadcast_to(raw.astype(float), (m,)).copy())
        except ValueError:
            raise ShapeError(f"input_bounds: {side} must be a scalar or have shape ({m},), got "
                             f"{raw.shape}") from None
    lower, upper = pair
    if np.any(np.isnan(lower)) or np.any(np.isnan(upper)):
        raise InvalidInputError("input_bounds must not be NaN (use ±inf where unlimited)")
    if np.any(lower > upper):
        raise InvalidInputError("input_bounds: lower must be <= upper")
    return lower, upper


def _state_bound(max_state_norm) -> float:
    """``max_state_norm`` checked (``inf`` allowed: no bound); None is the default."""
    if max_state_norm is None:
        return MAX_STATE_NORM
    if isinstance(max_state_norm, (int, float, np.floating, np.integer)) and not isinstance(
            max_state_norm, bool) and max_state_norm == np.inf:
        return np.inf
    return as_positive_scalar("max_state_norm", max_state_norm)


def _check_rhs(rhs, x0: np.ndarray, m: int) -> None:
    """Call a plant ``f(t, x, u)`` once at ``(0, x0, 0)``: it must return a real ``(n,)``."""
    try:
        value = rhs(0.0, x0.copy(), np.zeros(m))
    except Exception as exc:  # noqa: BLE001 - the user's function, reported with its error
        raise InvalidInputError(f"plant: f(0, x0, 0) raised {type(exc).__name__}: {exc}") from exc
    xdot = as_float_array("plant: f(0, x0, 0)", value)
    if xdot.shape != x0.shape:
        raise ShapeError(f"plant: f(t, x, u) must return xdot of shape {x0.shape} (the shape of "
                         f"x0), got {xdot.shape} at (0, x0, 0)")


class SimulatedEnvironment:
    """Base of a simulated linear-plant environment: ``state``, ``true_state``, ``time``,
    ``reset`` and the checks of ``run``'s arguments.

    Subclasses keep the input matrix in ``B``, the true state in ``_x``, the time in ``_t``,
    the last measurement in ``_measured``, define ``_measure(x)`` (which draws the
    measurement noise) and ``run(K, n_intervals, T, Q, R)`` (which returns :class:`IRLData`);
    :func:`robustlmi.learning.learn` drives any such object.

    Attributes
    ----------
    B : ndarray, shape (n, m)
        The known input matrix.
    """

    B: np.ndarray

    _x: np.ndarray
    _t: float
    _measured: np.ndarray

    def _measure(self, x: np.ndarray) -> np.ndarray:  # pragma: no cover - always overridden
        raise NotImplementedError

    def state(self) -> np.ndarray:
        """The current measured state."""
        return self._measured.copy()

    def true_state(self) -> np.ndarray:
        """The current true state (for evaluation only)."""
        return self._x.copy()

    def time(self) -> float:
        """The current time."""
        return self._t

    def reset(self, x0, t0: float = 0.0) -> None:
        """Restart from ``x0`` at time ``t0`` (a new measurement is drawn)."""
        x0 = as_float_array("x0", x0, ndim=1)
        if x0.shape != self._x.shape:
            raise ShapeError(f"x0 must have shape {self._x.shape}, got {x0.shape}")
        self._x, self._t = x0.copy(), float(t0)
        self._measured = self._measure(self._x)

    def _run_arguments(self, K, n_intervals, T, Q, R):
        """``run``'s arguments checked: ``(K, n_intervals, T, Q, R)`` as arrays and numbers."""
        n, m = self.B.shape
        K = as_matrix("K", K, (m, n))
        Q = as_symmetric("Q", Q, n, psd="psd")
        R = as_symmetric("R", R, m, psd="psd")
        T = as_positive_scalar("T", T)
        n_intervals = as_count("n_intervals", n_intervals)
        check_allocation("n_intervals", n_intervals, irl_data_bytes(n, m),
                         getattr(self, "max_data_bytes", MAX_DATA_BYTES),
                         what=f"the IRLData of a plant with n = {n}, m = {m}",
                         limit_name="max_data_bytes")
        return K, n_intervals, T, Q, R


class PlantEnvironment(SimulatedEnvironment):
    """A simulated plant under ``u = -K x`` that yields :class:`IRLData`.

    Parameters
    ----------
    plant : control.StateSpace or callable
        A continuous-time ``StateSpace`` (its ``A`` is the hidden truth), or a right-hand side
        ``f(t, x, u) -> xdot`` of any ODE plant.
    x0 : array_like, shape (n,)
        Initial state.
    B : array_like, shape (n, m), optional
        Input matrix known to the learner; required when ``plant`` is a callable.
    process_noise, measurement_noise : float or array_like, optional
        Standard deviations (see the module notes); default 0.
    cost_noise : float, optional
        Standard deviation of additive noise on each cost integral; default 0.
    input_bounds : tuple of array_like, optional
        ``(lower, upper)`` limits of the applied input, ``u = clip(-K x, lower, upper)``.
    rng : numpy.random.Generator or int, optional
        Source of the noise; an int seeds ``numpy.random.default_rng``.
    substeps : int, optional
        Sub-steps per interval for noise and sign checks (default 10).
    rtol, atol : float, optional
        ``solve_ivp`` tolerances.
    probing : callable, optional
        A probing signal ``p(t)`` added to the policy, ``u = sat(-K x + p(t))`` (see
        :mod:`robustlmi.probing`). Probed data need the off-policy critic.
    max_state_norm : float, optional
        A run stops with :class:`~robustlmi.exceptions.SimulationError` (its ``time`` and
        ``state_norm`` set) when ``||x||_2`` exceeds this; default :data:`MAX_STATE_NORM`
        (``1e10``); ``numpy.inf`` switches the bound off.
    max_data_bytes : float, optional
        Largest :class:`IRLData` one call of :meth:`run` may allocate; a larger
        ``n_intervals`` is refused before any simulation. Default :data:`MAX_DATA_BYTES`
        (256 MB).

    Raises
    ------
    InputTypeError
        For a plant that is neither a ``StateSpace`` nor a callable, an ``rng`` that is not
        None, a seed or a generator, or arguments of the wrong type.
    ShapeError
        If ``x0``, ``B`` or the noise levels have the wrong size, or a callable plant returns
        ``xdot`` of another size than ``x0`` (it is called once, at ``(0, x0, 0)``).
    InvalidInputError
        For values out of range (a negative noise level, ``substeps < 1``, ...).

    Attributes
    ----------
    B : ndarray
        Known input matrix.
    true_A : ndarray or None
        The plant's ``A`` for a ``StateSpace`` plant (for evaluation only), else ``None``.
    """

    def __init__(
        self,
        plant,
        x0,
        *,
        B=None,
        process_noise=0.0,
        measurement_noise=0.0,
        cost_noise: float = 0.0,
        input_bounds=None,
        rng=None,
        substeps: int = 10,
        rtol: float = 1e-9,
        atol: float = 1e-12,
        probing=None,
        max_state_norm: float | None = None,
        max_data_bytes: float | None = None,
    ) -> None:
        import control

        if isinstance(plant, control.StateSpace):
            if plant.dt not in (0, None):
                raise InvalidInputError("plant must be a continuous-time StateSpace (dt = 0)")
            self.true_A = np.asarray(plant.A, dtype=float)
            self.B = np.asarray(plant.B, dtype=float)
            A, B_true = self.true_A, self.B
            self._rhs: Callable = lambda t, x, u: A @ x + B_true @ u
        elif isinstance(plant, control.InputOutputSystem):  # a TransferFunction is callable
            raise InputTypeError(
                f"plant: a {type(plant).__name__} is not supported; pass a continuous-time "
                "control.StateSpace or a callable f(t, x, u)")
        elif callable(plant):
            if B is None:
                raise InvalidInputError("B is required when plant is a callable f(t, x, u)")
            self.true_A = None
            self._rhs = plant
        else:
            raise InputTypeError(
                f"plant must be a control.StateSpace or a callable f(t, x, u), got "
                f"{type(plant).__name__}"
            )
        if B is not None:
            self.B = as_matrix("B", B)
        self._x = as_float_array("x0", x0, ndim=1).copy()
        n, m = self.B.shape
        if self._x.shape != (n,):
            raise ShapeError(f"x0 must have shape ({n},), got {self._x.shape}")
        self._t = 0.0
        self.process_noise = _noise_vector("process_noise", process_noise, n)
        self.measurement_noise = _noise_vector("measurement_noise", measurement_noise, n)
        self.cost_noise = as_positive_scalar("cost_noise", cost_noise, allow_zero=True)
        self.input_bounds = _input_bounds(input_bounds, m)
        self.rng = as_generator("rng", rng)
        self.substeps = as_count("substeps", substeps)
        self.rtol = as_positive_scalar("rtol", rtol)
        self.atol = as_positive_scalar("atol", atol)
        self.probing = as_callable("probing", probing, optional=True,
                                   signature="p(t) -> (m,) array")
        self.max_state_norm = _state_bound(max_state_norm)
        self.max_data_bytes = (MAX_DATA_BYTES if max_data_bytes is None
                               else as_positive_scalar("max_data_bytes", max_data_bytes))
        if self.true_A is None:
            _check_rhs(self._rhs, self._x, m)
        self._measured = self._measure(self._x)

    # ------------------------------------------------------------------ protocol
    def run(self, K, n_intervals: int, T: float, Q, R) -> IRLData:
        """Apply ``u = -K x`` (plus probing) for ``n_intervals`` intervals and record them.

        Parameters
        ----------
        K : array_like, shape (m, n)
        n_intervals : int
        T : float
        Q, R : array_like
            Cost weights of the integral ``x^T Q x + u^T R u``.

        Returns
        -------
        IRLData
            With the integrals ``∫xx^T``, ``∫xu^T``, ``∫uu^T`` and ``∫x`` of every interval.
        """
        K, n_intervals, T, Q, R = self._run_arguments(K, n_intervals, T, Q, R)
        exact = (
            self.true_A is not None
            and self.input_bounds is None
            and self.probing is None
            and not np.any(self.process_noise > 0)
        )
        step = self._exact_step(K, T) if exact else self._ode_step
        N, (n, m) = n_intervals, self.B.shape
        # allocated once, at the size checked by _run_arguments
        x_start, x_end = np.empty((N, n)), np.empty((N, n))
        t_start, x_int, u_int = np.empty(N), np.empty((N, n)), np.empty((N, m))
        XX, XU, UU = np.empty((N, n, n)), np.empty((N, n, m)), np.empty((N, m, m))
        saturated, sign_changed = np.zeros(N, dtype=bool), np.zeros(N, dtype=bool)
        for k in range(N):
            x_true_start = self._x
            x_start[k] = self._measured
            x_next, integrals, saturated[k], sign_change = step(K, T)
            self._x = x_next
            self._measured = self._measure(x_next)
            x_end[k] = self._measured
            sign_changed[k] = sign_change or bool(np.any(sign_pattern(x_true_start)
                                                         != sign_pattern(x_next)))
            t_start[k] = self._t
            XX[k], XU[k], UU[k] = integrals["xx"], integrals["xu"], integrals["uu"]
            x_int[k], u_int[k] = integrals["x"], integrals["u"]
            self._t += T
        # cost = ∫ x^T Q x + u^T R u = tr(Q XX) + tr(R UU)
        cost = np.einsum("ij,kji->k", Q, XX) + np.einsum("ij,kji->k", R, UU)
        if self.cost_noise > 0:
            cost = cost + self.cost_noise * self.rng.standard_normal(cost.shape)
        return IRLData(
            x_start=x_start, x_end=x_end, cost=cost, t_start=t_start, T=T,
            saturated=saturated, sign_changed=sign_changed, u_applied=u_int / T,
            xx_integral=XX, xu_integral=XU, uu_integral=UU, x_integral=x_int,
            probed=np.full(N, self.probing is not None),
        )

    def _diverged(self, time: float, norm: float) -> SimulationError:
        """The error that stops a run whose state norm passed ``max_state_norm``."""
        return SimulationError(
            f"the closed loop diverged: ||x||_2 = {norm:.3g} reached max_state_norm = "
            f"{self.max_state_norm:.3g} at t = {time:.6g} (the gain does not stabilise the "
            "plant, or the interval is too long)", time=time, state_norm=norm)

    # ------------------------------------------------------------------ internals
    def _measure(self, x: np.ndarray) -> np.ndarray:
        if np.any(self.measurement_noise > 0):
            return x + self.measurement_noise * self.rng.standard_normal(x.shape)
        return x.copy()

    def _exact_step(self, K, T):
        """Exact propagation of the linear closed loop by block exponentials (Van Loan)."""
        closed = self.true_A - self.B @ K
        n = closed.shape[0]
        # a destabilising gain over a long interval overflows these exponentials; the state
        # norm is checked at every sub-step below, before any overflowed number is used
        def errstate():
            return np.errstate(over="ignore", invalid="ignore")

        with errstate():
            transition = linalg.expm(closed * T)
            block = np.zeros((2 * n, 2 * n))
            block[:n, :n] = closed
            block[:n, n:] = np.eye(n)
            mean_operator = linalg.expm(block * T)[:n, n:]  # ∫_0^T e^{A_cl s} ds
            sub_transition = linalg.expm(closed * (T / self.substeps))
        bound, dt = self.max_state_norm, T / self.substeps

        if n <= 12:
            # ∫_0^T e^{A_cl s} X e^{A_cl^T s} ds is linear in X: with the Kronecker sum
            # A_cl ⊕ A_cl, vec of it is (∫_0^T e^{(A_cl ⊕ A_cl) s} ds) vec(X), one block
            # exponential for the whole run instead of one per interval.
            kron_sum = np.kron(closed, np.eye(n)) + np.kron(np.eye(n), closed)
            big = np.zeros((2 * n * n, 2 * n * n))
            big[: n * n, : n * n] = kron_sum
            big[: n * n, n * n :] = np.eye(n * n)
            with errstate():
                operator = linalg.expm(big * T)[: n * n, n * n :]

            def gramian(x):
                G = (operator @ np.outer(x, x).ravel()).reshape(n, n)
                return 0.5 * (G + G.T)
        else:
            # Van Loan's block exponential loses accuracy over a long interval of a fast loop
            # (its diagonal blocks e^{-A T} and e^{A^T T} diverge): evaluated on a short
            # sub-step and doubled back up exactly (integral_gramian, with F = A_cl^T).
            def gramian(x):
                return integral_gramian(closed.T, np.outer(x, x), T)[1]

        def step(K_, T_):
            x = self._x
            s0 = np.where(x >= 0, 1.0, -1.0)  # sign_pattern(x)
            z, changed = x, False
            with errstate():
                for j in range(self.substeps):
                    z = sub_transition @ z
                    norm = float(np.sqrt(z @ z))
                    if not norm <= bound:  # also NaN: an overflowed transition
                        raise self._diverged(self._t + (j + 1) * dt,
                                             norm if norm == norm else np.inf)
                    changed = changed or bool(np.any(np.where(z >= 0, 1.0, -1.0) != s0))
                XX = gramian(x)
                x_int = mean_operator @ x
                integrals = dict(xx=XX, xu=-XX @ K.T, uu=K @ XX @ K.T, x=x_int, u=-K @ x_int)
                x_next = transition @ x
            if not (np.isfinite(XX).all() and np.isfinite(x_next).all()):
                raise self._diverged(self._t + T, np.inf)
            return x_next, integrals, False, changed

        return step

    def _ode_step(self, K, T):
        n, m = self.B.shape
        lower, upper = self.input_bounds if self.input_bounds is not None else (None, None)
        rhs, probing = self._rhs, self.probing

        def applied(tau, x):
            v = -K @ x
            if probing is not None:
                v = v + probing(tau)
            return v if lower is None else np.clip(v, lower, upper)

        x = self._x
        t = self._t
        dt = T / self.substeps
        saturated, changed = False, False
        s0 = sign_pattern(x)
        sizes = (n, n * n, n * m, m * m, n, m)
        offsets = np.cumsum((0,) + sizes)
        totals = np.zeros(offsets[-1] - n)
        bound = self.max_state_norm

        def escape(tau, z):
            """Zero where ``||x||_2`` reaches the bound: a terminal event of the solver."""
            state = z[:n]
            return float(np.sqrt(state @ state)) - bound if np.isfinite(bound) else 1.0

        escape.terminal, escape.direction = True, 1.0
        for _ in range(self.substeps):
            w = self.process_noise * self.rng.standard_normal(n)

            def augmented(tau, z, w=w):
                state = z[:n]
                u = applied(tau, state)
                dx = np.asarray(rhs(tau, state, u), dtype=float) + w
                return np.concatenate([dx, np.outer(state, state).ravel(),
                                       np.outer(state, u).ravel(), np.outer(u, u).ravel(),
                                       state, u])

            from scipy import integrate  # only ODE plants need it (a fifth of a second)

            grid = np.linspace(t, t + dt, 5)
            with np.errstate(over="ignore", invalid="ignore"):
                sol = integrate.solve_ivp(
                    augmented, (t, t + dt), np.concatenate([x, np.zeros(totals.size)]),
                    method="LSODA", rtol=self.rtol, atol=self.atol, t_eval=grid,
                    events=escape,
                )
            if sol.status == 1 and sol.t_events[0].size:
                state = sol.y_events[0][0][:n]
                raise self._diverged(float(sol.t_events[0][0]), float(np.linalg.norm(state)))
            if not sol.success or not np.all(np.isfinite(sol.y)):
                raise SimulationError(
                    f"ODE integration failed at t = {t:.4g}: {sol.message} (state "
                    f"{sol.y[:n, -1]})"
                )
            states = sol.y[:n].T
            if lower is not None:
                raw = -states @ K.T
                if probing is not None:
                    raw = raw + np.array([probing(tau) for tau in sol.t])
                saturated = saturated or bool(np.any((raw < lower) | (raw > upper)))
            changed = changed or bool(np.any(np.where(states >= 0, 1.0, -1.0) != s0))
            x = sol.y[:n, -1]
            totals += sol.y[n:, -1]
            t += dt
        if not np.all(np.isfinite(x)):
            raise SimulationError(f"the simulated state became non-finite by t = {t:.4g}")
        parts = np.split(totals, offsets[2:-1] - n)
        XX = parts[0].reshape(n, n)
        integrals = dict(xx=0.5 * (XX + XX.T), xu=parts[1].reshape(n, m),
                         uu=parts[2].reshape(m, m), x=parts[3], u=parts[4])
        return x, integrals, saturated, changed


def collect_irl_data(
    plant,
    K,
    Q,
    R,
    *,
    T: float,
    n_intervals: int,
    x0,
    B=None,
    process_noise=0.0,
    measurement_noise=0.0,
    cost_noise: float = 0.0,
    input_bounds=None,
    rng=None,
    substeps: int = 10,
    probing=None,
    max_state_norm: float | None = None,
    max_data_bytes: float | None = None,
) -> IRLData:
    r"""Simulate ``u = -K x`` on a plant and return integral-RL samples.

    Parameters
    ----------
    plant : control.StateSpace or callable
        The plant (its ``A`` is hidden from the learner), or ``f(t, x, u)``.
    K : array_like, shape (m, n)
        Gain applied as ``u = -K x``.
    Q, R : array_like
        Cost weights.
    T : float
        Interval length.
    n_intervals : int
        Consecutive intervals recorded from each initial state.
    x0 : array_like, shape (n,) or (r, n)
        One initial state, or ``r`` of them: ``r * n_intervals`` rows are returned.
    B : array_like, optional
        Input matrix, required when ``plant`` is a callable.
    process_noise, measurement_noise, cost_noise, input_bounds, substeps, probing
        See :class:`PlantEnvironment`.
    max_state_norm, max_data_bytes : float, optional
        See :class:`PlantEnvironment`; ``max_data_bytes`` bounds the data of all the initial
        states together.
    rng : numpy.random.Generator or int, optional
        Noise source (seeded for reproducibility).

    Returns
    -------
    IRLData

    Raises
    ------
    ShapeError, NonFiniteError, InvalidInputError, InputTypeError
        For bad shapes, non-finite values or unsupported plants, or ``r * n_intervals``
        intervals whose data would exceed ``max_data_bytes``.
    SimulationError
        If the state norm exceeds ``max_state_norm`` (the gain does not stabilise the plant):
        its ``time`` and ``state_norm`` say where.

    See Also
    --------
    PlantEnvironment : the environment it simulates, interval by interval.
    IRLData : the samples it returns.
    robustlmi.critic.fit_value_function : the critic that takes them.
    robustlmi.learning.learn : collects data and updates the gain in a loop.

    Notes
    -----
    Each row satisfies, without noise, the IRL Bellman equation (paper Eq. 7)

    .. math:: x_s^T P x_s - x_e^T P x_e = \int_t^{t+T} x^T Q x + u^T R u \, d\tau

    for the value kernel ``P`` of ``K`` (Lemma 1).

    Examples
    --------
    >>> import control, numpy as np
    >>> plant = control.ss([[0.0, 1.0], [-1.0, -1.0]], [[0.0], [1.0]], np.eye(2), 0)
    >>> data = collect_irl_data(plant, [[1.0, 1.0]], np.eye(2), np.eye(1), T=0.1,
    ...                         n_intervals=5, x0=[1.0, 0.0])
    >>> data.x_start.shape, bool(np.all(data.cost > 0))
    ((5, 2), True)
    """
    starts = as_float_array("x0", x0)
    if starts.ndim == 1:
        starts = starts[None, :]
    if starts.ndim != 2:
        raise ShapeError(f"x0 must have shape (n,) or (r, n), got {starts.shape}")
    generator = as_generator("rng", rng)
    env = PlantEnvironment(
        plant, starts[0], B=B, process_noise=process_noise, measurement_noise=measurement_noise,
        cost_noise=cost_noise, input_bounds=input_bounds, rng=generator, substeps=substeps,
        probing=probing, max_state_norm=max_state_norm, max_data_bytes=max_data_bytes,
    )
    n, m = env.B.shape
    count = as_count("n_intervals", n_intervals)
    check_allocation("n_intervals", count * starts.shape[0], irl_data_bytes(n, m),
                     env.max_data_bytes, limit_name="max_data_bytes",
                     what=f"{starts.shape[0]} initial state(s) of a plant with n = {n}, m = {m}")
    parts = []
    for start in starts:
        env.reset(start)
        parts.append(env.run(K, n_intervals, T, Q, R))
    return IRLData.concatenate(parts)
