"""The public observation layout of CableRendezvous-v0, and its inverse.

An observation is 13 float32 entries, each of order one:

=====  ==================================================  =========
index  entry                                                unit
=====  ==================================================  =========
0-9    the state ``(x, y, theta1, theta2, l, xd, yd,        MODEL.md's
       theta1d, theta2d, ld)`` made non-dimensional         scales
10-11  target minus tip, ``(dx, dy)``                        1000 m
12     elapsed time                                         1000 m / 65 m/s
=====  ==================================================  =========

Lengths are divided by 1000 m, speeds by 65 m/s, angular rates by 65/1000 1/s,
time by 1000/65 s (:data:`towcable_env.model.STATE_SCALE`). The baselines act
from observations alone through :func:`state_from_observation`.
"""
from __future__ import annotations

import numpy as np

from .model import LENGTH_SCALE, STATE_SCALE, TIME_SCALE, CableParams, tip_position

OBSERVATION_DIM = 13
OBSERVATION_NAMES = (
    "x", "y", "theta1", "theta2", "l", "xd", "yd", "theta1d", "theta2d", "ld",
    "target_dx", "target_dy", "time",
)
#: Bounds of the observation space; an episode that would leave them ends (``"out_of_bounds"``).
OBSERVATION_HIGH = np.array(
    [20.0, 10.0, 4 * np.pi, 4 * np.pi, 3.5, 10.0, 10.0, 50.0, 50.0, 10.0, 20.0, 20.0, 100.0], dtype=np.float32
)
OBSERVATION_LOW = -OBSERVATION_HIGH
OBSERVATION_LOW[12] = 0.0


def observation_entries(state, time, tip, target):
    """The 13 entries as a tuple; ``state``, ``tip`` and ``target`` indexed by component.

    Written over indexing and arithmetic only, so that the compiled step kernel
    and :func:`observation_from_state` share it.
    """
    return (
        state[0] / STATE_SCALE[0], state[1] / STATE_SCALE[1], state[2] / STATE_SCALE[2],
        state[3] / STATE_SCALE[3], state[4] / STATE_SCALE[4], state[5] / STATE_SCALE[5],
        state[6] / STATE_SCALE[6], state[7] / STATE_SCALE[7], state[8] / STATE_SCALE[8],
        state[9] / STATE_SCALE[9],
        (target[0] - tip[0]) / LENGTH_SCALE, (target[1] - tip[1]) / LENGTH_SCALE, time / TIME_SCALE,
    )


def observation_from_state(state, time, target, params: CableParams | None = None) -> np.ndarray:
    """SI state(s) ``(..., 10)``, time(s) ``(...)`` in s and target(s) ``(..., 2)`` to observations."""
    state = np.asarray(state, dtype=float)
    tip = tip_position(state, params)
    target = np.broadcast_to(np.asarray(target, dtype=float), tip.shape)
    time = np.broadcast_to(np.asarray(time, dtype=float), tip.shape[:-1])
    entries = observation_entries(np.moveaxis(state, -1, 0), time, np.moveaxis(tip, -1, 0), np.moveaxis(target, -1, 0))
    return np.stack(np.broadcast_arrays(*entries), axis=-1).astype(np.float32)


def state_from_observation(observation, params: CableParams | None = None):
    """Inverse of :func:`observation_from_state`: ``(state, time, target)`` in SI units.

    Accepts one observation ``(13,)`` or a batch ``(n, 13)``. The values are those
    of the float32 observation (lengths good to about 0.1 mm).
    """
    observation = np.asarray(observation, dtype=float)
    if observation.shape[-1:] != (OBSERVATION_DIM,) or observation.ndim > 2:
        raise ValueError(f"observation must have shape ({OBSERVATION_DIM},) or (n, {OBSERVATION_DIM}), got {observation.shape}")
    state = observation[..., :10] * STATE_SCALE
    time = observation[..., 12] * TIME_SCALE
    target = tip_position(state, params) + observation[..., 10:12] * LENGTH_SCALE
    return state, time, target
