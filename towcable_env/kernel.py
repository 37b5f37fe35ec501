"""One environment step for a batch of episodes, compiled with Numba.

Integrates the held action (:mod:`towcable_env.integrator`), then observes,
rewards (:func:`towcable_env.reward.step_reward`) and checks how the episode
ends. The single environment calls it with a batch of one, the vector
environment with all its sub-environments, so both step identically.

The touchdown is located inside the step: the tip moves about 6.5 m per 0.1 s
step at flight speed, so the miss distance is measured where the cubic Hermite
interpolant of the tip's path (positions and velocities at both ends of the
step) crosses the ground; the touchdown speed is that interpolant's rate there.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from .chain import chain_observed_kinematics_math
from .integrator import chain_rk4_step_batch, rk4_step_batch, total_wind_and_rate
from .jit import cached_njit, with_callees
from .model import ACCELERATION_SCALE, CONTROL_BOUNDS, TIME_SCALE, tip_kinematics_math
from .observation import (FEATURE_START, LINK_ANGLE_BOUND, LINK_RATE_BOUND, OBSERVATION_DIM, OBSERVATION_HIGH,
                          OBSERVATION_LOW, impact_prediction, observation_entries)
from .reward import shaping_potential, step_reward, terminal_reward

#: Why an episode ended (``info["termination_reason"]``); index = code.
TERMINATION_REASONS = ("", "touchdown", "aircraft_too_low", "cable_too_short", "cable_too_long", "non_finite_state",
                       "out_of_bounds", "time_limit")
RUNNING, TOUCHDOWN, AIRCRAFT_TOO_LOW, CABLE_TOO_SHORT, CABLE_TOO_LONG, NON_FINITE, OUT_OF_BOUNDS, TIME_LIMIT = range(8)

#: Limits of the episode, in the order of the ``limits`` vector the kernel takes.
LIMIT_NAMES = ("ground_height", "min_altitude", "max_climb_acceleration", "min_cable_length", "max_cable_length",
               "capture_radius", "time_limit", "max_touchdown_speed")


_tip_kinematics = numba.njit(tip_kinematics_math)
_chain_observed_kinematics = numba.njit(chain_observed_kinematics_math)
_observation_entries = numba.njit(with_callees(observation_entries, impact_prediction=numba.njit(impact_prediction)))
_shaping_potential = numba.njit(shaping_potential)
_step_reward = numba.njit(with_callees(step_reward, terminal_reward=numba.njit(terminal_reward)))


@numba.njit
def _touchdown_fraction(y0, vy0, y1, vy1, ground, period):
    """Fraction of the step at which the Hermite interpolant of the tip height meets the ground."""
    fraction = (y0 - ground) / (y0 - y1) if y0 != y1 else 1.0
    fraction = min(max(fraction, 0.0), 1.0)
    for _ in range(8):  # Newton on the cubic, from the linear guess
        s = fraction
        h00 = 2 * s**3 - 3 * s**2 + 1
        h10 = s**3 - 2 * s**2 + s
        h01 = -2 * s**3 + 3 * s**2
        h11 = s**3 - s**2
        value = h00 * y0 + h10 * period * vy0 + h01 * y1 + h11 * period * vy1 - ground
        slope = (6 * s**2 - 6 * s) * (y0 - y1) + (3 * s**2 - 4 * s + 1) * period * vy0 + (3 * s**2 - 2 * s) * period * vy1
        if slope == 0.0:
            break
        fraction = min(max(s - value / slope, 0.0), 1.0)
    return fraction


@numba.njit
def _hermite(s, p0, v0, p1, v1, period):
    return ((2 * s**3 - 3 * s**2 + 1) * p0 + (s**3 - 2 * s**2 + s) * period * v0
            + (-2 * s**3 + 3 * s**2) * p1 + (s**3 - s**2) * period * v1)


@numba.njit
def _hermite_rate(s, p0, v0, p1, v1, period):
    """Time derivative of :func:`_hermite`."""
    return ((6 * s**2 - 6 * s) * p0 / period + (3 * s**2 - 4 * s + 1) * v0
            + (-6 * s**2 + 6 * s) * p1 / period + (3 * s**2 - 2 * s) * v1)


@numba.njit
def _observe(state, lower_link_length, time, target, tip):
    """The tip's position and velocity into ``tip`` (4) and the 17 observation entries of ``state`` (two
    links: as it is; ``N >= 3``: the upper link and the chord to the tip in the two-link layout)."""
    links = (state.shape[0] - 6) // 2
    if links == 2:
        x, y, vx, vy = _tip_kinematics(state, lower_link_length)
        tip[0], tip[1], tip[2], tip[3] = x, y, vx, vy
        return _observation_entries(state, time, (x, y, vx, vy), target)
    x, y, vx, vy, chord, chord_rate = _chain_observed_kinematics(state, links, lower_link_length)
    tip[0], tip[1], tip[2], tip[3] = x, y, vx, vy
    n = links
    observed = (state[0], state[1], state[2], chord, state[n + 2], state[n + 3], state[n + 4], state[n + 5],
                chord_rate, state[2 * n + 5])
    return _observation_entries(observed, time, (x, y, vx, vy), target)


@numba.njit
def _write_links(row, state):
    """The full observation's link angles and rates (entries 17 on), clipped; nothing for a standard row."""
    if row.shape[0] == OBSERVATION_DIM:
        return
    links = (state.shape[0] - 6) // 2
    for k in range(links):
        row[OBSERVATION_DIM + k] = min(max(state[2 + k], -LINK_ANGLE_BOUND), LINK_ANGLE_BOUND)
        rate = state[links + 5 + k] * TIME_SCALE
        row[OBSERVATION_DIM + links + k] = min(max(rate, -LINK_RATE_BOUND), LINK_RATE_BOUND)


@cached_njit()
def start_rows(rows, states, targets, gust_rows, gust_codes, turbulence, spacings, lags, params, tips, distances, winds,
               observations):
    """Tip, distance, wind and observation at time 0 of the episodes ``rows`` (just loaded)."""
    for i in rows:
        entries = _observe(states[i], params[i, 3], 0.0, targets[i], tips[i])
        x, y = tips[i, 0], tips[i, 1]
        distances[i] = math.sqrt((targets[i, 0] - x) ** 2 + (targets[i, 1] - y) ** 2)
        wx, wy, _, _ = total_wind_and_rate(0.0, gust_rows[i], gust_codes[i], 0.0, turbulence, i, spacings[i], lags[i])
        winds[i, 0], winds[i, 1] = wx, wy
        _write_observation(observations[i], entries)
        _write_links(observations[i], states[i])


@numba.njit
def _write_observation(row, entries):
    """Write ``entries`` into ``row``, clipped to the bounds; True if a state entry (0-12) was outside them."""
    outside = False
    for j in range(OBSERVATION_DIM):
        value = entries[j]
        if value < OBSERVATION_LOW[j] or value > OBSERVATION_HIGH[j]:
            outside = outside or j < FEATURE_START
            value = min(max(value, OBSERVATION_LOW[j]), OBSERVATION_HIGH[j])
        row[j] = value
    return outside


@cached_njit()
def step_batch(states, tips, actions, times, targets, gust_rows, gust_codes, turbulence, spacings, lags, params, period,
               substeps, limits, weights, observations, rewards, reasons, successes, miss_distances, touchdown_speeds,
               touchdown_times, cost_increments, distances, winds):
    """Advance each episode by one control period; write the outputs in place.

    ``states`` (n, 2 N + 6: 10 for the two-link model, the N-link cable of
    :mod:`towcable_env.chain` for more) and ``tips`` (n, 4, tip position and velocity, as
    :func:`start_rows` gives them) are updated; ``actions`` are the agent's
    actions in [-1, 1] (clipped here); ``times`` the start times of the step.
    Outputs: ``observations`` (n, 17, or 17 + 2 N for the full observation) float32, ``rewards``,
    ``reasons`` (code into :data:`TERMINATION_REASONS`, 0 while running),
    ``successes`` (touchdown within the capture radius, the aircraft able to pull out
    at that instant, the tip's ground speed at most ``max_touchdown_speed``),
    ``miss_distances`` (m, at touchdown or at any other end), ``touchdown_speeds``
    (m/s, the tip's ground speed at the crossing; 0 without a touchdown), ``touchdown_times``
    (s, the crossing's instant, where the Hermite interpolant meets the ground; 0 without),
    ``cost_increments`` (the step's share of the paper's cost J), ``distances``
    (tip to target, m) and ``winds`` (n, 2) at the end of the step.
    """
    ground, min_altitude, max_climb, min_length, max_length, capture_radius, time_limit, max_speed = (
        limits[0], limits[1], limits[2], limits[3], limits[4], limits[5], limits[6], limits[7])
    n, dim = states.shape
    links = (dim - 6) // 2
    length_index, climb_index = links + 2, links + 4  # l and yd: 4 and 6 for two links
    controls = np.empty((n, 3))
    for i in range(n):
        for j in range(3):
            controls[i, j] = min(max(actions[i, j], -1.0), 1.0) * CONTROL_BOUNDS[j]
    before = states.copy()
    if links == 2:
        rk4_step_batch(states, controls, times, gust_rows, gust_codes, turbulence, spacings, lags, params, period,
                       substeps)
    else:
        chain_rk4_step_batch(states, controls, times, gust_rows, gust_codes, turbulence, spacings, lags, params, period,
                             substeps)
    for i in range(n):
        state = states[i]
        l2 = params[i, 3]
        target = targets[i]
        x0, y0, vx0, vy0 = tips[i, 0], tips[i, 1], tips[i, 2], tips[i, 3]
        potential_before = _shaping_potential(target[0] - x0, target[1] - y0, weights)
        effort = 0.0
        for j in range(3):
            effort += (controls[i, j] / ACCELERATION_SCALE) ** 2
        cost_increments[i] = period / TIME_SCALE * (1.0 + 0.5 * effort)

        finite = True
        for j in range(dim):
            if not math.isfinite(state[j]):
                finite = False
        if not finite:  # report, and keep the last finite state for the observation
            state[:] = before[i]
        step_end = times[i] + period
        entries = _observe(state, l2, step_end, target, tips[i])
        x1, y1, vx1, vy1 = tips[i, 0], tips[i, 1], tips[i, 2], tips[i, 3]
        distance_after = math.sqrt((target[0] - x1) ** 2 + (target[1] - y1) ** 2)
        reason = RUNNING
        miss = distance_after
        speed = 0.0
        end_time = step_end  # of the episode, if it ends here: the touchdown's instant replaces it
        # The aircraft's height and climb rate where the step ends, or where the tip crosses the ground.
        aircraft_y, aircraft_yd = state[1], state[climb_index]
        if not finite:
            reason = NON_FINITE
        elif y1 <= ground:
            reason = TOUCHDOWN
            s = _touchdown_fraction(y0, vy0, y1, vy1, ground, period)
            miss_x = target[0] - _hermite(s, x0, vx0, x1, vx1, period)
            miss_y = target[1] - _hermite(s, y0, vy0, y1, vy1, period)
            miss = math.sqrt(miss_x * miss_x + miss_y * miss_y)
            speed_x = _hermite_rate(s, x0, vx0, x1, vx1, period)
            speed_y = _hermite_rate(s, y0, vy0, y1, vy1, period)
            speed = math.sqrt(speed_x * speed_x + speed_y * speed_y)
            # Whether the aircraft can pull out is judged at the crossing too: its height
            # and climb rate there from the cubic through both ends of the step.
            aircraft_y = _hermite(s, before[i, 1], before[i, climb_index], state[1], state[climb_index], period)
            aircraft_yd = _hermite_rate(s, before[i, 1], before[i, climb_index], state[1], state[climb_index], period)
            end_time = times[i] + s * period
        elif state[1] - ground < min_altitude:
            reason = AIRCRAFT_TOO_LOW
        elif state[length_index] < min_length:
            reason = CABLE_TOO_SHORT
        elif state[length_index] > max_length:
            reason = CABLE_TOO_LONG

        if _write_observation(observations[i], entries) and reason == RUNNING:
            reason = OUT_OF_BOUNDS
        _write_links(observations[i], state)
        if reason == RUNNING and step_end + 0.5 * period > time_limit:  # the last step of the time limit
            reason = TIME_LIMIT

        descent = min(aircraft_yd, 0.0)
        can_pull_out = aircraft_y - ground - descent * descent / (2.0 * max_climb) >= min_altitude
        success = reason == TOUCHDOWN and miss <= capture_radius and can_pull_out and speed <= max_speed
        successes[i] = success
        miss_distances[i] = miss
        touchdown_speeds[i] = speed
        touchdown_times[i] = end_time if reason == TOUCHDOWN else 0.0
        distances[i] = distance_after
        wx, wy, _, _ = total_wind_and_rate(step_end, gust_rows[i], gust_codes[i], step_end, turbulence, i, spacings[i],
                                           lags[i])
        winds[i, 0], winds[i, 1] = wx, wy
        reasons[i] = reason
        potential_after = _shaping_potential(target[0] - x1, target[1] - y1, weights)
        remaining = max(time_limit - end_time, 0.0) / TIME_SCALE
        rewards[i] = _step_reward(cost_increments[i], potential_before, potential_after, reason != RUNNING,
                                  reason == TOUCHDOWN, success, miss, speed, remaining, weights)

