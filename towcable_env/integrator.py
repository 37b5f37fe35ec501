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

The N-link cable (:mod:`towcable_env.chain`, the env's ``cable_links`` >= 3) takes
:func:`chain_rk4_step_batch`, steps of at most ``min(0.05 s, 0.6 s / (N - 1))``
(:func:`towcable_env.chain.max_rk4_step`: the lower links' zigzag is faster with more links).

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
from .chain import compiled_chain_link_terms, max_rk4_step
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


def rk4_substeps(control_period: float, links: int = 2) -> int:
    """Equal RK4 steps per control period: at least two, none longer than :data:`MAX_RK4_STEP` (two links) or
    :func:`towcable_env.chain.max_rk4_step` (``links`` links: ``min(0.05 s, 0.6 s / (links - 1))``)."""
    return max(2, math.ceil(control_period / max_rk4_step(links) - 1e-9))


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


# ---------------------------------------------------------------------------
# The N-link cable (towcable_env.chain), three links and more. The blocks are laid out as the two-link ones
# (entry j of row b at j * BLOCK + b), and the equations run link by link, each of
# towcable_env.chain.make_chain_link_terms' terms in a loop over the block's rows that LLVM vectorizes. Rows
# whose period holds a gust edge, or a knot inside a step, take a block of one, each RK4 step split at the
# wind's breakpoints as the two-link rows are. The two-link model keeps the paths above.

(_upper_link_drag, _lower_link_drag, _payload_load, _inward_link, _upper_link_acceleration,
 _outward_link) = compiled_chain_link_terms
#: The N-link block derivative's scratch: per link (a row of ``links_data``, each entry a BLOCK at a fixed
#: offset, so that LLVM sees how the loops' loads and stores lie apart) the sine, the cosine, the drag's x and
#: y (then u = h n), n . b, L / J and the angular acceleration; and the passes' running values (``running``).
_SINE, _COSINE, _FIRST, _SECOND, _NORMAL_B, _LEVER, _ACCELERATION = (k * BLOCK for k in range(7))
_PER_LINK = 7 * BLOCK
(_VX, _VY, _M11, _M12, _M22, _PX, _PY, _AX, _AY, _D1X, _D1Y, _THETA1DD) = (k * BLOCK for k in range(12))
_RUNNING = 12 * BLOCK


@_jit
def _copy_block(out, target, source, offset, count):
    for b in range(count):
        out[target + b] = source[offset + b]


@_jit
def _chain_block_derivative(out, stage, links_data, running, controls, wind, params, links, count):
    """``out = f(stage)`` for rows ``0..count-1`` of a block (:func:`towcable_env.chain.make_chain_equations`'
    passes, each link's term over the block's rows in turn; each loop writes at most two arrays, so that
    LLVM's runtime alias checks stay few enough to vectorize it)."""
    n = links
    L, XD, YD, RATES, LD = (n + 2) * BLOCK, (n + 3) * BLOCK, (n + 4) * BLOCK, (n + 5) * BLOCK, (2 * n + 5) * BLOCK
    G, MU, MP, L2, CABLE, PAYLOAD, EPS = 0, BLOCK, 2 * BLOCK, 3 * BLOCK, 4 * BLOCK, 5 * BLOCK, 6 * BLOCK
    for i in range(n):
        link = links_data[i]
        source = (2 + i) * BLOCK
        for b in range(count):
            link[_SINE + b], link[_COSINE + b] = _sincos(stage[source + b])
    # Pass 1, out from the aircraft.
    upper = links_data[0]
    for b in range(count):
        running[_D1X + b], running[_D1Y + b], running[_VX + b], running[_VY + b] = _upper_link_drag(
            upper[_SINE + b], upper[_COSINE + b], stage[L + b], stage[XD + b], stage[YD + b], stage[LD + b],
            stage[RATES + b], wind[b], wind[BLOCK + b], params[CABLE + b], params[EPS + b])
    for i in range(1, n):
        link = links_data[i]
        rate = RATES + i * BLOCK
        for b in range(count):
            link[_FIRST + b], link[_SECOND + b], running[_VX + b], running[_VY + b] = _lower_link_drag(
                link[_SINE + b], link[_COSINE + b], stage[rate + b], running[_VX + b], running[_VY + b],
                params[L2 + b] / (n - 1), wind[b], wind[BLOCK + b], params[CABLE + b], params[EPS + b])
    # Pass 2, in from the payload.
    for b in range(count):
        running[_M11 + b], running[_M12 + b], running[_M22 + b], running[_PX + b], running[_PY + b] = _payload_load(
            running[_VX + b], running[_VY + b], wind[b], wind[BLOCK + b], params[PAYLOAD + b], params[MP + b],
            params[G + b], params[EPS + b])
    for i in range(n - 1, 0, -1):
        link = links_data[i]
        rate = RATES + i * BLOCK
        for b in range(count):
            length = params[L2 + b] / (n - 1)
            (running[_M11 + b], running[_M12 + b], running[_M22 + b], running[_PX + b], running[_PY + b],
             link[_FIRST + b], link[_SECOND + b], link[_NORMAL_B + b], link[_LEVER + b]) = _inward_link(
                link[_SINE + b], link[_COSINE + b], stage[rate + b], link[_FIRST + b], link[_SECOND + b],
                running[_M11 + b], running[_M12 + b], running[_M22 + b], running[_PX + b], running[_PY + b],
                length, params[MU + b] * length, params[G + b])
    # The upper link, and pass 3, out again.
    for b in range(count):
        running[_THETA1DD + b], running[_AX + b], running[_AY + b] = _upper_link_acceleration(
            upper[_SINE + b], upper[_COSINE + b], stage[L + b], stage[LD + b], stage[RATES + b],
            controls[b] + wind[2 * BLOCK + b], controls[BLOCK + b] + wind[3 * BLOCK + b], controls[2 * BLOCK + b],
            running[_D1X + b], running[_D1Y + b], running[_M11 + b], running[_M12 + b], running[_M22 + b],
            running[_PX + b], running[_PY + b], params[MU + b], params[G + b])
    for i in range(1, n):
        link = links_data[i]
        rate = RATES + i * BLOCK
        for b in range(count):
            link[_ACCELERATION + b], running[_AX + b], running[_AY + b] = _outward_link(
                link[_SINE + b], link[_COSINE + b], stage[rate + b], link[_FIRST + b], link[_SECOND + b],
                link[_NORMAL_B + b], link[_LEVER + b], running[_AX + b], running[_AY + b], params[L2 + b] / (n - 1))
    # The derivative: positions' rates, the aircraft's and the reel's accelerations, the angular ones.
    _copy_block(out, 0, stage, XD, count)
    _copy_block(out, BLOCK, stage, YD, count)
    _copy_block(out, L, stage, LD, count)
    for b in range(count):
        out[XD + b] = controls[b] + wind[2 * BLOCK + b]
    for b in range(count):
        out[YD + b] = controls[BLOCK + b] + wind[3 * BLOCK + b]
    _copy_block(out, LD, controls, 2 * BLOCK, count)
    for i in range(n):
        _copy_block(out, (2 + i) * BLOCK, stage, RATES + i * BLOCK, count)
    _copy_block(out, RATES, running, _THETA1DD, count)
    for i in range(1, n):
        _copy_block(out, RATES + i * BLOCK, links_data[i], _ACCELERATION, count)


@_jit
def _chain_block_update(out, state, slope, scale, dim, count):
    """``out = state + scale * slope`` over the block."""
    for j in range(dim):
        for b in range(count):
            out[j * BLOCK + b] = state[j * BLOCK + b] + scale * slope[j * BLOCK + b]


@_jit
def _chain_block_rk4(state, slopes, stage, links_data, running, controls, params, wind_start, wind_middle, wind_end, h,
                     links, count):
    """One RK4 step of ``h`` s of the block's rows, the wind (and its push) at the step's start, middle and end."""
    dim = 2 * links + 6
    size = dim * BLOCK
    k1, k2, k3, k4 = slopes[:size], slopes[size:2 * size], slopes[2 * size:3 * size], slopes[3 * size:]
    _chain_block_derivative(k1, state, links_data, running, controls, wind_start, params, links, count)
    _chain_block_update(stage, state, k1, 0.5 * h, dim, count)
    _chain_block_derivative(k2, stage, links_data, running, controls, wind_middle, params, links, count)
    _chain_block_update(stage, state, k2, 0.5 * h, dim, count)
    _chain_block_derivative(k3, stage, links_data, running, controls, wind_middle, params, links, count)
    _chain_block_update(stage, state, k3, h, dim, count)
    _chain_block_derivative(k4, stage, links_data, running, controls, wind_end, params, links, count)
    for j in range(dim):
        for b in range(count):
            k = j * BLOCK + b
            state[k] += h / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k])


@_jit
def _load_chain_block(block, states, controls, params, block_controls, block_params, rows, count):
    dim = states.shape[1]
    for b in range(count):
        i = rows[b]
        for j in range(dim):
            block[j * BLOCK + b] = states[i, j]
        for j in range(3):
            block_controls[j * BLOCK + b] = controls[i, j]
        for j in range(7):
            block_params[j * BLOCK + b] = params[i, j]


@_jit
def _integrate_chain_block(states, controls, times, gust_rows, gust_codes, turbulence, spacings, lags, params, period,
                           substeps, rows, count, buffers):
    """Rows ``rows[:count]`` (no gust edge inside their period, no knot inside a step), in SIMD lanes."""
    state, slopes, stage, links_data, running, block_controls, block_params, wind, wind_middle, wind_end = buffers
    dim = states.shape[1]
    links = (dim - 6) // 2
    h = period / substeps
    _load_chain_block(state, states, controls, params, block_controls, block_params, rows, count)
    _block_wind(wind, times, 0.0, 0.5 * h, rows, gust_rows, gust_codes, turbulence, spacings, lags, count)
    for step in range(substeps):
        t = step * h
        middle = t + 0.5 * h
        _block_wind(wind_middle, times, middle, middle, rows, gust_rows, gust_codes, turbulence, spacings, lags, count)
        _block_wind(wind_end, times, t + h, middle, rows, gust_rows, gust_codes, turbulence, spacings, lags, count)
        _chain_block_rk4(state, slopes, stage, links_data, running, block_controls, block_params, wind, wind_middle,
                         wind_end, h, links, count)
        wind[:] = wind_end  # no gust edge inside the period: a substep's end is the next one's start
    for b in range(count):
        for j in range(dim):
            states[rows[b], j] = state[j * BLOCK + b]


@_jit
def _lane_wind(wind, time, active_time, gust_rows, gust_codes, knots, row, spacing, lags):
    wind[0], wind[BLOCK], wind[2 * BLOCK], wind[3 * BLOCK] = total_wind_and_rate(
        time, gust_rows, gust_codes, active_time, knots, row, spacing, lags)


@_jit
def _integrate_chain_row(states, controls, start, period, substeps, gust_rows, gust_codes, turbulence, spacings, lags,
                         params, i, buffers):
    """Row ``i`` as a block of one, each substep split at the wind's breakpoints inside it."""
    state, slopes, stage, links_data, running, block_controls, block_params, wind, wind_middle, wind_end = buffers
    dim = states.shape[1]
    links = (dim - 6) // 2
    rows = np.full(1, i)
    _load_chain_block(state, states, controls, params, block_controls, block_params, rows, 1)
    h = period / substeps
    row_gusts, row_codes, spacing, row_lags = gust_rows[i], gust_codes[i], spacings[i], lags[i]
    for step in range(substeps):
        t = start + step * h
        end = start + (step + 1) * h
        while True:
            split = next_breakpoint_of_wind(t, end, row_gusts, spacing)
            middle = 0.5 * (t + split)
            _lane_wind(wind, t, middle, row_gusts, row_codes, turbulence, i, spacing, row_lags)
            _lane_wind(wind_middle, middle, middle, row_gusts, row_codes, turbulence, i, spacing, row_lags)
            _lane_wind(wind_end, split, middle, row_gusts, row_codes, turbulence, i, spacing, row_lags)
            _chain_block_rk4(state, slopes, stage, links_data, running, block_controls, block_params, wind,
                             wind_middle, wind_end, split - t, links, 1)
            if split >= end:
                break
            t = split
    for j in range(dim):
        states[i, j] = state[j * BLOCK]


@cached_njit(error_model="numpy")
def chain_rk4_step_batch(states, controls, times, gust_rows, gust_codes, turbulence, spacings, lags, params, period,
                         substeps):
    """:func:`rk4_step_batch` for N-link rows: ``states`` (n, 2 links + 6) in
    :func:`towcable_env.chain.chain_state_names`' order, the other arguments as there."""
    dim = states.shape[1]
    links = (dim - 6) // 2
    buffers = (np.empty(dim * BLOCK), np.empty(4 * dim * BLOCK), np.empty(dim * BLOCK), np.empty((links, _PER_LINK)),
               np.empty(_RUNNING), np.empty(3 * BLOCK), np.empty(7 * BLOCK), np.empty(4 * BLOCK), np.empty(4 * BLOCK),
               np.empty(4 * BLOCK))
    rows = np.empty(BLOCK, dtype=np.int64)
    count = 0
    for i in range(states.shape[0]):
        if _needs_splitting(times[i], period, substeps, gust_rows[i], spacings[i]):
            _integrate_chain_row(states, controls, times[i], period, substeps, gust_rows, gust_codes, turbulence,
                                 spacings, lags, params, i, buffers)
            continue
        rows[count] = i
        count += 1
        if count == BLOCK:
            _integrate_chain_block(states, controls, times, gust_rows, gust_codes, turbulence, spacings, lags, params,
                                   period, substeps, rows, count, buffers)
            count = 0
    if count > 0:
        _integrate_chain_block(states, controls, times, gust_rows, gust_codes, turbulence, spacings, lags, params,
                               period, substeps, rows, count, buffers)
