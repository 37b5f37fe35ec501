"""The episodes an environment runs, as arrays: shared by the single and the vector env.

Row ``i`` holds one episode: its state, tip, target, gusts, parameters, time and
running cost. :meth:`EpisodeBatch.step` advances all rows with the compiled
kernel; the single environment is a batch of one, so both environments run the
same code on every step.
"""
from __future__ import annotations

import numpy as np

from . import kernel
from .integrator import rk4_substeps
from .model import CABLE_LENGTH_RANGE, GROUND_HEIGHT, MAX_CLIMB_ACCELERATION, MIN_ALTITUDE
from .observation import observation_size
from .scenario import TURBULENCE_MARGIN, EnvConfig, Scenario, turbulence_choices
from .turbulence import turbulence_knot_count, turbulence_knot_spacing

_REASON_NAMES = np.array(kernel.TERMINATION_REASONS, dtype=object)


class EpisodeBatch:
    """``n`` episodes under one :class:`EnvConfig`."""

    def __init__(self, n: int, config: EnvConfig):
        self.config = config
        links = config.cable_links
        # RK4 steps of at most 0.05 s, shorter from 14 links (towcable_env.chain.max_rk4_step)
        self.substeps = rk4_substeps(config.control_period, links)
        slots = config.gust_slots
        self.states = np.zeros((n, 2 * links + 6))  # towcable_env.chain's state; 10 for two links
        self.tips = np.zeros((n, 4))
        self.targets = np.zeros((n, 2))
        self.gust_rows = np.zeros((n, slots, 6))  # towcable_env.gusts.wind_and_rate's rows
        self.gust_codes = np.zeros((n, slots), dtype=np.int64)
        # Turbulence knots per row, to the time limit: the wind (u, w) and the aircraft's lagged wind
        # (u_a, w_a); spacing 0: none in that row.
        knots = max([1] + [turbulence_knot_count(config.time_limit + TURBULENCE_MARGIN, turbulence_knot_spacing(choice))
                           for choice in turbulence_choices(config) if choice is not None])
        self.turbulence = np.zeros((n, knots, 4))
        self.turbulence_spacings = np.zeros(n)
        self.lags = np.zeros((n, 2))  # the aircraft's lags to the wind (s, x and y)
        self.params = np.zeros((n, 7))
        self.steps = np.zeros(n, dtype=np.int64)
        self.times = np.zeros(n)
        self.cost = np.zeros(n)
        self.scenarios: list[Scenario | None] = [None] * n
        self.limits = np.array([GROUND_HEIGHT, MIN_ALTITUDE, MAX_CLIMB_ACCELERATION, *CABLE_LENGTH_RANGE,
                                config.capture_radius, config.time_limit,
                                np.inf if config.max_touchdown_speed is None else config.max_touchdown_speed])
        self.weights = config.reward_weights.as_tuple()
        # Outputs of the last step.
        self.observations = np.zeros((n, observation_size(links, config.observation)), dtype=np.float32)
        self.rewards = np.zeros(n)
        self.reasons = np.zeros(n, dtype=np.int64)
        self.successes = np.zeros(n, dtype=np.bool_)
        self.miss_distances = np.zeros(n)
        self.touchdown_speeds = np.zeros(n)
        self.touchdown_times = np.zeros(n)
        self.cost_increments = np.zeros(n)
        self.winds = np.zeros((n, 2))
        self.distances = np.zeros(n)

    def load(self, rows, scenarios) -> None:
        """Start the episodes ``rows`` (indices) from ``scenarios`` (one each)."""
        rows = np.asarray(rows, dtype=np.int64)
        for i, scenario in zip(rows, scenarios):
            self.scenarios[i] = scenario
            self.states[i] = scenario.initial_state
            self.targets[i] = scenario.target
            gust_rows, gust_codes = scenario.gusts.arrays
            if len(gust_codes) > self.gust_codes.shape[1]:
                raise ValueError(f"at most {self.gust_codes.shape[1]} gusts per episode, got {len(gust_codes)}")
            self.gust_rows[i] = 0.0
            self.gust_rows[i, : len(gust_codes)] = gust_rows
            self.gust_codes[i, : len(gust_codes)] = gust_codes
            self.params[i] = scenario.params.as_vector()
            self.turbulence[i] = 0.0
            self.turbulence_spacings[i] = 0.0
            if scenario.turbulence is not None:
                knots = scenario.turbulence.knots
                if knots.shape[0] > self.turbulence.shape[1]:
                    raise ValueError(f"a turbulence realization of {knots.shape[0]} knots, more than the "
                                     f"{self.turbulence.shape[1]} this environment's time limit holds")
                table = scenario.turbulence.table[0]
                self.turbulence[i, : knots.shape[0]] = table
                self.turbulence[i, knots.shape[0]:] = table[-1]
                self.turbulence_spacings[i] = scenario.turbulence.spacing
            self.lags[i] = scenario.gusts.aircraft_lag
        if not np.all(np.isfinite(self.states[rows])):
            raise ValueError(f"initial state must be finite, got {self.states[rows]}")
        self.steps[rows] = 0
        self.times[rows] = 0.0
        self.cost[rows] = 0.0
        self.reasons[rows] = kernel.RUNNING
        self.successes[rows] = False
        self.miss_distances[rows] = 0.0
        self.touchdown_speeds[rows] = 0.0
        self.touchdown_times[rows] = 0.0
        self.rewards[rows] = 0.0
        kernel.start_rows(rows, self.states, self.targets, self.gust_rows, self.gust_codes, self.turbulence,
                          self.turbulence_spacings, self.lags, self.params, self.tips, self.distances, self.winds,
                          self.observations)

    def step(self, actions: np.ndarray) -> None:
        """Advance every row by one control period under ``actions`` (n, 3) in [-1, 1]."""
        period = self.config.control_period
        start_times = self.steps * period  # from the step count, so that time does not drift
        kernel.step_batch(
            self.states, self.tips, actions, start_times, self.targets, self.gust_rows, self.gust_codes,
            self.turbulence, self.turbulence_spacings, self.lags, self.params, period, self.substeps, self.limits,
            self.weights, self.observations, self.rewards, self.reasons, self.successes, self.miss_distances,
            self.touchdown_speeds, self.touchdown_times, self.cost_increments, self.distances, self.winds,
        )
        self.steps += 1
        self.times = self.steps * period
        self.cost += self.cost_increments

    def info(self, i: int) -> dict:
        """The ``info`` of row ``i`` (the single environment's)."""
        reason = int(self.reasons[i])
        info = {
            "time": float(self.times[i]),
            "tip_position": self.tips[i, :2].copy(),
            "distance_to_target": float(self.distances[i]),
            "is_success": bool(self.successes[i]),
            "cost_J": float(self.cost[i]),
            "wind": self.winds[i].copy(),
            "termination_reason": kernel.TERMINATION_REASONS[reason],
        }
        if reason != kernel.RUNNING:
            info["miss_distance"] = float(self.miss_distances[i])
        if reason == kernel.TOUCHDOWN:
            info["touchdown_speed"] = float(self.touchdown_speeds[i])
            info["touchdown_time"] = float(self.touchdown_times[i])
        return info

    def infos(self) -> dict:
        """The ``info`` of every row, as arrays, laid out as ``SyncVectorEnv`` lays out single infos.

        Every key ``k`` comes with its mask ``_k`` (Gymnasium's convention);
        ``miss_distance`` is present only where an episode ended, and absent when none did;
        ``touchdown_speed`` and ``touchdown_time`` likewise where one touched down.
        """
        ended = self.reasons != kernel.RUNNING
        values = {
            "time": self.times.copy(),
            "tip_position": self.tips[:, :2].copy(),
            "distance_to_target": self.distances.copy(),
            "is_success": self.successes.copy(),
            "cost_J": self.cost.copy(),
            "wind": self.winds.copy(),
            "termination_reason": _REASON_NAMES[self.reasons],
        }
        infos = {}
        for name, array in values.items():  # every row has these keys
            infos[name] = array
            infos["_" + name] = np.ones(self.times.size, dtype=np.bool_)
        if ended.any():
            infos["miss_distance"] = np.where(ended, self.miss_distances, 0.0)
            infos["_miss_distance"] = ended
        touched = self.reasons == kernel.TOUCHDOWN
        if touched.any():
            infos["touchdown_speed"] = np.where(touched, self.touchdown_speeds, 0.0)
            infos["_touchdown_speed"] = touched
            infos["touchdown_time"] = np.where(touched, self.touchdown_times, 0.0)
            infos["_touchdown_time"] = touched
        return infos
