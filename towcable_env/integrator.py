"""Fixed-step integration of the cable model, compiled with Numba from model.py's equations.

Each action is held for one control period and integrated with the classical
fourth-order Runge-Kutta scheme in ``substeps`` equal steps, the wind evaluated
at every stage. A step that contains a breakpoint of the wind is split there: a
gust's onset or end (the aircraft's acceleration, or its rate, jumps there) or a
knot of the turbulence (its cubic pieces meet there with a jump in the second
derivative); RK4 straddling such a point loses its order. With the default
0.25 s knots and control periods that divide them (0.05, 0.1, 0.25, 1 s), the
knots fall on step ends and split nothing.

Why RK4 at 0.05 s: the fastest motion in the reachable states is the upper link's
swing when it is reeled in to its 10 m minimum (5 to 10 rad/s, the linearization
at 30 to 120 m/s shows: the payload's weight tensions a link that carries only a
few kg of cable), so ``h |lambda|`` stays below 0.5, far inside RK4's stability
interval (2.8); tests/test_integrator.py bounds the error against ``solve_ivp``.

Speed: the rows whose period holds no gust edge (nearly all) are integrated in
blocks laid out component-major, in loops LLVM turns into SIMD code (the sines
and cosines too: :mod:`towcable_env.sincos`); the others take a row-by-row path
that splits the step. Both evaluate the same compiled equations with the same
IEEE operations, so a row's result does not depend on the batch it is in (the
single environment is a batch of one).
"""
from __future__ import annotations

import math

import numba
import numpy as np

from .gusts import gust_response, lagged_push, next_breakpoint, shape_coefficients, wind_and_rate
from .jit import cached_njit, with_callees
from .model import make_equations
from .sincos import sincos
from .turbulence import turbulence_and_rate

_jit = numba.njit(error_model="numpy")  # IEEE division (inf/nan) instead of raising, which keeps loops vectorizable
# Inlined at the Numba level, so that LLVM sees the whole loop body and vectorizes it.
_equations_given_trig = numba.njit(error_model="numpy", inline="always")(make_equations(math.sin, math.cos, math.sqrt)[1])
_sincos = numba.njit(error_model="numpy", inline="always")(sincos)
_shape_coefficients = _jit(shape_coefficients)
# gusts.py's own functions, their callees bound to the compiled ones.
_gust_response = _jit(with_callees(gust_response, shape_coefficients=_shape_coefficients, lagged_push=_jit(lagged_push)))
compiled_wind_and_rate = _jit(with_callees(wind_and_rate, gust_response=_gust_response))
compiled_turbulence_and_rate = numba.njit(error_model="numpy", inline="always")(turbulence_and_rate)
_next_gust_edge = _jit(next_breakpoint)


@_jit
def total_wind_and_rate(time, gust_rows, gust_codes, active_time, knots, row, spacing, lags):
    """The gusts' wind plus realization ``row`` of the turbulence ``knots`` (``spacing`` 0: none), and the
    acceleration both give the aircraft through its ``lags`` ``(tau_x, tau_y)``: ``(wx, wy, ax, ay)``."""
    wx, wy, rate_x, rate_y = compiled_wind_and_rate(time, gust_rows, gust_codes, active_time, lags[0], lags[1])
    if spacing > 0.0:
        u, w, rate_u, rate_w = compiled_turbulence_and_rate(time, knots, row, spacing, lags[0], lags[1])
        wx, wy, rate_x, rate_y = wx + u, wy + w, rate_x + rate_u, rate_y + rate_w
    return wx, wy, rate_x, rate_y


@_jit
def _next_knot(start, end, spacing):
    """The first turbulence knot (every ``spacing`` s; none if 0) strictly inside ``(start, end)``, else ``end``."""
    if spacing <= 0.0:
        return end
    margin = 1e-9 * max(1.0, abs(end))
    knot = (math.floor(start / spacing + 1e-9) + 1.0) * spacing
    return knot if start + margin < knot < end - margin else end


@_jit
def next_breakpoint_of_wind(start, end, gust_rows, spacing):
    """The first gust edge or turbulence knot strictly inside ``(start, end)``, else ``end``."""
    return min(_next_gust_edge(start, end, gust_rows), _next_knot(start, end, spacing))


@_jit
def _needs_splitting(start, period, substeps, gust_rows, spacing):
    """Whether a period must take the row path: a gust edge inside it (the aircraft's acceleration may jump
    there, so a substep's end is not the next one's start), or a knot inside one of its RK4 steps (a knot on
    a step's end splits nothing: the wind and the aircraft's acceleration are continuous there)."""
    if _next_gust_edge(start, start + period, gust_rows) < start + period:
        return True
    h = period / substeps
    for step in range(substeps):
        if _next_knot(start + step * h, start + (step + 1) * h, spacing) < start + (step + 1) * h:
            return True
    return False


BLOCK = 64  # rows per SIMD block


@_jit
def _derivative_into(out, state, control, time, active_time, gust_rows, gust_codes, knots, row, spacing, lags, params):
    wx, wy, rate_x, rate_y = total_wind_and_rate(time, gust_rows, gust_codes, active_time, knots, row, spacing, lags)
    sin1, cos1 = _sincos(state[2])
    sin2, cos2 = _sincos(state[3])
    derivative = _equations_given_trig(state, sin1, cos1, sin2, cos2, control, (wx, wy), (rate_x, rate_y), params)
    for j in range(10):
        out[j] = derivative[j]


@_jit
def _rk4_row(state, control, t, h, gust_rows, gust_codes, knots, row, spacing, lags, params, k1, k2, k3, k4, stage):
    middle = t + 0.5 * h
    _derivative_into(k1, state, control, t, middle, gust_rows, gust_codes, knots, row, spacing, lags, params)
    for j in range(10):
        stage[j] = state[j] + 0.5 * h * k1[j]
    _derivative_into(k2, stage, control, middle, middle, gust_rows, gust_codes, knots, row, spacing, lags, params)
    for j in range(10):
        stage[j] = state[j] + 0.5 * h * k2[j]
    _derivative_into(k3, stage, control, middle, middle, gust_rows, gust_codes, knots, row, spacing, lags, params)
    for j in range(10):
        stage[j] = state[j] + h * k3[j]
    _derivative_into(k4, stage, control, t + h, middle, gust_rows, gust_codes, knots, row, spacing, lags, params)
    for j in range(10):
        state[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


#: The longest RK4 step (s): stable and accurate to 1e-3 m over 30 s at the cable's shortest
#: and longest (tests/test_integrator.py); longer control periods take more steps.
MAX_RK4_STEP = 0.05
#: The shortest nonzero lag of the aircraft to the wind (s): a gust's onset starts a transient that
#: lasts about the lag, and two RK4 steps resolve it (within 5e-4 m of solve_ivp over 30 s at 0.1 s;
#: 1e-3 m at 0.05 s, 9e-3 m at 0.02 s); 0 is the instant push, exact at the split onsets.
MIN_AIRCRAFT_LAG = 2 * MAX_RK4_STEP


def rk4_substeps(control_period: float) -> int:
    """Equal RK4 steps per control period: at least two, none longer than :data:`MAX_RK4_STEP`."""
    return max(2, math.ceil(control_period / MAX_RK4_STEP - 1e-9))


@_jit
def _integrate_row(state, control, start, period, substeps, gust_rows, gust_codes, knots, row, spacing, lags, params):
    """One row, each substep split at the gust edges inside it."""
    h = period / substeps
    k1, k2, k3, k4, stage = np.empty(10), np.empty(10), np.empty(10), np.empty(10), np.empty(10)
    for step in range(substeps):
        t = start + step * h
        end = start + (step + 1) * h
        while True:
            split = next_breakpoint_of_wind(t, end, gust_rows, spacing)
            _rk4_row(state, control, t, split - t, gust_rows, gust_codes, knots, row, spacing, lags, params, k1, k2, k3, k4, stage)
            if split >= end:
                break
            t = split


# The block arrays are flat, component-major (entry ``j`` of row ``b`` at ``j * BLOCK + b``):
# with the stride a compile-time constant, LLVM vectorizes the loops over ``b``.

@_jit
def _block_derivative(out, stage, trig, controls, wind, params, count):
    for b in range(count):
        trig[b], trig[BLOCK + b] = _sincos(stage[2 * BLOCK + b])
        trig[2 * BLOCK + b], trig[3 * BLOCK + b] = _sincos(stage[3 * BLOCK + b])
    for b in range(count):
        derivative = _equations_given_trig(
            (stage[b], stage[BLOCK + b], stage[2 * BLOCK + b], stage[3 * BLOCK + b], stage[4 * BLOCK + b],
             stage[5 * BLOCK + b], stage[6 * BLOCK + b], stage[7 * BLOCK + b], stage[8 * BLOCK + b],
             stage[9 * BLOCK + b]),
            trig[b], trig[BLOCK + b], trig[2 * BLOCK + b], trig[3 * BLOCK + b],
            (controls[b], controls[BLOCK + b], controls[2 * BLOCK + b]),
            (wind[b], wind[BLOCK + b]), (wind[2 * BLOCK + b], wind[3 * BLOCK + b]),
            (params[b], params[BLOCK + b], params[2 * BLOCK + b], params[3 * BLOCK + b],
             params[4 * BLOCK + b], params[5 * BLOCK + b], params[6 * BLOCK + b]),
        )
        # Written out: a loop over the tuple would put it in memory and stop the vectorizer.
        out[b], out[BLOCK + b], out[2 * BLOCK + b], out[3 * BLOCK + b], out[4 * BLOCK + b] = derivative[:5]
        out[5 * BLOCK + b], out[6 * BLOCK + b], out[7 * BLOCK + b], out[8 * BLOCK + b], out[9 * BLOCK + b] = (
            derivative[5:])


@_jit
def _block_wind(wind, times, offset, active_offset, rows, gust_rows, gust_codes, turbulence, spacings, lags, count):
    for b in range(count):
        i = rows[b]
        wx, wy, rate_x, rate_y = compiled_wind_and_rate(times[i] + offset, gust_rows[i], gust_codes[i],
                                                        times[i] + active_offset, lags[i, 0], lags[i, 1])
        wind[b], wind[BLOCK + b], wind[2 * BLOCK + b], wind[3 * BLOCK + b] = wx, wy, rate_x, rate_y
    # The turbulence in a loop of its own: calm rows then cost one comparison (a call in the loop
    # above, with its array views, made the calm kernel three times slower).
    for b in range(count):
        i = rows[b]
        if spacings[i] > 0.0:
            u, w, rate_u, rate_w = compiled_turbulence_and_rate(times[i] + offset, turbulence, i, spacings[i],
                                                                lags[i, 0], lags[i, 1])
            wind[b] += u
            wind[BLOCK + b] += w
            wind[2 * BLOCK + b] += rate_u
            wind[3 * BLOCK + b] += rate_w


@_jit
def _block_update(out, state, slope, scale, count):
    """``out = state + scale * slope`` over the block."""
    for j in range(10):
        for b in range(count):
            out[j * BLOCK + b] = state[j * BLOCK + b] + scale * slope[j * BLOCK + b]


@_jit
def _integrate_block(states, controls, times, gust_rows, gust_codes, turbulence, spacings, lags, params, period, substeps,
                     rows, count):
    """Rows ``rows[:count]`` (no gust edge inside their period, no knot inside a step), component-major in
    SIMD lanes."""
    h = period / substeps
    state = np.empty(10 * BLOCK)
    stage = np.empty(10 * BLOCK)
    k1, k2, k3, k4 = np.empty(10 * BLOCK), np.empty(10 * BLOCK), np.empty(10 * BLOCK), np.empty(10 * BLOCK)
    trig = np.empty(4 * BLOCK)
    wind = np.empty(4 * BLOCK)  # at a substep's start, then at its end (= the next one's start)
    wind_middle = np.empty(4 * BLOCK)
    block_controls = np.empty(3 * BLOCK)
    block_params = np.empty(7 * BLOCK)
    for b in range(count):
        i = rows[b]
        for j in range(10):
            state[j * BLOCK + b] = states[i, j]
        for j in range(3):
            block_controls[j * BLOCK + b] = controls[i, j]
        for j in range(7):
            block_params[j * BLOCK + b] = params[i, j]
    # No gust edge inside the period, so the wind at a substep's end is the next one's start (the
    # gusts blowing are the same at both): evaluated once.
    _block_wind(wind, times, 0.0, 0.5 * h, rows, gust_rows, gust_codes, turbulence, spacings, lags, count)
    for step in range(substeps):
        t = step * h
        middle = t + 0.5 * h
        _block_derivative(k1, state, trig, block_controls, wind, block_params, count)
        _block_update(stage, state, k1, 0.5 * h, count)
        _block_wind(wind_middle, times, middle, middle, rows, gust_rows, gust_codes, turbulence, spacings, lags, count)
        _block_derivative(k2, stage, trig, block_controls, wind_middle, block_params, count)
        _block_update(stage, state, k2, 0.5 * h, count)
        _block_derivative(k3, stage, trig, block_controls, wind_middle, block_params, count)
        _block_update(stage, state, k3, h, count)
        _block_wind(wind, times, t + h, middle, rows, gust_rows, gust_codes, turbulence, spacings, lags, count)
        _block_derivative(k4, stage, trig, block_controls, wind, block_params, count)
        for j in range(10):
            for b in range(count):
                k = j * BLOCK + b
                state[k] += h / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k])
    for b in range(count):
        for j in range(10):
            states[rows[b], j] = state[j * BLOCK + b]


@cached_njit(error_model="numpy")
def rk4_step_batch(states, controls, times, gust_rows, gust_codes, turbulence, spacings, lags, params, period,
                   substeps):
    """Advance every row of ``states`` (n, 10) in place by ``period`` seconds.

    ``controls`` (n, 3) are held (SI); ``times`` (n,) the rows' times at the
    start; ``gust_rows`` (n, G, 6) and ``gust_codes`` (n, G) their gusts
    (:func:`towcable_env.gusts.wind_and_rate`); ``turbulence`` (n, M, 4) and
    ``spacings`` (n,) their turbulence knots (wind and the aircraft's lagged wind) and
    spacing (s; 0: none, :func:`towcable_env.turbulence.turbulence_and_rate`); ``lags``
    (n, 2) the aircraft's lags to the wind (s, per axis); ``params`` (n, 7) their
    parameter vectors (``CableParams.as_vector``).
    """
    rows = np.empty(BLOCK, dtype=np.int64)
    count = 0
    for i in range(states.shape[0]):
        if _needs_splitting(times[i], period, substeps, gust_rows[i], spacings[i]):
            _integrate_row(states[i], controls[i], times[i], period, substeps, gust_rows[i], gust_codes[i],
                           turbulence, i, spacings[i], lags[i], params[i])
            continue
        rows[count] = i
        count += 1
        if count == BLOCK:
            _integrate_block(states, controls, times, gust_rows, gust_codes, turbulence, spacings, lags, params, period,
                             substeps, rows, count)
            count = 0
    if count > 0:
        _integrate_block(states, controls, times, gust_rows, gust_codes, turbulence, spacings, lags, params, period,
                         substeps, rows, count)
