"""NMPC that estimates what its model gets wrong, and its oracle: the ceiling of sensing the present perfectly.

:class:`~baselines.mpc.NMPCPolicy` plans with the nominal parameters in calm air and flies
each plan open loop between re-solves. :class:`AdaptiveNMPCPolicy` changes three things,
each a standard remedy (offset-free MPC: Pannocchia et al., 2015):

* **Its model is estimated.** Every control period an extended Kalman filter
  (:class:`baselines.estimation.WindParameterEKF`) updates the wind, the aircraft's lagged
  wind and the payload-mass and drag scales from the observed state and the control it
  applied; every re-solve plans on the parametric NLP
  (:class:`~baselines.rendezvous_problem.RendezvousProblem` ``parametric=True``) with those
  estimates, the wind held over the horizon (a random walk's prediction) and the aircraft's
  lagged wind relaxing towards it.
* **Between re-solves it tracks the plan.** A time-varying LQR about the current plan
  (:class:`PlanTracker`: the parametric model linearized at every control period along the
  plan, discretized exactly to second order, the discrete Riccati recursion backwards from
  the plan's end), at every control period and to the end, instead of open loop.
* **Its floors back off.** The altitude and pull-out floors of each re-solve sit
  ``safety_margin + back_off * sigma_w`` metres above docs/model.md's 100 m, ``sigma_w`` the
  running RMS (m/s) of the estimated vertical wind's change over one re-solve period: the
  air's roughness as the controller sees it (``back_off`` in seconds, :data:`DEFAULT_BACK_OFF`;
  0 gives the fixed 1 m margin of the plain NMPC). In calm air only the gusts raise it.

``terminal="penalty"`` ends every plan with the paper's final-state penalty instead of hard
terminal conditions, so that a re-solve from where the air pushed the flight stays feasible.

:class:`OracleNMPCPolicy` is the same controller told the truth instead of estimating it:
the episode's true parameters and the present wind and aircraft push
(:meth:`towcable_env.scenario.Scenario.wind_and_rate`), never the future. It is privileged
(:attr:`baselines.episodic.EpisodicPolicy.privileged`): a ceiling, not a controller one can
fly.
"""
from __future__ import annotations

import dataclasses
import math
import time as clock

import casadi
import numpy as np

from baselines.episodic import EpisodicPolicy
from baselines.lqr import DEFAULT_Q, DEFAULT_R
from baselines.nlp_solve import SolverError
from baselines.optimum_cache import nominal_optimum
from baselines.policies import held_control
from baselines.rendezvous_problem import RendezvousProblem
from baselines.scenario_policies import snap_to_default_start
from baselines.solution import RendezvousSolution
from baselines.solver_defaults import BUDGET_OPTION, DEFAULT_RESOLVE_ITERATIONS, DEFAULT_SAFETY_MARGIN, TIMEOUT_STATUS
from baselines.transcription import DEFAULT_TERMINAL_WEIGHTS, TERMINALS, parametric_dynamics
from towcable_env import model
from towcable_env.validation import integer, real_number

__all__ = ["Belief", "PlanTracker", "AdaptiveNMPCPolicy", "OracleNMPCPolicy", "DEFAULT_BACK_OFF"]

#: The floors' back-off per m/s of the vertical air's roughness (s): on seeds 7000-7011 (used by no study), severe
#: turbulence with physics randomized, 9 of 12 episodes succeeded with it, 6 of 12 with the fixed 1 m margin.
DEFAULT_BACK_OFF = 3.0
# Beyond the plan's end the tracker holds its last gain this long (s): the tip may not be down yet.
_TAIL = 5.0


@dataclasses.dataclass(frozen=True)
class Belief:
    """What a controller takes the world to be now: the scales, the wind and the aircraft's lagged wind (m/s),
    and how rough the vertical air is (``wind_roughness``, m/s: see the module's docstring)."""

    payload_mass_scale: float = 1.0
    drag_scale: float = 1.0
    wind: tuple = (0.0, 0.0)
    aircraft_wind: tuple = (0.0, 0.0)
    wind_roughness: float = 0.0

    def aircraft_acceleration(self, aircraft_lag) -> np.ndarray:
        """The push the wind gives the aircraft now, ``(w - w_a) / tau`` per axis (m/s^2; lag 0: none)."""
        return np.array([(w - wa) / lag if lag > 0.0 else 0.0
                         for w, wa, lag in zip(self.wind, self.aircraft_wind, aircraft_lag)])

    def solve_arguments(self) -> dict:
        return {"payload_mass_scale": float(self.payload_mass_scale), "drag_scale": float(self.drag_scale),
                "wind": tuple(map(float, self.wind)), "aircraft_wind": tuple(map(float, self.aircraft_wind))}


class PlanTracker:
    """Discrete time-varying LQR about a plan, at every control period from ``start_time`` to its end.

    The parametric model (:func:`baselines.transcription.parametric_dynamics`, with ``belief``'s
    scales and held wind and the aircraft's push relaxing through ``aircraft_lag``) is linearized
    at the plan's state and held control of each period, discretized by the second-order series of
    the matrix exponential (``A dt`` is below 0.1 in docs/model.md's units), and the Riccati
    recursion runs backwards from ``P = Q`` at the plan's end; the paper's weights ``Q = 10 I``,
    ``R = I`` (non-dimensional) by default. :meth:`control` is ``u_k - K_k (x - x_k)`` (SI).
    """

    def __init__(self, plan: RendezvousSolution, start_time: float, control_period: float, belief: Belief,
                 aircraft_lag, Q=DEFAULT_Q, R=DEFAULT_R):
        dt = float(control_period)
        self.start_time, self.control_period, self.plan = float(start_time), dt, plan
        steps = max(int(math.ceil((plan.final_time - self.start_time) / dt - 1e-9)), 1)
        times = self.start_time + dt * np.arange(steps)
        self.states = plan.state_at(times)
        self.controls = held_control(plan, times, dt)
        elapsed = times - self.start_time
        push = np.zeros((steps, 2))
        for axis, lag in enumerate(aircraft_lag):
            if lag > 0.0:
                gap = belief.wind[axis] - belief.aircraft_wind[axis]
                push[:, axis] = gap / lag * np.exp(-elapsed / lag)
        jacobians = _jacobian_function(plan.params).map(steps)
        a, b = jacobians(self.states.T / model.STATE_SCALE[:, None], self.controls.T / model.ACCELERATION_SCALE,
                         np.tile(np.asarray(belief.wind, dtype=float)[:, None] / model.SPEED_SCALE, (1, steps)),
                         push.T / model.ACCELERATION_SCALE,
                         np.tile([[belief.payload_mass_scale], [belief.drag_scale]], (1, steps)))
        n, m = model.STATE_DIM, model.CONTROL_DIM
        a = np.asarray(a).reshape(n, steps, n).transpose(1, 0, 2)  # (steps, n, n): the map lays A_k side by side
        b = np.asarray(b).reshape(n, steps, m).transpose(1, 0, 2)
        h = dt / model.TIME_SCALE
        a_h = a * h
        a_d = np.eye(n) + a_h + 0.5 * a_h @ a_h
        b_d = (np.eye(n) + 0.5 * a_h) @ b * h
        Q, R = np.asarray(Q, dtype=float), np.asarray(R, dtype=float)
        gains = np.empty((steps, m, n))
        p = Q.copy()
        for k in range(steps - 1, -1, -1):
            bp = b_d[k].T @ p
            gains[k] = np.linalg.solve(R + bp @ b_d[k], bp @ a_d[k])
            p = Q + a_d[k].T @ p @ (a_d[k] - b_d[k] @ gains[k])
        if not np.all(np.isfinite(gains)):
            raise np.linalg.LinAlgError(f"the tracker's Riccati recursion diverged along the plan from "
                                        f"t = {self.start_time:g} s")
        self.times, self.gains, self.pushes = times, gains, push

    def planned_push(self, time: float) -> np.ndarray:
        """The aircraft's push (m/s^2, x and y) the plan expected at ``time`` (s)."""
        k = min(max(int(round((float(time) - self.start_time) / self.control_period)), 0), self.times.size - 1)
        return self.pushes[k]

    def control(self, state, time: float) -> np.ndarray:
        """The tracked control (m/s^2, unclipped) at ``time`` (s); beyond the plan, its last gain and control."""
        k = int(round((float(time) - self.start_time) / self.control_period))
        if k < 0 or float(time) > self.plan.final_time + _TAIL:
            raise ValueError(f"time {time:g} s is outside the tracked plan ({self.start_time:g} s to "
                             f"{self.plan.final_time + _TAIL:g} s)")
        k = min(k, self.times.size - 1)
        if k == self.times.size - 1 and float(time) > self.times[-1] + 1e-9:
            nominal_state, nominal_control = self.plan.state_at(float(time)), held_control(self.plan, float(time),
                                                                                              self.control_period)
        else:
            nominal_state, nominal_control = self.states[k], self.controls[k]
        error = (np.asarray(state, dtype=float) - nominal_state) / model.STATE_SCALE
        return nominal_control - model.ACCELERATION_SCALE * (self.gains[k] @ error)


_JACOBIANS: dict = {}


def _jacobian_function(params: model.CableParams) -> casadi.Function:
    """``(A, B)`` of the parametric non-dimensional dynamics at ``(x, u, w, wd, scales)``, built once per params."""
    if params not in _JACOBIANS:
        f = parametric_dynamics(params)
        x, u = casadi.SX.sym("x", model.STATE_DIM), casadi.SX.sym("u", model.CONTROL_DIM)
        w, wd, scales = casadi.SX.sym("w", 2), casadi.SX.sym("wd", 2), casadi.SX.sym("scales", 2)
        value = f(x, u, w, wd, scales)
        _JACOBIANS[params] = casadi.Function("parametric_jacobians", [x, u, w, wd, scales],
                                             [casadi.jacobian(value, x), casadi.jacobian(value, u)])
    return _JACOBIANS[params]


@dataclasses.dataclass
class AdaptiveController:
    """One episode's controller: its plan and tracker, its estimator, its target, its last control."""

    plan: RendezvousSolution
    tracker: PlanTracker
    target: np.ndarray
    last_solve_time: float
    estimator: object = None
    scenario: object = None
    last_control: np.ndarray | None = None
    vertical_winds: list = dataclasses.field(default_factory=list)
    failures: int = 0


class AdaptiveNMPCPolicy(EpisodicPolicy):
    """Shrinking-horizon NMPC on the estimated model, tracked by time-varying LQR between re-solves.

    ``node_count``, ``resolve_period``, ``max_iterations``, ``min_horizon`` as :class:`~baselines.mpc.NMPCPolicy`'s;
    ``safety_margin`` (m) and ``back_off`` (s, see the module's docstring) set each re-solve's floors;
    ``cancel_push``: subtract from the aircraft's control the push the plan did not expect (the belief's
    now minus the plan's), so that the aircraft flies its planned path through the air's changes (an
    autopilot's gust rejection);
    ``terminal``: ``"hard"`` or ``"penalty"`` (``terminal_weights``); ``feedback``: ``"lqr"`` (the tracker)
    or ``"none"`` (the plan's held control, as the plain NMPC); ``aircraft_lag``: the env's (s, x and y);
    ``estimator_options`` go to :class:`baselines.estimation.WindParameterEKF` (default ``turbulence="moderate"``:
    the controller does not know the air it flies in).
    """

    def __init__(self, node_count: int = 30, *, resolve_period: float = 1.0,
                 max_iterations: int = DEFAULT_RESOLVE_ITERATIONS,
                 safety_margin: float = DEFAULT_SAFETY_MARGIN, back_off: float = DEFAULT_BACK_OFF,
                 min_horizon: float = 0.5,
                 terminal: str = "hard", terminal_weights=DEFAULT_TERMINAL_WEIGHTS, feedback: str = "lqr",
                 control_period: float = 0.1, aircraft_lag=model.AIRCRAFT_LAG, estimator_options: dict | None = None,
                 cancel_push: bool = True):
        if terminal not in TERMINALS:
            raise ValueError(f"terminal must be one of {TERMINALS}, got {terminal!r}")
        if feedback not in ("lqr", "none"):
            raise ValueError(f"feedback must be 'lqr' or 'none', got {feedback!r}")
        self.resolve_period = real_number(resolve_period, "resolve_period (s)", above=0.0)
        self.max_iterations = integer(max_iterations, "max_iterations", minimum=1)
        self.min_horizon = real_number(min_horizon, "min_horizon (s)", above=0.0)
        self.safety_margin = real_number(safety_margin, "safety_margin (m)", minimum=0.0)
        self.back_off = real_number(back_off, "back_off (s)", minimum=0.0)
        self.terminal, self.feedback, self.cancel_push = terminal, feedback, bool(cancel_push)
        self.aircraft_lag = tuple(float(lag) for lag in aircraft_lag)
        # One estimator for every air it may meet: its wind's process noise is moderate turbulence's (with
        # calm air's it took the severe cell's wind for the payload's mass, by 60 % on seed 7002).
        self.estimator_options = {"turbulence": "moderate", **dict(estimator_options or {})}
        self.problem = RendezvousProblem(node_count, safety_margin=self.safety_margin,
                                         ipopt_options={BUDGET_OPTION: self.max_iterations}, parametric=True,
                                         terminal=terminal, aircraft_lag=self.aircraft_lag,
                                         terminal_weights=terminal_weights)
        super().__init__(control_period)

    def reset(self) -> None:
        """Forget every episode's controller and the statistics."""
        super().reset()
        self.solve_times: list[float] = []
        self.decision_times: list[float] = []
        self.failed: list[str] = []

    # -- what the controller believes ---------------------------------------------

    def _new_estimator(self, state, time):
        from baselines.estimation import WindParameterEKF

        estimator = WindParameterEKF(aircraft_lag=self.aircraft_lag, control_period=self.control_period,
                                     **self.estimator_options)
        estimator.reset(state, time)
        return estimator

    def belief(self, controller: AdaptiveController, state, time: float) -> Belief:
        """The estimator's latest estimate, after the update with this observation."""
        estimate = controller.estimator.estimate
        return Belief(estimate.payload_mass_scale, estimate.drag_scale, tuple(estimate.wind),
                      tuple(estimate.aircraft_wind), self._roughness(controller, float(estimate.wind[1])))

    def _roughness(self, controller: AdaptiveController, vertical_wind: float) -> float:
        """The running RMS of the vertical wind's change over one re-solve period (m/s)."""
        winds = controller.vertical_winds
        winds.append(vertical_wind)
        lag = max(int(round(self.resolve_period / self.control_period)), 1)
        if len(winds) <= lag:
            return 0.0
        changes = np.diff(np.asarray(winds)[::-1][::lag][::-1])
        return float(np.sqrt(np.mean(changes**2)))

    def _observe(self, controller: AdaptiveController, state, time: float) -> None:
        if controller.last_control is not None:
            controller.estimator.update(state, time, controller.last_control)

    # -- the plans ----------------------------------------------------------------

    def _margin(self, belief: Belief) -> float:
        return self.safety_margin + self.back_off * belief.wind_roughness

    def _solve(self, state, time, target, guess, belief: Belief) -> RendezvousSolution:
        plan = self.problem.solve(state, target=target, initial_time=time, guess=guess, final_time_guess=35.0,
                                  safety_margin=self._margin(belief), **belief.solve_arguments())
        self.solve_times.append(plan.stages[0]["solve_time"])
        return plan

    def _tracker(self, plan, time, belief) -> PlanTracker:
        return PlanTracker(plan, time, self.control_period, belief, self.aircraft_lag)

    def _first_plan(self, state, time, target) -> RendezvousSolution:
        if time != 0.0:
            raise ValueError(f"{type(self).__name__} starts at an episode's first observation (time 0), got {time:g} s")
        start, goal = snap_to_default_start(state, target)
        return nominal_optimum(start, goal, safety_margin=self.safety_margin)

    def start(self, state, time, target, **scenario) -> AdaptiveController:
        plan = self._first_plan(state, time, target)
        controller = AdaptiveController(plan, None, np.array(target, dtype=float), time, scenario=scenario.get("scenario"))
        if controller.scenario is None:
            controller.estimator = self._new_estimator(state, time)
        belief = self.belief(controller, state, time)
        controller.tracker = self._tracker(plan, time, belief)
        return controller

    def act(self, controller: AdaptiveController, state, time, target) -> np.ndarray:
        started = clock.perf_counter()
        self._observe(controller, state, time)
        belief = self.belief(controller, state, time)
        due = time >= controller.last_solve_time + self.resolve_period - 1e-9
        if due and controller.plan.final_time - time > self.min_horizon:
            controller.last_solve_time = time
            try:
                plan = self._solve(state, time, controller.target, controller.plan, belief)
                controller.plan, controller.tracker = plan, self._tracker(plan, time, belief)
            except SolverError as error:  # keep tracking the previous plan, and count it
                controller.failures += 1
                self.failed.append(error.status)
        if self.feedback == "lqr" and time <= controller.tracker.plan.final_time + _TAIL:
            control = controller.tracker.control(state, time)
        else:
            control = held_control(controller.plan, time, self.control_period)
        if self.cancel_push:
            control = control.copy()
            control[:2] -= belief.aircraft_acceleration(self.aircraft_lag) - controller.tracker.planned_push(time)
        control = np.clip(control, -model.CONTROL_BOUNDS, model.CONTROL_BOUNDS)
        controller.last_control = control
        self.decision_times.append(clock.perf_counter() - started)
        return control

    # -- reporting ----------------------------------------------------------------

    def solve_statistics(self) -> dict:
        """Since the last reset: solves, failures, timeouts, solve and decision wall times (median, p95; s)."""
        solves = np.array(self.solve_times) if self.solve_times else np.array([np.nan])
        decisions = np.array(self.decision_times) if self.decision_times else np.array([np.nan])
        return {"solves": len(self.solve_times), "failures": len(self.failed),
                "timeouts": sum(status == TIMEOUT_STATUS for status in self.failed),
                "median_solve_s": float(np.median(solves)), "p95_solve_s": float(np.percentile(solves, 95)),
                "median_decision_s": float(np.median(decisions)),
                "p95_decision_s": float(np.percentile(decisions, 95))}

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(node_count={self.problem.node_count}, resolve_period={self.resolve_period:g}, "
                f"max_iterations={self.max_iterations}, safety_margin={self.safety_margin:g}, back_off={self.back_off:g}, "
                f"min_horizon={self.min_horizon:g}, terminal={self.terminal!r}, feedback={self.feedback!r}, "
                f"cancel_push={self.cancel_push}, control_period={self.control_period:g}, "
                f"aircraft_lag={self.aircraft_lag!r}, "
                f"estimator_options={self.estimator_options!r})")


class OracleNMPCPolicy(AdaptiveNMPCPolicy):
    """:class:`AdaptiveNMPCPolicy` told the truth of the present: the episode's parameters and the wind and
    aircraft push now, never the future (privileged: each episode's scenario is given to it)."""

    privileged = True

    def belief(self, controller: AdaptiveController, state, time: float) -> Belief:
        scenario = controller.scenario
        if scenario is None:
            raise ValueError("OracleNMPCPolicy needs each episode's scenario (it is privileged)")
        mass, drag = model.true_scales(scenario.params)
        wind_x, wind_y, push_x, push_y = scenario.wind_and_rate(time)
        # The lagged wind from the push: d(w_a)/dt = (w - w_a) / tau (lag 0: the aircraft moves with the air).
        aircraft_wind = tuple(w - lag * push for w, push, lag in zip((wind_x, wind_y), (push_x, push_y),
                                                                     self.aircraft_lag))
        return Belief(mass, drag, (wind_x, wind_y), aircraft_wind,
                      self._roughness(controller, float(wind_y)))

    def _observe(self, controller, state, time) -> None:
        pass

    def start(self, state, time, target, **scenario) -> AdaptiveController:
        """The adaptive NMPC's start (the nominal optimum, tracked on the true model), its first re-solve one
        ``resolve_period`` in. Not at once: from the hanging start, whose lower-link transient one 30-node
        segment does not resolve, that re-solve ran past the 50-iteration budget or into a poorer optimum, and
        the re-solves after it from that plan failed on, in 8 of 200 calm, physics-randomized episodes (seeds
        3014, 3027, 3034, 3119, 3122, 3145, 3178, 3184), each flight leaving its bounds or missing."""
        if scenario.get("scenario") is None:
            raise ValueError("OracleNMPCPolicy is privileged: start needs scenario=")
        return super().start(state, time, target, **scenario)
