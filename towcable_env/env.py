"""``CableRendezvous-v0``: put the tip of an aircraft-towed cable on a ground target."""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .batch import EpisodeBatch
from .kernel import RUNNING
from .observation import observation_bounds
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

    An aircraft tows a payload on a 1000 m cable; choosing the aircraft's forward and vertical
    accelerations and the reel's acceleration, the agent must bring the payload down onto a
    point on the ground as fast as possible, with little control effort, through wind gusts
    (Sgarioto and Trivailo, "Cable assisted rendezvous for aircraft with surface locations",
    IFAC 2005). The dynamics are `towcable_env.model.state_derivative`, the same code the
    pseudospectral optimum, the trackers and NMPC in `baselines` use.

    The aircraft is infinitely heavy and flies where its accelerations take it, plus what
    the wind gives it through a first-order lag per axis (33 s along its path, 1 s
    vertically: docs/model.md, "The aircraft's response to wind"); the cable
    is two straight inextensible links with mass (the upper one of length `l`, paid out
    from a reel on the aircraft, the lower one 500 m), the payload a 0.75 m sphere; in-plane
    motion, gravity and quadratic drag only (`towcable_env/model.py`, docs/model.md).
    Coordinates (SI): `x` forward, `y` up, origin at the aircraft's start, ground at
    `y = -1500 m`; link angles from the downward vertical, positive trailing. Each action
    is held for 0.1 s and integrated in RK4 steps of at most 0.05 s (two at 0.1 s, twenty
    at the longest period, 1 s), split at gust onsets and ends and at turbulence knots
    that fall inside a step
    (`towcable_env/integrator.py`; it agrees with `solve_ivp` at rtol 1e-10 to better
    than 1e-3 m in tip position over 30 s with gusts and a varying control, at periods of
    0.05, 0.1, 0.5 and 1 s: tested).

    The cable on N links (`cable_links=N`, 2 to 32; default 2, the model above, bit for bit):
    the upper link is the reeled one, the lower 500 m is split into `N - 1` equal rigid links,
    each with its share of the cable's mass and its own drag, the payload at the tip
    (`towcable_env/chain.py`, docs/model.md's section "The N-link cable"; the
    single and the vector env run the same kernel, its equations link by link in SIMD lanes).
    The state then has `2N + 6` entries, `(x, y, theta1..thetaN, l, xd, yd, theta1d..thetaNd, ld)`.
    The lower links' zigzag grows faster with N, so the RK4 step is at most
    `min(0.05 s, 0.6 s / (N - 1))` (0.05 s up to 13 links; docs/model.md's rule with
    margin: stable to 2.3 times the level-flight tension), the control period split into equal
    steps; at 8 links it agrees with `solve_ivp` to better than 1e-3 m of tip over 30 s with
    gusts and a varying control (tested). `CableRendezvousEightLink-v0` is the rendezvous on 8 links.

    ## Action Space

    `Box(-1, 1, (3,), float32)`, scaled to the paper's bounds. Out-of-range actions are
    clipped; a NaN or infinite action or a wrong shape raises `ValueError`.

    | Num | Action | Scaled to |
    |---|---|---|
    | 0 | aircraft forward acceleration `u1` (air-relative) | ±10 m/s² |
    | 1 | aircraft vertical acceleration `u2` (air-relative) | ±7.5 m/s² |
    | 2 | reel acceleration `u3 = ldd` | ±7.5 m/s² |

    ## Observation Space

    `Box((17,), float32)` whatever `cable_links`, so that every policy flies every N; each entry of
    order one (`towcable_env/observation.py`):

    | Num | Observation | Scale |
    |---|---|---|
    | 0-1 | aircraft position `x, y` | 1000 m |
    | 2-3 | link angles `theta1, theta2` | rad |
    | 4 | upper-link length `l` | 1000 m |
    | 5-6 | aircraft velocity `xd, yd` | 65 m/s |
    | 7-8 | link rates `theta1d, theta2d` | 65/1000 rad/s |
    | 9 | reel rate `ld` | 65 m/s |
    | 10-11 | target minus tip `(dx, dy)` | 1000 m |
    | 12 | elapsed time | 1000/65 s |
    | 13-14 | tip velocity `(vx, vy)` | 65 m/s |
    | 15 | target minus predicted impact point, along `x` | 1000 m |
    | 16 | predicted time to impact | 1000/65 s |
    | 17 to 16 + N | `observation="full"` only: every link's angle `theta1..thetaN` | rad |
    | 17 + N to 16 + 2N | `observation="full"` only: every link's rate `theta1d..thetaNd` | 65/1000 rad/s |

    On N >= 3 links, entries 3 and 8 are the angle and rate of the chord from the upper link's
    lower end to the tip (measured as a link's, within pi of the lower links' mean angle), the
    lower link's for N = 2. `observation="full"` gives `Box((17 + 2N,), float32)`: the 17 entries,
    then every link's angle and rate, clipped to the bounds of entries 2 and 7 (they never end an
    episode).

    The layout is public: `towcable_env.observation_from_state(state, time, target)` and
    `towcable_env.state_from_observation(observation) -> (state, time, target)` convert
    between observations and SI values, so the baselines act from observations alone (two links;
    `state_from_observation(observation, links=N)` takes a full observation of N links, and refuses a
    standard one: it holds the chord, not every link).
    Entries 13-16 are features for learners, computed from the state: where the tip would
    meet the ground if it kept its velocity (`tau = h / max(-vy, 1 m/s)` from its height,
    capped at 60 s), clipped to their bounds. The wind is not observed; `info["wind"]`
    reports it.

    ## Rewards

    One function, `towcable_env.reward.step_reward` (weights in `RewardWeights`, each an
    env argument). Per step: minus `cost_weight` times the step's share of the paper's cost
    J (non-dimensional duration plus half the squared non-dimensional control times it,
    eq. 10), plus the potential-based shaping `gamma * phi(s') - phi(s)`, with
    `phi = -shaping_weight * sqrt(dx² + (shaping_vertical_weight * dy)²) / 1000 m` (the
    vertical gap weighs 2.5 times: the tip answers the vertical controls late). With
    `gamma` the agent's own discount (an env argument; the shipped YAMLs set it to theirs)
    the shaping adds `gamma^T phi(s_T) - phi(s_0)` to the discounted return whatever the
    path: it never pays for lingering, and its only policy-dependent part is a linear
    penalty on the distance left at the end. At a touchdown: `success_bonus` (10) on a
    rendezvous, plus `precision_bonus * exp(-miss / 15 m) + approach_bonus * exp(-miss / 100 m)`
    (10 and 5) for any miss. Any other end, the time limit included, costs
    `failure_penalty` (5) plus the time cost of the time left to the limit, so that ending
    early never saves the time cost a touchdown pays.

    What that pays, on scripted episodes (the open-loop optimum without gusts, the target
    moved along the ground to make it miss by the given distance; the time-out is `a = 0`
    for 60 s; `python -m baselines.reward_table`, tested in `tests/test_reward.py`):

    | outcome | miss (m) | end (s) | return | discounted return (gamma 0.999) |
    |---|---|---|---|---|
    | touchdown, miss 0 m | 0.01 | 41.4 | 52.34 | 37.64 |
    | touchdown, miss 4 m | 3.99 | 41.4 | 49.84 | 35.98 |
    | touchdown, miss 6 m | 5.99 | 41.4 | 38.79 | 28.68 |
    | touchdown, miss 50 m | 49.99 | 41.4 | 30.83 | 23.45 |
    | touchdown, miss 300 m | 299.99 | 41.4 | 28.15 | 21.89 |
    | time-out (a = 0 for 60 s) | 1436 | 60.0 | 3.91 | 4.34 |

    `info`: `time`, `tip_position`, `distance_to_target`, `is_success`, `cost_J` (the
    paper's cost so far, so that learned policies and the optimum compare on one number),
    `wind` (the total: gusts and turbulence), `termination_reason`, `miss_distance` once the episode has ended, and
    `touchdown_speed` (m/s, the tip's ground speed where it crosses the ground) and `touchdown_time` (s, the
    instant of that crossing, inside the last step; `time` is the step's end) at a touchdown.

    ## Starting State

    The paper's: level flight at 65 m/s, 1500 m above the ground, 1000 m of cable hanging
    vertically, `s0 = (0, 0, 0, 0, 500, 65, 0, 0, 0, 0)`; target `(2000, -1500)`.
    `randomize_target` draws the target's `x` (1500-2500 m), `randomize_initial_state` the
    speed (55-75 m/s), the upper-link length (400-600 m) and both angles (±0.1 rad).
    `reset(options=...)` sets `initial_state` (10 SI values; `2N + 6` on N links), `target` and `gusts` (a
    `GustSchedule`, `"paper"`, `"none"` or a list of `Gust`) exactly. On N links the start is the
    same: every link hanging vertically, the upper one 500 m, 65 m/s; `randomize_initial_state`
    draws the upper link's angle and one angle for every lower link (the lower cable straight), the
    same draws as on two links. `info["tip_position"]` and the touchdown are the chain's tip.

    The episode drawn at reset is public as `env.unwrapped.scenario` (the vector env:
    `envs.scenarios[i]`), a `towcable_env.scenario.Scenario`: the initial state, the target,
    the whole gust schedule, the physical parameters and the turbulence realization (drawn
    last, so that the other draws of a seed do not change with it). A learner never sees it; a baseline
    that knows the future does (`baselines.clairvoyant`).

    ## Episode End

    Terminated when the tip reaches the ground: a success (`info["is_success"]`) if within
    `capture_radius` (5 m) of the target, measured where the tip's path crosses the
    ground inside the step (cubic Hermite interpolation: the tip moves about 6.5 m per
    step), with the aircraft still able to pull out (altitude minus `yd²/(2·7.5 m/s²)`
    when descending at least 100 m), and, where `max_touchdown_speed` is set (`CableDelivery-v0`),
    the tip's ground speed there at most that. Also terminated when the aircraft falls below 100 m
    above the ground, when the upper link leaves [10 m, 3000 m], when the state stops being
    finite, or when an observation would leave the observation space;
    Terminated, too, at `time_limit` (60 s whatever the control period), with the penalty
    of an end without touchdown: the elapsed time is observed, so the limit is part of the
    task and is reported as `terminated`, not `truncated` (Pardo et al., *Time Limits in
    Reinforcement Learning*, 2018); no `TimeLimit` wrapper is registered.
    `info["termination_reason"]` says which (`touchdown`, `aircraft_too_low`,
    `cable_too_short`, `cable_too_long`, `non_finite_state`, `out_of_bounds`, `time_limit`).

    ## Arguments

    | argument | default | meaning |
    |---|---|---|
    | `gusts` | `"random"` | `"random"`, `"paper"` or `"none"` |
    | `gust_sampler` | `GustSampler()` | 0-3 gusts, each component of the amplitude in ±4 m/s (the paper's reach 3.75), onsets 0-30 s, durations 3-10 s; a `GustSampler` or a dict of its fields |
    | `gust_shape` | `"half-sine"` | also `"full-sine"` and `"one-minus-cosine"` |
    | `turbulence` | `None` | Dryden turbulence added to the gusts: `"light"`, `"moderate"`, `"severe"`, or a dict of `level`, `sigma_u`, `sigma_w` (m/s), `length_u`, `length_w` (m), `knot_spacing` (s, 0.25; 0.25 / 2^r refines the same field); or a list of those (and `None`/`"none"`), one drawn per episode |
    | `aircraft_lag` | `(33.0, 1.0)` | s, along x and y: the aircraft follows the wind through these first-order lags (docs/model.md); per axis 0 (the paper's instant push) or at least 0.1 s (two RK4 steps resolve the lag's transient) |
    | `capture_radius` | 5.0 | m |
    | `randomize_target`, `randomize_initial_state`, `randomize_physics` | `False` | `True` (the ranges above) or a dict of `(low, high)` ranges; physics scales the payload mass (0.8-1.2), both drag coefficients (0.8-1.2) and the air density (0.9-1.1) |
    | `params` | Table 1 | a `CableParams` or a dict of its fields |
    | `control_period` | 0.1 | s, 0.005 to 1; each action held that long, integrated in RK4 steps of at most 0.05 s |
    | `time_limit` | 60.0 | s, whatever the control period (at most 600) |
    | `cost_weight`, `shaping_weight`, `shaping_vertical_weight`, `gamma` | 1, 10, 2.5, 0.999 | reward: cost and shaping (set `gamma` to the agent's discount) |
    | `success_bonus`, `precision_bonus`, `precision_scale`, `approach_bonus`, `approach_scale`, `failure_penalty` | 10, 10, 15 m, 5, 100 m, 5 | reward: the episode's end |
    | `max_touchdown_speed` | `None` | m/s: a touchdown succeeds only at most this fast (the delivery task, `CableDelivery-v0`) |
    | `speed_bonus`, `speed_scale` | 0 (10 with a `max_touchdown_speed`), 20 m/s | reward: `speed_bonus * exp(-speed / speed_scale)` at a touchdown |
    | `cable_links` | 2 | the cable's rigid links, an integer from 2 to 32 (the upper one reeled, the lower 500 m in `N - 1` equal links; `towcable_env/chain.py`) |
    | `observation` | `"standard"` | `"standard"` (17 entries) or `"full"` (plus every link's angle and rate: `17 + 2N`) |
    | `render_mode` | `None` | `"human"` or `"rgb_array"` (pygame, as Gymnasium's classic control); every link is drawn |

    Unknown keyword arguments and out-of-range values raise `ValueError` naming what is
    allowed. The vector environment takes the same arguments plus `num_envs`.

    Gusts (`towcable_env/gusts.py`): a gust of amplitude `(Wx, Wy)`, onset `t0` and
    duration `T` blows `(Wx, Wy) sin(pi (t - t0) / T)` during `[t0, t0 + T]` (one positive
    lobe, docs/model.md's reading of the paper); gusts add; the wind acts on the drag and pushes
    the aircraft. `GustSchedule.paper()` is the paper's pair: (-2.5, 3.75) m/s at 2.5 s for
    7.5 s, (1.5, -3.0) m/s at 15 s for 5 s.

    The aircraft's response (docs/model.md): it feels the wind through a first-order lag per
    axis, `d(w_a)/dt = (w - w_a) / tau`, its acceleration the control plus that rate; by
    default `tau = 33 s` along the flight path (its speed follows the air through drag) and
    1.0 s vertically (its plunge, through lift). `aircraft_lag=(0, 0)` is the paper's
    instant push (`dw/dt`), which the paper's experiment (`towcable track`) keeps. The lag is
    solved exactly for gusts and turbulence alike, so the aircraft's acceleration does not
    depend on the turbulence's knots (tested).

    Turbulence (`towcable_env/turbulence.py`): the Dryden model of MIL-F-8785C /
    MIL-HDBK-1797, longitudinal `u` along `x` and vertical `w` along `y`, frozen field
    flown through at the start's airspeed, its scales and intensities those at the start's
    altitude above the ground (at 1500 m: `L = 1750 ft`, `sigma` = 2.19, 3.18 and 7.07 m/s
    for light, moderate and severe, the exceedance levels 1e-2, 1e-3 and 1e-5). It acts on
    the whole system as one wind, as the gusts do, and adds to them. Each episode draws a
    realization at reset: the filters' exact discretization at knots 0.25 s apart, C1 cubic
    between them, split there where a knot falls inside an RK4 step (within 1e-3 m of
    `solve_ivp` over 30 s, severe, at control periods 0.05, 0.07, 0.1 and 1 s: tested; its
    spectrum, sampled between the knots, within 10 % of Dryden's in bands from 0.005 to
    0.6 Hz: tested). Registered:
    `CableRendezvousLightTurbulence-v0`, `CableRendezvousTurbulent-v0` (moderate) and
    `CableRendezvousSevereTurbulence-v0`, each with the random gusts. `turbulence` may also
    be a list of choices (levels, dicts, `None` or `"none"` for calm air): each episode draws
    one, uniformly, after the physics (`env.unwrapped.scenario.turbulence_level` says which).

    The task suite, from easy to hard (`agents.tasks`: each task's test seeds and the
    baselines' figures on them, `towcable task ID`):

    | id | what is drawn per episode | test seeds | difficulty: the teacher lands, the open loop lands |
    |---|---|---|---|
    | `CableRendezvous-v0` | the random gusts (the paper's start and target) | 1000-1199 | NMPC 100 %, 26.5 % |
    | `CableRendezvousAnyStart-v0` | also the target and the start (`randomize_target`, `randomize_initial_state`) | 2000-2199 | NMPC 98.5 %, 32 % |
    | `CableRendezvousRobust-v0` | also the physics (`randomize_physics`) and the air: calm, light or moderate turbulence | 4000-4199 | the adaptive NMPC 100 % (nominal NMPC 50.5 %), 2 % |

    (`docs/results/tasks/<id>/comparison.csv`, flown by `towcable task <id>`.)

    ## Version History

    * v0: Initial version (unreleased, so changed in place: the reward graded inside the
      last 100 m with shaping at the agent's discount, the time limit a terminal end with a
      penalty, observation entries 13-16; RK4 steps of at most 0.05 s at every control
      period, where 1 s periods took steps of 0.5 s; reset options and arguments checked
      against the model's envelope; the episode's scenario public; `info["touchdown_speed"]`
      and the optional `max_touchdown_speed`; the optional Dryden `turbulence`; the
      aircraft's lagged response to the wind, `aircraft_lag`, 33 s and 1 s by default where
      it was pushed instantly; `info["touchdown_time"]`; `cable_links` and `observation`,
      the N-link cable of issue 19, two links by default as before).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, **kwargs: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.config = EnvConfig.from_kwargs(**kwargs)
        self.render_mode = render_mode
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = spaces.Box(*observation_bounds(self.config.cable_links, self.config.observation),
                                            dtype=np.float32)
        self._batch = EpisodeBatch(1, self.config)
        self._renderer = None
        self._tip_trail: list[np.ndarray] = []

    @property
    def state(self) -> np.ndarray:
        """The SI state (a copy): 10 entries for two links, ``2 cable_links + 6`` in
        :func:`towcable_env.chain.chain_state_names`' order for more."""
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
            self.scenario.params, np.array(self._tip_trail), links=self.config.cable_links,
        )

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
