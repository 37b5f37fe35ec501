"""Neighbouring-optimal LQR tracking of the pseudospectral rendezvous optimum.

The paper (Sgarioto and Trivailo, IFAC 2005, section 4.3) flies the optimum
through gusts with LQR feedback, ``Q = 10 I`` and ``R = I`` in non-dimensional
units. :class:`LQRTracker` linearizes docs/model.md's dynamics along the optimum,

    d(dx)/dt = A(t) dx + B(t) du,   A = df/dx,  B = df/du,

with CasADi's exact Jacobians of :func:`baselines.transcription.nondimensional_dynamics`
(the model's :func:`towcable_env.model.state_derivative` on symbols; nothing here
restates the equations of motion), evaluated on the solution's LGL interpolants.
Everything inside is non-dimensional (docs/model.md's scales), so that ``Q`` and ``R``
weigh quantities of order one; :meth:`LQRTracker.control` takes and returns SI.

Two readings of "LQR along the trajectory" are offered (``mode``):

* ``"finite-horizon"`` (default): the time-varying Riccati equation
  ``-dP/dt = A^T P + P A - P B R^-1 B^T P + Q``, ``P(t_f) = Q``, integrated
  backwards from ``t_f`` to 0 (SciPy ``solve_ivp``, DOP853, tight tolerances).
  ``P(t)`` is the solver's dense output (8th-order, to the integration's
  tolerance everywhere) and ``K(t) = R^-1 B(t)^T P(t)`` is evaluated exactly at
  each ``t``: with ``P(t_f) = Q``, ``P`` has a boundary layer about 0.1 s thin
  before ``t_f`` (and one after 0, from the hanging cable's fast drag mode),
  where ``K`` changes by a factor 4, too fast for a 0.05 s table. Samples every
  ``grid_step`` seconds or less are kept in ``times``, ``riccati_solutions`` and ``gains``.
* ``"frozen-time"``: at each LGL node the infinite-horizon gain of the frozen
  pair ``(A_i, B_i)`` (:func:`scipy.linalg.solve_continuous_are`), linear in time
  between the nodes. A node whose algebraic Riccati equation has no stabilizing
  solution raises :class:`RiccatiError` naming the node and its time.

The feedback law, in non-dimensional units, is ``u = u_nom(t) - K(t) (x - x_nom(t))``,
converted to m/s^2 and saturated at :data:`towcable_env.model.CONTROL_BOUNDS`.

Beyond ``t_f`` (the tip not yet down, e.g. in a gust) the tracker holds the final
nominal control and the final gain, and continues the nominal state kinematically
(choice): the generalized coordinates move on with the nominal velocities of
``t_f``, ``q_nom(t) = q_nom(t_f) + (t - t_f) qd_nom(t_f)``, which stay at their
``t_f`` values. At a rendezvous ``theta1d = theta2d = ld = 0``, so only the
aircraft position advances: the reference is the aircraft flying on at its final
velocity with the cable's shape frozen, and the feedback does not try to undo
the motion the nominal flight would have had anyway. Before 0 the values at 0 hold.
"""
from __future__ import annotations

import math

import casadi
import numpy as np
import scipy.linalg
from scipy.integrate import solve_ivp

from baselines.policies import BaselinePolicy
from baselines.solution import RendezvousSolution
from baselines.transcription import nondimensional_dynamics
from towcable_env import model
from towcable_env.validation import real_number

__all__ = ["LQRTracker", "LQRPolicy", "RiccatiError", "MODES", "DEFAULT_Q", "DEFAULT_R"]

MODES = ("finite-horizon", "frozen-time")
#: The paper's weights, in docs/model.md's non-dimensional units.
DEFAULT_Q = 10.0 * np.eye(model.STATE_DIM)
DEFAULT_R = np.eye(model.CONTROL_DIM)


class RiccatiError(np.linalg.LinAlgError):
    """A Riccati equation could not be solved; ``node`` and ``time`` (s) say where."""

    def __init__(self, message: str, *, node: int | None = None, time: float | None = None):
        super().__init__(message)
        self.node = node
        self.time = time


def _weight_matrix(value, name: str, size: int, definite: bool) -> np.ndarray:
    """A validated symmetric weight matrix (positive definite if ``definite``, else semi-definite)."""
    try:
        matrix = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a ({size}, {size}) matrix of numbers, got {value!r}") from None
    if matrix.shape != (size, size):
        raise ValueError(f"{name} must have shape ({size}, {size}), got {matrix.shape}")
    if not np.all(np.isfinite(matrix)):
        raise ValueError(f"{name} must be finite")
    scale = max(float(np.max(np.abs(matrix))), 1.0)
    if not np.allclose(matrix, matrix.T, rtol=0.0, atol=1e-12 * scale):
        raise ValueError(f"{name} must be symmetric")
    matrix = 0.5 * (matrix + matrix.T)
    smallest = float(np.linalg.eigvalsh(matrix)[0])
    if definite and smallest <= 0.0:
        raise ValueError(f"{name} must be positive definite; its smallest eigenvalue is {smallest:g}")
    if not definite and smallest < -1e-12 * scale:
        raise ValueError(f"{name} must be positive semi-definite; its smallest eigenvalue is {smallest:g}")
    return matrix


def _interpolate_linear(grid: np.ndarray, values: np.ndarray, t) -> np.ndarray:
    """Piecewise-linear interpolation of ``values`` (len(grid), ...) at ``t``, clamped to the grid."""
    t = np.clip(np.asarray(t, dtype=float), grid[0], grid[-1])
    flat = t.reshape(-1)
    upper = np.clip(np.searchsorted(grid, flat, side="right"), 1, grid.size - 1)
    lower = upper - 1
    fraction = (flat - grid[lower]) / (grid[upper] - grid[lower])
    fraction = fraction.reshape((-1,) + (1,) * (values.ndim - 1))
    result = (1.0 - fraction) * values[lower] + fraction * values[upper]
    return result.reshape(t.shape + values.shape[1:])


class LQRTracker:
    """LQR feedback around a :class:`~baselines.pseudospectral.RendezvousSolution`.

    Parameters
    ----------
    solution:
        The nominal optimum (SI node values, LGL interpolants).
    Q, R:
        State (10 x 10, symmetric positive semi-definite) and control (3 x 3,
        symmetric positive definite) weights in non-dimensional units; default
        the paper's ``10 I`` and ``I``. In ``"finite-horizon"`` mode ``Q`` is also
        the terminal weight, ``P(t_f) = Q``, as in the paper.
    terminal_tip_weight:
        Finite-horizon mode: adds ``w C^T C`` to the terminal weight, ``C`` the
        Jacobian of the non-dimensional tip position at ``t_f`` (CasADi), so that
        the tracker aims the tip at the target rather than the whole state at the
        nominal. Default 0 (the paper's tracker). Under the default random gusts
        ``1e6`` cut the tracker's 95th-percentile miss from 19 m to 0.8 m.
    terminal_tip_velocity_weight:
        Finite-horizon mode: adds ``w C_v^T C_v``, ``C_v`` the Jacobian of the
        non-dimensional tip velocity at ``t_f``: for a soft touchdown, whose nominal
        ends with the tip nearly at rest over the ground. Default 0.
    mode:
        ``"finite-horizon"`` or ``"frozen-time"`` (module docstring).
    grid_step:
        Largest spacing (s) of the stored finite-horizon samples (default 0.05 s).
    rtol:
        Relative tolerance of the backward Riccati integration (absolute ``rtol``
        times max(1, max |Q|)).

    Attributes
    ----------
    times:
        SI times (s) of the stored samples: the uniform grid (finite-horizon;
        :meth:`gain` uses the dense output in between) or the LGL node times
        (frozen-time; :meth:`gain` is linear in between), ascending, 0 to ``t_f``.
    riccati_solutions, gains:
        ``P`` (len(times), 10, 10) and ``K`` (len(times), 3, 10) there,
        non-dimensional (``du_nd = -K dx_nd``).
    """

    def __init__(self, solution: RendezvousSolution, Q=None, R=None, mode: str = "finite-horizon",
                 grid_step: float = 0.05, rtol: float = 1e-10, terminal_tip_weight: float = 0.0,
                 terminal_tip_velocity_weight: float = 0.0):
        if not isinstance(solution, RendezvousSolution):
            raise ValueError(f"solution must be a baselines.pseudospectral.RendezvousSolution, got {solution!r}")
        if solution.initial_time != 0.0:
            raise ValueError("the LQR tracker follows a nominal flight from an episode's start (0 s), got one from "
                             f"{solution.initial_time:g} s")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if mode == "frozen-time" and len(solution.segment_starts) != 1:
            raise ValueError("mode='frozen-time' takes its gains at the nodes of a one-segment mesh, got "
                             f"{len(solution.segment_starts)} segments (use mode='finite-horizon')")
        grid_step = real_number(grid_step, "grid_step (s)", above=0.0)
        rtol = real_number(rtol, "rtol", above=0.0, maximum=0.5)
        terminal_tip_weight = real_number(terminal_tip_weight, "terminal_tip_weight", minimum=0.0)
        terminal_tip_velocity_weight = real_number(terminal_tip_velocity_weight, "terminal_tip_velocity_weight",
                                                   minimum=0.0)
        if (terminal_tip_weight or terminal_tip_velocity_weight) and mode != "finite-horizon":
            raise ValueError("terminal_tip_weight and terminal_tip_velocity_weight apply to mode='finite-horizon' only")
        self.solution = solution
        self.mode = mode
        self.terminal_tip_weight = float(terminal_tip_weight)
        self.terminal_tip_velocity_weight = float(terminal_tip_velocity_weight)
        self.Q = _weight_matrix(DEFAULT_Q if Q is None else Q, "Q", model.STATE_DIM, definite=False)
        self.R = _weight_matrix(DEFAULT_R if R is None else R, "R", model.CONTROL_DIM, definite=True)
        self.final_time = float(solution.final_time)
        self._R_inverse = np.linalg.inv(self.R)
        self._jacobians = self._jacobian_function(solution.params)
        self._dense = None
        if mode == "finite-horizon":
            self.times, self.riccati_solutions = self._finite_horizon(grid_step, rtol)
        else:
            self.times, self.riccati_solutions = self._frozen_time()
        B = np.stack([self.linearization(t)[1] for t in self.times])
        self.gains = np.einsum("ij,nkj,nkl->nil", self._R_inverse, B, self.riccati_solutions)

    # -- linearization -------------------------------------------------------

    @staticmethod
    def _jacobian_function(params: model.CableParams) -> casadi.Function:
        """``(x_nd, u_nd) -> (A, B)``: CasADi's exact Jacobians of the non-dimensional dynamics."""
        f_nd = nondimensional_dynamics(params)
        x = casadi.SX.sym("x", model.STATE_DIM)
        u = casadi.SX.sym("u", model.CONTROL_DIM)
        f = f_nd(x, u)
        return casadi.Function("f_nd_jacobians", [x, u], [casadi.jacobian(f, x), casadi.jacobian(f, u)],
                               ["x", "u"], ["A", "B"])

    def _nominal_nd(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Nominal state and control at SI time ``t`` in [0, t_f], non-dimensional."""
        t = min(max(t, 0.0), self.final_time)
        return (self.solution.state_at(t) / model.STATE_SCALE,
                self.solution.control_at(t) / model.ACCELERATION_SCALE)

    def _jacobians_at(self, state_nd, control_nd) -> tuple[np.ndarray, np.ndarray]:
        A, B = self._jacobians(state_nd, control_nd)
        return np.array(A), np.array(B)

    def linearization(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``A(t)`` (10 x 10) and ``B(t)`` (10 x 3), non-dimensional, along the nominal (t clamped to [0, t_f])."""
        return self._jacobians_at(*self._nominal_nd(float(t)))

    def _tip_jacobians(self) -> tuple[np.ndarray, np.ndarray]:
        """``d tip_nd / d x_nd`` and ``d tip_velocity_nd / d x_nd`` (2 x 10 each) at the nominal final state."""
        x = casadi.SX.sym("x", model.STATE_DIM)
        lower_link = self.solution.params.lower_link_length / model.LENGTH_SCALE
        kinematics = model.tip_kinematics_casadi(x, lower_link)
        position, velocity = casadi.vertcat(*kinematics[:2]), casadi.vertcat(*kinematics[2:])
        jacobians = casadi.Function("tip_jacobians", [x], [casadi.jacobian(position, x), casadi.jacobian(velocity, x)])
        final = self._nominal_nd(self.final_time)[0]
        return tuple(np.array(j) for j in jacobians(final))

    # -- the Riccati equations -------------------------------------------------

    def _finite_horizon(self, grid_step: float, rtol: float):
        n = model.STATE_DIM
        Q, R_inverse = self.Q, self._R_inverse
        time_scale = model.TIME_SCALE

        def rhs(t_nd, p_flat):
            P = p_flat.reshape(n, n)
            P = 0.5 * (P + P.T)
            A, B = self.linearization(t_nd * time_scale)
            PB = P @ B
            return -(A.T @ P + P @ A - PB @ R_inverse @ PB.T + Q).ravel()

        position, velocity = self._tip_jacobians()
        terminal = (Q + self.terminal_tip_weight * position.T @ position
                    + self.terminal_tip_velocity_weight * velocity.T @ velocity)
        count = max(int(math.ceil(self.final_time / grid_step - 1e-9)), 1) + 1
        times = np.linspace(0.0, self.final_time, count)
        times_nd = times / time_scale
        atol = rtol * max(1.0, float(np.max(np.abs(terminal))))
        result = solve_ivp(rhs, (times_nd[-1], 0.0), terminal.ravel(), method="DOP853", t_eval=times_nd[::-1],
                           dense_output=True, rtol=rtol, atol=atol)
        if not result.success:
            raise RiccatiError(f"the backward Riccati integration failed: {result.message}", time=None)
        P = result.y.T[::-1].reshape(count, n, n)
        P = 0.5 * (P + np.swapaxes(P, 1, 2))
        if not np.all(np.isfinite(P)):
            raise RiccatiError("the backward Riccati integration diverged (non-finite P)")
        self._dense = result.sol
        return times, P

    def _frozen_time(self):
        solution = self.solution
        Q, R = self.Q, self.R
        solutions = []
        for node, (time, state, control) in enumerate(zip(solution.times, solution.states, solution.controls)):
            A, B = self._jacobians_at(state / model.STATE_SCALE, control / model.ACCELERATION_SCALE)
            where = f"at LGL node {node} (t = {time:.4f} s)"
            try:
                P = scipy.linalg.solve_continuous_are(A, B, Q, R)
            except (np.linalg.LinAlgError, ValueError) as error:
                raise RiccatiError(f"the algebraic Riccati equation has no stabilizing solution {where}: {error}",
                                   node=node, time=float(time)) from error
            P = 0.5 * (P + P.T)
            residual = float(np.max(np.abs(A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T @ P) + Q)))
            if not np.all(np.isfinite(P)) or residual > 1e-6 * max(1.0, float(np.max(np.abs(P)))) ** 2:
                raise RiccatiError(f"the algebraic Riccati equation was not solved {where} "
                                   f"(residual {residual:.3g})", node=node, time=float(time))
            growth = float(np.max(np.linalg.eigvals(A - B @ np.linalg.solve(R, B.T @ P)).real))
            if growth >= 0.0:
                raise RiccatiError(f"the algebraic Riccati equation has no stabilizing solution {where}: the "
                                   f"closed loop keeps an eigenvalue with real part {growth:.3g} >= 0 (is (A, Q) "
                                   "detectable?)", node=node, time=float(time))
            solutions.append(P)
        return np.array(solution.times, dtype=float), np.array(solutions)

    # -- the tracker -------------------------------------------------------------

    def _dense_riccati(self, t: float) -> np.ndarray:
        t_nd = min(max(t, 0.0), self.final_time) / model.TIME_SCALE
        P = self._dense(t_nd).reshape(model.STATE_DIM, model.STATE_DIM)
        return 0.5 * (P + P.T)

    def _per_time(self, t, function, shape) -> np.ndarray:
        """``function(t)`` over the distinct clamped values of ``t``, shaped ``t.shape + shape``."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.final_time)
        distinct, inverse = np.unique(t.reshape(-1), return_inverse=True)
        values = np.array([function(float(value)) for value in distinct]).reshape((-1,) + shape)
        return values[inverse.reshape(-1)].reshape(t.shape + shape)

    def gain(self, t) -> np.ndarray:
        """``K(t)`` (3 x 10, non-dimensional) at SI time(s) ``t``; held outside [0, t_f]. Shape ``t.shape + (3, 10)``.

        Finite horizon: ``R^-1 B(t)^T P(t)`` from the dense Riccati solution;
        frozen time: linear in time between the LGL nodes.
        """
        if self._dense is None:
            return _interpolate_linear(self.times, self.gains, t)
        return self._per_time(t, lambda value: self._R_inverse @ self.linearization(value)[1].T
                              @ self._dense_riccati(value), (model.CONTROL_DIM, model.STATE_DIM))

    def riccati(self, t) -> np.ndarray:
        """``P(t)`` (10 x 10, non-dimensional) at SI time(s) ``t``, held outside [0, t_f] (dense or linear, as :meth:`gain`)."""
        if self._dense is None:
            return _interpolate_linear(self.times, self.riccati_solutions, t)
        return self._per_time(t, self._dense_riccati, (model.STATE_DIM, model.STATE_DIM))

    def nominal(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Nominal state (SI, ``t.shape + (10,)``) and control (m/s^2, ``t.shape + (3,)``) at time(s) ``t``.

        Beyond ``t_f`` the control holds its final value and the coordinates move
        on with the final velocities (module docstring).
        """
        t = np.asarray(t, dtype=float)
        state = self.solution.state_at(t)
        control = self.solution.control_at(t)
        overshoot = np.maximum(t - self.final_time, 0.0)[..., None]
        state[..., :5] = state[..., :5] + overshoot * state[..., 5:]
        return state, control

    def control(self, state, t, nominal_control=None) -> np.ndarray:
        """Saturated feedback control (m/s^2) for SI ``state`` (10,) or (n, 10) at time(s) ``t``.

        ``u = u_nom(t) - K(t) (x - x_nom(t))`` in non-dimensional units.
        ``nominal_control`` (m/s^2, broadcastable to the result) replaces
        ``u_nom(t)``, e.g. by its average over a control period.
        """
        state = np.asarray(state, dtype=float)
        if state.ndim not in (1, 2) or state.shape[-1] != model.STATE_DIM:
            raise ValueError(f"state must have shape (10,) or (n, 10), got {state.shape}")
        t = np.asarray(t, dtype=float)
        if t.shape not in ((), state.shape[:-1]):
            raise ValueError(f"t must be a scalar or have shape {state.shape[:-1]}, got {t.shape}")
        t = np.broadcast_to(t, state.shape[:-1])
        x_nominal, u_nominal = self.nominal(t)
        if nominal_control is not None:
            u_nominal = np.broadcast_to(np.asarray(nominal_control, dtype=float), u_nominal.shape)
        deviation = (state - x_nominal) / model.STATE_SCALE
        feedback = np.einsum("...ij,...j->...i", self.gain(t), deviation)
        control = u_nominal - feedback * model.ACCELERATION_SCALE
        return np.clip(control, -model.CONTROL_BOUNDS, model.CONTROL_BOUNDS)

    def __repr__(self) -> str:
        return (f"LQRTracker(mode={self.mode!r}, final_time={self.final_time:.3f} s, "
                f"nodes={self.solution.nodes.size}, gains at {self.times.size} times)")


class LQRPolicy(BaselinePolicy):
    """The optimum's control plus LQR feedback on the deviation from the nominal state.

    ``u = u_nom - K(t) (x - x_nom(t))`` (non-dimensional, :class:`~baselines.lqr.LQRTracker`),
    the nominal part read as in :class:`OpenLoopPolicy`, the feedback at the
    observation's time; saturated at the control bounds.

    ``solution_or_tracker``: a :class:`~baselines.pseudospectral.RendezvousSolution`
    (a tracker is built from it with ``tracker_options``: ``Q``, ``R``, ``mode``,
    ``grid_step``, ``rtol``) or a ready :class:`~baselines.lqr.LQRTracker` (then no
    ``tracker_options``).
    """

    def __init__(self, solution_or_tracker, control_period: float = 0.1, nominal: str = "average",
                 **tracker_options):
        if isinstance(solution_or_tracker, LQRTracker):
            if tracker_options:
                raise ValueError(f"tracker options {sorted(tracker_options)} apply only when a solution is given, "
                                 "not a ready LQRTracker")
            tracker = solution_or_tracker
        else:
            tracker = LQRTracker(solution_or_tracker, **tracker_options)
        super().__init__(tracker.solution, control_period, nominal)
        self.tracker = tracker

    def control(self, state, t):
        return self.tracker.control(state, t, nominal_control=self.nominal_control(t))

    def __repr__(self) -> str:
        return (f"LQRPolicy(mode={self.tracker.mode!r}, final_time={self.solution.final_time:.3f} s, "
                f"nodes={self.solution.nodes.size}, control_period={self.control_period:g}, "
                f"nominal={self.nominal!r})")
