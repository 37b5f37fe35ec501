"""The public observation layout of CableRendezvous-v0, and its inverse.

An observation is 17 float32 entries, each of order one, whatever the cable's number of links ``N``
(``cable_links``), so that every policy flies every ``N``:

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

For ``N >= 3`` links, entries 3 and 8 are the angle and rate of the chord from the upper link's
lower end to the tip (:func:`towcable_env.chain.make_chain_observed_kinematics`), the lower link's
for ``N = 2`` (which are those). ``observation="full"`` appends, from entry 17, the ``N`` link angles
``theta1 .. thetaN`` (rad), then their ``N`` rates (65/1000 1/s), clipped to the bounds of entries 2 and
7 (never ending an episode).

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

from .chain import chain_observed_state, chain_state_dim, chain_tip_position, chain_tip_velocity, links_of_state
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
#: ``observation`` (the env's argument): the 17 entries, or those plus every link's angle and rate.
OBSERVATION_MODES = ("standard", "full")
#: Bounds of the full observation's link angles and rates (those of entries 2 and 7).
LINK_ANGLE_BOUND, LINK_RATE_BOUND = float(OBSERVATION_HIGH[2]), float(OBSERVATION_HIGH[7])


def observation_size(links: int = 2, mode: str = "standard") -> int:
    """17, or ``17 + 2 links`` for ``mode="full"``."""
    if mode not in OBSERVATION_MODES:
        raise ValueError(f"observation must be one of {OBSERVATION_MODES}, got {mode!r}")
    return OBSERVATION_DIM + (2 * links if mode == "full" else 0)


def observation_bounds(links: int = 2, mode: str = "standard") -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)``, float32, of an observation of ``links`` links in ``mode``."""
    extra = observation_size(links, mode) - OBSERVATION_DIM
    high = np.concatenate([OBSERVATION_HIGH, np.full(extra // 2, LINK_ANGLE_BOUND, dtype=np.float32),
                           np.full(extra // 2, LINK_RATE_BOUND, dtype=np.float32)])
    low = np.concatenate([OBSERVATION_LOW, -high[OBSERVATION_DIM:]])
    return low.astype(np.float32), high.astype(np.float32)


def observation_names(links: int = 2, mode: str = "standard") -> tuple[str, ...]:
    """The entries' names: :data:`OBSERVATION_NAMES`, then ``link1 .. linkN`` and ``link1_rate ..`` (full)."""
    extra = (observation_size(links, mode) - OBSERVATION_DIM) // 2
    return (*OBSERVATION_NAMES, *(f"link{k}" for k in range(1, extra + 1)),
            *(f"link{k}_rate" for k in range(1, extra + 1)))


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


def observation_from_state(state, time, target, params: CableParams | None = None, mode: str = "standard") -> np.ndarray:
    """SI state(s) ``(..., 2 N + 6)`` (``N`` links, 10 for two), time(s) ``(...)`` in s and target(s) ``(..., 2)``
    to observations.

    The environment's observation of that state (``mode`` its ``observation`` argument), features clipped as
    it clips them.
    """
    state = np.asarray(state, dtype=float)
    links = links_of_state(state)
    size = observation_size(links, mode)
    if links == 2:
        observed = state
        tips = np.concatenate([tip_position(state, params), tip_velocity(state, params)], axis=-1)
    else:
        observed = chain_observed_state(state, params)
        tips = np.concatenate([chain_tip_position(state, links, params), chain_tip_velocity(state, links, params)],
                              axis=-1)
    batch = tips.shape[:-1]
    targets = np.broadcast_to(np.asarray(target, dtype=float), (*batch, 2)).reshape(-1, 2)
    times = np.broadcast_to(np.asarray(time, dtype=float), batch).reshape(-1)
    observed, tips = observed.reshape(-1, 10), tips.reshape(-1, 4)
    rows = np.array([observation_entries(s, t, p, g) for s, t, p, g in zip(observed, times, tips, targets)])
    rows[:, FEATURE_START:] = np.clip(rows[:, FEATURE_START:], OBSERVATION_LOW[FEATURE_START:],
                                      OBSERVATION_HIGH[FEATURE_START:])
    if size > OBSERVATION_DIM:
        flat = state.reshape(-1, state.shape[-1])
        links_part = np.concatenate([np.clip(flat[:, 2:links + 2], -LINK_ANGLE_BOUND, LINK_ANGLE_BOUND),
                                     np.clip(flat[:, links + 5:2 * links + 5] * TIME_SCALE, -LINK_RATE_BOUND,
                                             LINK_RATE_BOUND)], axis=1)
        rows = np.concatenate([rows, links_part], axis=1)
    return rows.reshape(*batch, size).astype(np.float32)


def checked_observations(observation) -> np.ndarray:
    """``observation`` (17,) or (n, 17) as an array, or ``ValueError`` naming what is wrong (a policy's input check)."""
    observation = np.asarray(observation)
    if observation.ndim not in (1, 2) or observation.shape[-1] != OBSERVATION_DIM:
        raise ValueError(f"observation must have shape ({OBSERVATION_DIM},) or (n, {OBSERVATION_DIM}), "
                         f"got {observation.shape}")
    if not np.issubdtype(observation.dtype, np.number) or not np.all(np.isfinite(observation)):
        raise ValueError("observation must be finite numbers")
    return observation


def state_from_observation(observation, params: CableParams | None = None, links: int = 2):
    """Inverse of :func:`observation_from_state`: ``(state, time, target)`` in SI units.

    Accepts one observation ``(17,)`` or a batch ``(n, 17)`` of two links (entries 0-12 are used), or a full
    observation (``observation="full"``) of ``links`` links, ``(17 + 2 links,)`` or ``(n, 17 + 2 links)``: then
    the state has ``2 links + 6`` entries, its link angles and rates those of entries 17 on (exact unless they
    were clipped). A standard observation of ``links >= 3`` holds the upper link and the chord to the tip, not
    every link: ``ValueError``. The values are those of the float32 observation (lengths good to about 0.1 mm).
    """
    observation = np.asarray(observation, dtype=float)
    full = OBSERVATION_DIM + 2 * links
    sizes = (OBSERVATION_DIM, full) if links == 2 else (full,)
    if links != 2 and observation.shape[-1:] == (OBSERVATION_DIM,):
        chain_state_dim(links)  # a bad links value says so first
        raise ValueError(f"a standard observation of {links} links holds the upper link and the chord from its lower "
                         f"end to the tip (entries 2-3, 7-8), not every link's angle, so it does not give the "
                         f"{2 * links + 6}-entry state: make the env with observation='full' ({full} entries)")
    if observation.shape[-1:] not in [(size,) for size in sizes] or observation.ndim > 2:
        allowed = " or ".join(f"({size},) or (n, {size})" for size in sizes)
        raise ValueError(f"observation of {links} links must have shape {allowed}, got {observation.shape}")
    time = observation[..., 12] * TIME_SCALE
    if observation.shape[-1] == OBSERVATION_DIM:
        state = observation[..., :10] * STATE_SCALE
        target = tip_position(state, params) + observation[..., 10:12] * LENGTH_SCALE
        return state, time, target
    base = observation[..., :10] * STATE_SCALE
    angles = observation[..., OBSERVATION_DIM:OBSERVATION_DIM + links]
    rates = observation[..., OBSERVATION_DIM + links:] / TIME_SCALE
    state = np.concatenate([base[..., :2], angles, base[..., 4:5], base[..., 5:7], rates, base[..., 9:10]], axis=-1)
    if links == 2:
        target = tip_position(state, params) + observation[..., 10:12] * LENGTH_SCALE
    else:
        target = chain_tip_position(state, links, params) + observation[..., 10:12] * LENGTH_SCALE
    return state, time, target
