"""The public observation layout of CableRendezvous-v0, and its inverse.

An observation is 17 float32 entries, each of order one:

=====  ==================================================  =========
index  entry                                                unit
=====  ==================================================  =========
0-9    the state ``(x, y, theta1, theta2, l, xd, yd,        docs/model.md's
       theta1d, theta2d, ld)`` made non-dimensional         scales
10-11  target minus tip, ``(dx, dy)``                        1000 m
12     elapsed time                                         1000 m / 65 m/s
13-14  tip velocity ``(vx, vy)``                             65 m/s
15     target minus predicted impact point, along x         1000 m
16     predicted time to impact                             1000 m / 65 m/s
=====  ==================================================  =========

Lengths are divided by 1000 m, speeds by 65 m/s, angular rates by 65/1000 1/s,
time by 1000/65 s (:data:`towcable_env.model.STATE_SCALE`). Entries 0-12 hold
the state, time and target (:func:`state_from_observation` inverts them; the
baselines act from observations alone through it). Entries 13-16 are features
computed from the state, for learners: the tip's velocity and where the tip
would meet the ground if it kept that velocity, ``tau = h / max(-vy, 1 m/s)``
from its height ``h`` above the ground, capped at 60 s (see
:func:`impact_prediction`); they are clipped to their bounds, never ending an
episode.
"""
from __future__ import annotations

import numpy as np

from .model import GROUND_HEIGHT, LENGTH_SCALE, SPEED_SCALE, STATE_SCALE, TIME_SCALE, CableParams, tip_position, tip_velocity

OBSERVATION_DIM = 17
#: Entries from this index on are features derived from the state (clipped, never ending an episode).
FEATURE_START = 13
OBSERVATION_NAMES = (
    "x", "y", "theta1", "theta2", "l", "xd", "yd", "theta1d", "theta2d", "ld",
    "target_dx", "target_dy", "time", "tip_vx", "tip_vy", "impact_dx", "time_to_impact",
)
#: The longest predicted time to impact, s (a tip that does not descend is "60 s away").
MAX_TIME_TO_IMPACT = 60.0
#: The slowest descent the prediction divides by, m/s.
MIN_DESCENT_RATE = 1.0
#: Bounds of the observation space; an episode whose state, target or time would leave them ends
#: (``"out_of_bounds"``); the features (13-16) are clipped to theirs.
OBSERVATION_HIGH = np.array(
    [20.0, 10.0, 4 * np.pi, 4 * np.pi, 3.5, 10.0, 10.0, 50.0, 50.0, 10.0, 20.0, 20.0, 100.0,
     20.0, 20.0, 50.0, MAX_TIME_TO_IMPACT / TIME_SCALE], dtype=np.float32
)
OBSERVATION_LOW = -OBSERVATION_HIGH
OBSERVATION_LOW[12] = 0.0
OBSERVATION_LOW[16] = 0.0


def impact_prediction(tip_x, tip_y, tip_vx, tip_vy):
    """``(x, tau)``: where and in how long (s) the tip meets the ground if it keeps its velocity.

    ``tau = h / max(-vy, MIN_DESCENT_RATE)`` from the height ``h >= 0`` above the
    ground, capped at :data:`MAX_TIME_TO_IMPACT`. Scalars only (the kernel's form).
    """
    height = max(tip_y - GROUND_HEIGHT, 0.0)
    tau = min(height / max(-tip_vy, MIN_DESCENT_RATE), MAX_TIME_TO_IMPACT)
    return tip_x + tip_vx * tau, tau


def observation_entries(state, time, tip, target):
    """The 17 entries as a tuple; ``state``, ``tip`` (x, y, vx, vy) and ``target`` indexed by component.

    Written over indexing, arithmetic, ``min`` and ``max`` only, so that the
    compiled step kernel and :func:`observation_from_state` share it (scalars).
    """
    impact_x, tau = impact_prediction(tip[0], tip[1], tip[2], tip[3])
    return (
        state[0] / STATE_SCALE[0], state[1] / STATE_SCALE[1], state[2] / STATE_SCALE[2],
        state[3] / STATE_SCALE[3], state[4] / STATE_SCALE[4], state[5] / STATE_SCALE[5],
        state[6] / STATE_SCALE[6], state[7] / STATE_SCALE[7], state[8] / STATE_SCALE[8],
        state[9] / STATE_SCALE[9],
        (target[0] - tip[0]) / LENGTH_SCALE, (target[1] - tip[1]) / LENGTH_SCALE, time / TIME_SCALE,
        tip[2] / SPEED_SCALE, tip[3] / SPEED_SCALE, (target[0] - impact_x) / LENGTH_SCALE, tau / TIME_SCALE,
    )


def observation_from_state(state, time, target, params: CableParams | None = None) -> np.ndarray:
    """SI state(s) ``(..., 10)``, time(s) ``(...)`` in s and target(s) ``(..., 2)`` to observations.

    The environment's observation of that state, features clipped as it clips them.
    """
    state = np.asarray(state, dtype=float)
    tips = np.concatenate([tip_position(state, params), tip_velocity(state, params)], axis=-1)
    batch = tips.shape[:-1]
    targets = np.broadcast_to(np.asarray(target, dtype=float), (*batch, 2)).reshape(-1, 2)
    times = np.broadcast_to(np.asarray(time, dtype=float), batch).reshape(-1)
    states, tips = state.reshape(-1, 10), tips.reshape(-1, 4)
    rows = np.array([observation_entries(s, t, p, g) for s, t, p, g in zip(states, times, tips, targets)])
    rows[:, FEATURE_START:] = np.clip(rows[:, FEATURE_START:], OBSERVATION_LOW[FEATURE_START:],
                                      OBSERVATION_HIGH[FEATURE_START:])
    return rows.reshape(*batch, OBSERVATION_DIM).astype(np.float32)


def checked_observations(observation) -> np.ndarray:
    """``observation`` (17,) or (n, 17) as an array, or ``ValueError`` naming what is wrong (a policy's input check)."""
    observation = np.asarray(observation)
    if observation.ndim not in (1, 2) or observation.shape[-1] != OBSERVATION_DIM:
        raise ValueError(f"observation must have shape ({OBSERVATION_DIM},) or (n, {OBSERVATION_DIM}), "
                         f"got {observation.shape}")
    if not np.issubdtype(observation.dtype, np.number) or not np.all(np.isfinite(observation)):
        raise ValueError("observation must be finite numbers")
    return observation


def state_from_observation(observation, params: CableParams | None = None):
    """Inverse of :func:`observation_from_state`: ``(state, time, target)`` in SI units.

    Accepts one observation ``(17,)`` or a batch ``(n, 17)`` (entries 0-12 are
    used). The values are those of the float32 observation (lengths good to
    about 0.1 mm).
    """
    observation = np.asarray(observation, dtype=float)
    if observation.shape[-1:] != (OBSERVATION_DIM,) or observation.ndim > 2:
        raise ValueError(f"observation must have shape ({OBSERVATION_DIM},) or (n, {OBSERVATION_DIM}), got {observation.shape}")
    state = observation[..., :10] * STATE_SCALE
    time = observation[..., 12] * TIME_SCALE
    target = tip_position(state, params) + observation[..., 10:12] * LENGTH_SCALE
    return state, time, target
