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
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np
from scipy import linalg

from ._linalg import integral_gramian
from ._validation import as_float_array, as_matrix, as_positive_scalar, as_symmetric
from .exceptions import InputTypeError, InvalidInputError, ShapeError, SimulationError
from .intervals import sign_pattern

__all__ = ["IRLData", "SimulatedEnvironment", "PlantEnvironment", "collect_irl_data"]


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
        if int(n_intervals) < 1:
            raise InvalidInputError(f"n_intervals must be >= 1, got {n_intervals}")
        return K, int(n_intervals), T, Q, R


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
    ) -> None:
        import control

        if isinstance(plant, control.StateSpace):
            if plant.dt not in (0, None):
                raise InvalidInputError("plant must be a continuous-time StateSpace (dt = 0)")
            self.true_A = np.asarray(plant.A, dtype=float)
            self.B = np.asarray(plant.B, dtype=float)
            A, B_true = self.true_A, self.B
            self._rhs: Callable = lambda t, x, u: A @ x + B_true @ u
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
        if input_bounds is not None:
            lower, upper = input_bounds
            lower = np.broadcast_to(np.asarray(lower, dtype=float), (m,)).copy()
            upper = np.broadcast_to(np.asarray(upper, dtype=float), (m,)).copy()
            if np.any(np.isnan(lower)) or np.any(np.isnan(upper)):
                raise InvalidInputError("input_bounds must not be NaN (use ±inf where unlimited)")
            if np.any(lower > upper):
                raise InvalidInputError("input_bounds: lower must be <= upper")
            input_bounds = (lower, upper)
        self.input_bounds = input_bounds
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        if int(substeps) < 1:
            raise InvalidInputError(f"substeps must be >= 1, got {substeps}")
        self.substeps = int(substeps)
        self.rtol, self.atol = float(rtol), float(atol)
        if probing is not None and not callable(probing):
            raise InputTypeError("probing must be a callable p(t) -> (m,) array, or None")
        self.probing = probing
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
        rows = []
        for _ in range(int(n_intervals)):
            x_true_start, measured_start = self._x, self._measured
            x_end, integrals, sat, sign_change = step(K, T)
            self._x = x_end
            self._measured = self._measure(x_end)
            changed = sign_change or bool(np.any(sign_pattern(x_true_start)
                                                 != sign_pattern(x_end)))
            rows.append((measured_start, self._measured, self._t, sat, changed, integrals))
            self._t += T
        XX = np.array([r[5]["xx"] for r in rows])
        XU = np.array([r[5]["xu"] for r in rows])
        UU = np.array([r[5]["uu"] for r in rows])
        # cost = ∫ x^T Q x + u^T R u = tr(Q XX) + tr(R UU)
        cost = np.einsum("ij,kji->k", Q, XX) + np.einsum("ij,kji->k", R, UU)
        if self.cost_noise > 0:
            cost = cost + self.cost_noise * self.rng.standard_normal(cost.shape)
        return IRLData(
            x_start=np.array([r[0] for r in rows]), x_end=np.array([r[1] for r in rows]),
            cost=cost, t_start=np.array([r[2] for r in rows]), T=T,
            saturated=np.array([r[3] for r in rows], dtype=bool),
            sign_changed=np.array([r[4] for r in rows], dtype=bool),
            u_applied=np.array([r[5]["u"] for r in rows]) / T,
            xx_integral=XX, xu_integral=XU, uu_integral=UU,
            x_integral=np.array([r[5]["x"] for r in rows]),
            probed=np.full(len(rows), self.probing is not None),
        )

    # ------------------------------------------------------------------ internals
    def _measure(self, x: np.ndarray) -> np.ndarray:
        if np.any(self.measurement_noise > 0):
            return x + self.measurement_noise * self.rng.standard_normal(x.shape)
        return x.copy()

    def _exact_step(self, K, T):
        """Exact propagation of the linear closed loop by block exponentials (Van Loan)."""
        closed = self.true_A - self.B @ K
        n = closed.shape[0]
        transition = linalg.expm(closed * T)
        block = np.zeros((2 * n, 2 * n))
        block[:n, :n] = closed
        block[:n, n:] = np.eye(n)
        mean_operator = linalg.expm(block * T)[:n, n:]  # ∫_0^T e^{A_cl s} ds
        sub_transition = linalg.expm(closed * (T / self.substeps))

        if n <= 12:
            # ∫_0^T e^{A_cl s} X e^{A_cl^T s} ds is linear in X: with the Kronecker sum
            # A_cl ⊕ A_cl, vec of it is (∫_0^T e^{(A_cl ⊕ A_cl) s} ds) vec(X), one block
            # exponential for the whole run instead of one per interval.
            kron_sum = np.kron(closed, np.eye(n)) + np.kron(np.eye(n), closed)
            big = np.zeros((2 * n * n, 2 * n * n))
            big[: n * n, : n * n] = kron_sum
            big[: n * n, n * n :] = np.eye(n * n)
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
            XX = gramian(x)
            s0 = sign_pattern(x)
            z, changed = x, False
            for _ in range(self.substeps):
                z = sub_transition @ z
                changed = changed or bool(np.any(sign_pattern(z) != s0))
            x_int = mean_operator @ x
            integrals = dict(xx=XX, xu=-XX @ K.T, uu=K @ XX @ K.T, x=x_int, u=-K @ x_int)
            return transition @ x, integrals, False, changed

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
                )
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
    rng : numpy.random.Generator or int, optional
        Noise source (seeded for reproducibility).

    Returns
    -------
    IRLData

    Raises
    ------
    ShapeError, NonFiniteError, InvalidInputError, InputTypeError
        For bad shapes, non-finite values or unsupported plants.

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
    generator = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    env = PlantEnvironment(
        plant, starts[0], B=B, process_noise=process_noise, measurement_noise=measurement_noise,
        cost_noise=cost_noise, input_bounds=input_bounds, rng=generator, substeps=substeps,
        probing=probing,
    )
    parts = []
    for start in starts:
        env.reset(start)
        parts.append(env.run(K, n_intervals, T, Q, R))
    return IRLData.concatenate(parts)
