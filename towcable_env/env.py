"""``CableRendezvous-v0``: put the tip of an aircraft-towed cable on a ground target."""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .batch import EpisodeBatch
from .kernel import RUNNING
from .observation import OBSERVATION_HIGH, OBSERVATION_LOW
from .scenario import EnvConfig, sample_scenario


def validate_actions(actions, shape: tuple[int, ...]) -> np.ndarray:
    """The actions as float64, or a ``ValueError`` for a wrong shape or a non-finite entry."""
    array = np.asarray(actions, dtype=np.float64)
    if array.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"action must be finite (NaN and infinity are not allowed), got {actions!r}")
    return array


class CableRendezvousEnv(gym.Env):
    """
    ## Description

    An aircraft tows a payload on a 1000 m cable, modelled as two rigid massive links:
    the upper one, of length `l`, is reeled in and out at the aircraft; the lower one
    is 500 m long. Choosing the aircraft's forward and vertical accelerations and the
    reel's acceleration, the agent must bring the payload down onto a point on the
    ground as fast as possible, with little control effort, through wind gusts
    (Sgarioto and Trivailo, "Cable assisted rendezvous for aircraft with surface
    locations", IFAC 2005). The dynamics are `towcable_env.model.state_derivative`,
    the same code the pseudospectral optimum and the LQR tracker in `baselines` use.

    Coordinates (SI): `x` forward, `y` up, origin at the aircraft's start, ground at
    `y = -1500 m`; link angles from the downward vertical, positive trailing.

    ## Action Space

    `Box(-1, 1, (3,), float32)`, scaled to the paper's bounds; actions outside are
    clipped, a NaN or infinite entry or a wrong shape raises `ValueError`.

    | Num | Action                                   | Min  | Max | Scaled to (m/s^2) |
    |-----|------------------------------------------|------|-----|-------------------|
    | 0   | aircraft forward acceleration `u1` (air-relative) | -1 | 1 | ±10  |
    | 1   | aircraft vertical acceleration `u2` (air-relative) | -1 | 1 | ±7.5 |
    | 2   | reel acceleration `u3 = ldd`             | -1   | 1   | ±7.5              |

    ## Observation Space

    `Box((17,), float32)`, each entry of order one (`towcable_env.observation`;
    `state_from_observation` converts entries 0-12 back to SI state, time and target):

    | Num   | Observation                                    | Scale         |
    |-------|------------------------------------------------|---------------|
    | 0-1   | aircraft position `x, y`                       | 1000 m        |
    | 2-3   | link angles `theta1, theta2`                   | rad           |
    | 4     | upper-link length `l`                          | 1000 m        |
    | 5-6   | aircraft velocity `xd, yd`                     | 65 m/s        |
    | 7-8   | link rates `theta1d, theta2d`                  | 0.065 rad/s   |
    | 9     | reel rate `ld`                                 | 65 m/s        |
    | 10-11 | target minus tip `(dx, dy)`                    | 1000 m        |
    | 12    | elapsed time                                   | 15.38 s       |
    | 13-14 | tip velocity `(vx, vy)`                        | 65 m/s        |
    | 15    | target minus predicted impact point, along `x` | 1000 m        |
    | 16    | predicted time to impact                       | 15.38 s       |

    Entries 13-16 are computed from the state: where the tip would meet the
    ground if it kept its velocity, `tau = h / max(-vy, 1 m/s)` from its height
    `h`, capped at 60 s; they are clipped to their bounds. The wind is not
    observed; `info["wind"]` reports it.

    ## Rewards

    `towcable_env.reward.step_reward`, one function. Per step: minus `cost_weight`
    times the step's share of the paper's cost J (non-dimensional duration plus
    half the squared non-dimensional control times that duration), plus the
    potential-based shaping `gamma * phi(s') - phi(s)` with
    `phi = -shaping_weight * sqrt(dx^2 + (shaping_vertical_weight * dy)^2) / 1000 m`.
    With `gamma` the agent's discount the shaping adds `gamma^T phi(s_T) - phi(s_0)`
    to the discounted return whatever the path, so it never pays for lingering.
    At a touchdown: `success_bonus` on a rendezvous, plus
    `precision_bonus * exp(-miss / precision_scale) + approach_bonus * exp(-miss / approach_scale)`
    for any miss. Any other end (the time limit included) costs `failure_penalty`
    plus the time cost of the time left to the limit, so that ending early never
    saves what a touchdown pays. With the defaults, on scripted episodes, the
    return is 52.3 for a 0 m miss, 49.8 (4 m), 38.8 (6 m), 30.8 (50 m),
    28.2 (300 m) and 3.9 for a time-out (`python -m baselines.reward_table`).

    ## Starting State

    The paper's: level flight at 65 m/s, 1500 m above the ground, 1000 m of cable
    hanging vertically, `s0 = (0, 0, 0, 0, 500, 65, 0, 0, 0, 0)`; target
    `(2000, -1500)`. `randomize_target` draws the target's `x` (default range
    1500-2500 m); `randomize_initial_state` the speed (55-75 m/s), the upper-link
    length (400-600 m) and both angles (±0.1 rad). `reset(options=...)` sets
    `initial_state` (10 SI values), `target` (2) and `gusts` (a `GustSchedule`,
    `"paper"`, `"none"` or a list of `Gust`) exactly.

    The episode drawn at reset is public as `env.unwrapped.scenario` (the vector
    env: `envs.scenarios[i]`), a `towcable_env.scenario.Scenario`: the initial state,
    the target, the whole gust schedule and the physical parameters. A learner never
    sees it; a baseline that knows the future does (`baselines.clairvoyant`).

    ## Episode End

    Terminated when the tip reaches the ground (`info["is_success"]` if within
    `capture_radius` of the target, measured where the tip's path crosses the
    ground inside the step, and the aircraft can still pull out: altitude minus
    `yd^2 / (2 * 7.5 m/s^2)` when descending at least 100 m); when the aircraft
    falls below 100 m above the ground; when the upper link leaves [10 m, 3000 m];
    when the state stops being finite; or when an observation would leave the
    observation space; and at `time_limit` (60 s, whatever the control period),
    with the penalty of an end without touchdown. `info["termination_reason"]`
    says which (`touchdown`, `aircraft_too_low`, `cable_too_short`,
    `cable_too_long`, `non_finite_state`, `out_of_bounds`, `time_limit`). The time
    limit is reported as `terminated`, not `truncated`: the elapsed time is
    observed, so the limit is part of the task (Pardo et al., "Time Limits in
    Reinforcement Learning", 2018) and a value estimate must not bootstrap past
    it. No `TimeLimit` wrapper is registered: the environment never truncates.

    `info`: `time`, `tip_position`, `distance_to_target`, `miss_distance` (once the
    episode has ended), `is_success`, `cost_J` (the paper's cost so
    far), `wind`, `termination_reason`.

    ## Arguments

    - `gusts`: `"random"` (default; `gust_sampler` draws 0-3 half-sine gusts of up to
      ±4 m/s per component, onsets 0-30 s, durations 3-10 s), `"paper"` or `"none"`.
    - `gust_sampler`: a `GustSampler` or a dict of its fields; `gust_shape`:
      `"half-sine"`, `"full-sine"` or `"one-minus-cosine"`.
    - `capture_radius`: 5.0 m.
    - `randomize_target`, `randomize_initial_state`, `randomize_physics`: `False`,
      `True` (default ranges) or a dict of `(low, high)` ranges; physics scales the
      payload mass (0.8-1.2), both drag coefficients (0.8-1.2) and the air density
      (0.9-1.1).
    - `params`: a `CableParams` or a dict of its fields (paper Table 1 by default).
    - `control_period`: 0.1 s (0.005-1 s), each action held that long, integrated in RK4
      steps of at most 0.05 s (two at 0.1 s).
    - `time_limit`: 60 s.
    - Reward weights (`towcable_env.reward.RewardWeights`): `cost_weight=1`,
      `shaping_weight=10`, `shaping_vertical_weight=2.5`, `gamma=0.999` (set it to
      the agent's discount), `success_bonus=10`, `precision_bonus=10`,
      `precision_scale=15` m, `approach_bonus=5`, `approach_scale=100` m,
      `failure_penalty=5`.
    - `render_mode`: `"human"` or `"rgb_array"`.

    Unknown keyword arguments or out-of-range values raise `ValueError`.

    ```python
    >>> import gymnasium as gym
    >>> import towcable_env
    >>> env = gym.make("CableRendezvous-v0", gusts="paper")
    >>> observation, info = env.reset(seed=0)
    ```

    ## Version History

    * v0: Initial version (unreleased; changed in place before any release: the
      reward graded inside the last 100 m, shaping at the agent's discount, the
      time limit a terminal end with a penalty, observation entries 13-16).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, **kwargs: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.config = EnvConfig.from_kwargs(**kwargs)
        self.render_mode = render_mode
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = spaces.Box(OBSERVATION_LOW, OBSERVATION_HIGH, dtype=np.float32)
        self._batch = EpisodeBatch(1, self.config)
        self._renderer = None
        self._tip_trail: list[np.ndarray] = []

    @property
    def state(self) -> np.ndarray:
        """The SI state (a copy)."""
        return self._batch.states[0].copy()

    @property
    def scenario(self):
        """The current episode's :class:`~towcable_env.scenario.Scenario`."""
        return self._batch.scenarios[0]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._batch.load([0], [sample_scenario(self.np_random, self.config, options)])
        self._tip_trail = [self._batch.tips[0, :2].copy()]
        if self.render_mode == "human":
            self.render()
        return self._batch.observations[0].copy(), self._batch.info(0)

    def step(self, action):
        if self._batch.scenarios[0] is None:
            raise RuntimeError("call reset() before step()")
        batch = self._batch
        batch.step(validate_actions(action, (3,))[None])
        terminated = bool(batch.reasons[0] != RUNNING)
        self._tip_trail.append(batch.tips[0, :2].copy())
        if self.render_mode == "human":
            self.render()
        return batch.observations[0].copy(), float(batch.rewards[0]), terminated, False, batch.info(0)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                'You can specify the render_mode at initialization, e.g. gym.make("CableRendezvous-v0", render_mode="rgb_array")'
            )
            return None
        if self._renderer is None:
            from .rendering import CableRenderer

            self._renderer = CableRenderer(self.render_mode, self.metadata["render_fps"])
        batch = self._batch
        return self._renderer.render(
            batch.states[0], batch.targets[0], float(batch.times[0]), batch.winds[0],
            self.scenario.params, np.array(self._tip_trail),
        )

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
