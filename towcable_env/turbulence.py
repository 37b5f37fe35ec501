"""Continuous turbulence: the Dryden model of MIL-F-8785C / MIL-HDBK-1797, for the in-plane problem.

Two components act on the whole system as one wind field, like the gusts, to which they
add: ``u`` along ``x`` (longitudinal) and ``w`` along ``y`` (vertical). Their one-sided
spectra in temporal frequency ``omega`` (rad/s), for a frozen field flown through at
airspeed ``V`` (time = distance / airspeed):

    Phi_u(omega) = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u omega / V)^2)
    Phi_w(omega) = sigma_w^2 (L_w / (pi V)) (1 + 3 (L_w omega / V)^2) / (1 + (L_w omega / V)^2)^2

each integrating to ``sigma^2`` over ``omega >= 0``. Scale lengths and intensities
(:func:`dryden_parameters`, ``h`` the altitude above the ground in ft):

* below 1000 ft: ``L_w = h``, ``L_u = h / (0.177 + 0.000823 h)^1.2``, ``sigma_w = 0.1 W20``,
  ``sigma_u = sigma_w / (0.177 + 0.000823 h)^0.4``, ``W20`` the wind at 20 ft (15, 30 and
  45 knots for light, moderate and severe);
* above 2000 ft: ``L_u = L_w = 1750 ft``, ``sigma_u = sigma_w`` from the probability-of-
  exceedance table (MIL-F-8785C figure 7: 1e-2, 1e-3 and 1e-5 for light, moderate and
  severe), linear in altitude between its rows;
* in between, linear in altitude between the two, as MIL-HDBK-1797 does.

Choices, documented because they simplify:

* The field is **stationary over an episode**: its scales and intensities are those at
  the aircraft's altitude and airspeed at the episode's start (1500 m, 65 m/s by default;
  flights descend to 600-900 m, where the high-altitude values hold too).
* **Realization.** Each component is the stationary Gauss-Markov process of its Dryden
  shaping filter, sampled exactly (the filter's discretization, its state drawn from the
  stationary law) at knots every :data:`KNOT_SPACING` s from the environment's
  ``np_random``, and between the knots the C1 cubic Hermite interpolant with
  Catmull-Rom slopes. Its spectrum is Dryden's within 10 % from 0.005 to 0.6 Hz, sampled
  between the knots (tested), and falls off above the knots' Nyquist frequency (2 Hz),
  where the cable does not respond. A spacing of ``KNOT_SPACING / 2^r`` refines the same
  field (each new knot drawn given its neighbours), for convergence checks.
* **The aircraft** follows the wind through its first-order lags (docs/model.md): its
  lagged wind at the knots (:func:`lagged_knots`) and between them is the lag's exact
  response to each cubic piece. The Dryden processes have no derivative, so the paper's
  instant push (the wind's rate) would be set by the knots; the lag's response is not
  (tested: 1 % when the spacing halves).

:func:`turbulence_and_rate` is the one source of the wind and of the aircraft's wind
acceleration between the knots; the integrator compiles it with Numba, as it does the gusts.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, Mapping

import numba
import numpy as np
import scipy.linalg

from .jit import cached_njit
from .validation import real_number, real_pair

__all__ = ["TURBULENCE_LEVELS", "KNOT_SPACING", "DrydenParameters", "dryden_parameters", "dryden_psd",
           "TurbulenceRealization", "sample_turbulence", "turbulence_and_rate", "turbulence_spec",
           "turbulence_knot_count", "turbulence_knot_spacing", "lagged_knots"]

FOOT = 0.3048  # m
KNOT = 1852.0 / 3600.0  # m/s
TURBULENCE_LEVELS = ("light", "moderate", "severe")
#: Wind at 20 ft (knots) of each level, for the low-altitude intensities.
W20_KNOTS = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
#: MIL-F-8785C figure 7: sigma (ft/s) at these altitudes (ft), for the exceedance probability of each level.
POE_ALTITUDES_FT = (500.0, 1750.0, 3750.0, 7500.0, 15000.0, 25000.0, 35000.0, 45000.0, 55000.0, 65000.0,
                    75000.0, 80000.0)
POE_SIGMAS_FT_S = {
    "light": (6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0),  # 1e-2
    "moderate": (8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0, 0.0),  # 1e-3
    "severe": (15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1),  # 1e-5
}
HIGH_ALTITUDE_SCALE_FT = 1750.0
LOW_ALTITUDE_FT, HIGH_ALTITUDE_FT = 1000.0, 2000.0
MIN_ALTITUDE_FT = 10.0  # the low-altitude formulas' floor
#: Seconds between the knots of a realization (a multiple of the RK4 step, so that knots fall on step ends).
KNOT_SPACING = 0.25


@dataclasses.dataclass(frozen=True)
class DrydenParameters:
    """Intensities (m/s) and scale lengths (m) of the two components, and the airspeed (m/s) that turns
    distance into time."""

    sigma_u: float
    sigma_w: float
    length_u: float
    length_w: float
    airspeed: float = 65.0

    def __post_init__(self) -> None:
        for name in ("sigma_u", "sigma_w"):
            object.__setattr__(self, name, real_number(getattr(self, name), f"turbulence {name} (m/s)", minimum=0.0))
        for name in ("length_u", "length_w", "airspeed"):
            unit = "m/s" if name == "airspeed" else "m"
            object.__setattr__(self, name, real_number(getattr(self, name), f"turbulence {name} ({unit})", above=0.0))

    @property
    def time_constants(self) -> tuple[float, float]:
        """``L / V`` of each component (s)."""
        return self.length_u / self.airspeed, self.length_w / self.airspeed


def _low_altitude(altitude_ft: float, level: str) -> tuple[float, float, float, float]:
    h = max(altitude_ft, MIN_ALTITUDE_FT)
    factor = 0.177 + 0.000823 * h
    sigma_w = 0.1 * W20_KNOTS[level] * KNOT
    return sigma_w / factor**0.4, sigma_w, h / factor**1.2 * FOOT, h * FOOT


def _high_altitude(altitude_ft: float, level: str) -> tuple[float, float, float, float]:
    sigma = float(np.interp(altitude_ft, POE_ALTITUDES_FT, POE_SIGMAS_FT_S[level])) * FOOT
    length = HIGH_ALTITUDE_SCALE_FT * FOOT
    return sigma, sigma, length, length


def dryden_parameters(altitude: float, level: str, airspeed: float = 65.0) -> DrydenParameters:
    """MIL-HDBK-1797's Dryden intensities and scales at ``altitude`` (m above the ground) for ``level``."""
    if level not in TURBULENCE_LEVELS:
        raise ValueError(f"turbulence level must be one of {TURBULENCE_LEVELS}, got {level!r}")
    altitude = real_number(altitude, "altitude above the ground (m)", minimum=0.0)
    airspeed = real_number(airspeed, "turbulence airspeed (m/s)", above=0.0)
    return _dryden_parameters(altitude, level, airspeed)  # every reset asks: kept per start


@functools.lru_cache(maxsize=1024)
def _dryden_parameters(altitude: float, level: str, airspeed: float) -> DrydenParameters:
    altitude_ft = altitude / FOOT
    if altitude_ft <= LOW_ALTITUDE_FT:
        values = _low_altitude(altitude_ft, level)
    elif altitude_ft >= HIGH_ALTITUDE_FT:
        values = _high_altitude(altitude_ft, level)
    else:
        weight = (altitude_ft - LOW_ALTITUDE_FT) / (HIGH_ALTITUDE_FT - LOW_ALTITUDE_FT)
        low, high = _low_altitude(LOW_ALTITUDE_FT, level), _high_altitude(HIGH_ALTITUDE_FT, level)
        values = tuple((1.0 - weight) * a + weight * b for a, b in zip(low, high))
    return DrydenParameters(*values, airspeed=airspeed)


def dryden_psd(omega, parameters: DrydenParameters) -> tuple[np.ndarray, np.ndarray]:
    """The one-sided spectra ``(Phi_u, Phi_w)`` ((m/s)^2 per rad/s) at temporal frequencies ``omega`` (rad/s)."""
    omega = np.asarray(omega, dtype=float)
    p, v = parameters, parameters.airspeed
    x_u, x_w = p.length_u * omega / v, p.length_w * omega / v
    phi_u = p.sigma_u**2 * (2.0 * p.length_u / (math.pi * v)) / (1.0 + x_u**2)
    phi_w = p.sigma_w**2 * (p.length_w / (math.pi * v)) * (1.0 + 3.0 * x_w**2) / (1.0 + x_w**2) ** 2
    return phi_u, phi_w


def _shaping_filters(parameters: DrydenParameters):
    """State-space ``(A, B, C)`` of each component's filter driven by unit white noise (E xi xi' = delta).

    The intensity sits in ``C``, so that the state's covariances are never singular (a zero sigma is
    still a valid, silent, field)."""
    tau_u, tau_w = parameters.time_constants
    # u: sigma_u sqrt(2 tau) / (1 + tau s)
    u = (np.array([[-1.0 / tau_u]]), np.array([[math.sqrt(2.0 * tau_u) / tau_u]]), np.array([[parameters.sigma_u]]))
    # w: sigma_w sqrt(tau) (1 + sqrt(3) tau s) / (1 + tau s)^2, in controllable canonical form
    gain = parameters.sigma_w * math.sqrt(tau_w) / tau_w**2
    a = np.array([[0.0, 1.0], [-1.0 / tau_w**2, -2.0 / tau_w]])
    w = (a, np.array([[0.0], [1.0]]), gain * np.array([[1.0, math.sqrt(3.0) * tau_w]]))
    return u, w


@functools.lru_cache(maxsize=64)
def _discretized(parameters: DrydenParameters, step: float) -> tuple:
    """Per component: the exact discretization of ``dx = A x dt + B dW`` over ``step`` (Van Loan's method),
    ``(transition, noise factor, stationary factor, C, noise covariance)``, the factors Cholesky factors of
    the covariances."""
    components = []
    for a, b, c in _shaping_filters(parameters):
        n = a.shape[0]
        block = np.zeros((2 * n, 2 * n))
        block[:n, :n] = -a
        block[:n, n:] = b @ b.T
        block[n:, n:] = a.T
        exponential = scipy.linalg.expm(block * step)
        transition = exponential[n:, n:].T
        noise = transition @ exponential[:n, n:]
        noise = 0.5 * (noise + noise.T)
        stationary = scipy.linalg.solve_continuous_lyapunov(a, -b @ b.T)
        components.append((transition, np.linalg.cholesky(noise),
                           np.linalg.cholesky(0.5 * (stationary + stationary.T)), c, noise))
    return tuple(components)


@numba.njit(inline="always")
def _filter_states(states, first, draws, column, transition, noise_factor, stationary_factor):
    """One filter's state at every knot into ``states[:, first:first+n]``, from standard normal
    ``draws[:, column:column+n]``: the state drawn from the stationary law, then ``x_k = Phi x_(k-1) + L_q n_k``."""
    count, n = draws.shape[0], transition.shape[0]
    for i in range(n):
        value = 0.0
        for j in range(n):
            value += stationary_factor[i, j] * draws[0, column + j]
        states[0, first + i] = value
    for k in range(1, count):
        for i in range(n):
            value = 0.0
            for j in range(n):
                value += transition[i, j] * states[k - 1, first + j] + noise_factor[i, j] * draws[k, column + j]
            states[k, first + i] = value


@cached_njit()
def _realization_states(draws, u_transition, u_noise, u_stationary, w_transition, w_noise, w_stationary):
    """The filters' states ``(x_u, x_w1, x_w2)`` at every knot from ``draws`` (count, 3): ``u``'s filter
    takes column 0, ``w``'s columns 1-2."""
    states = np.empty((draws.shape[0], 3))
    _filter_states(states, 0, draws, 0, u_transition, u_noise, u_stationary)
    _filter_states(states, 1, draws, 1, w_transition, w_noise, w_stationary)
    return states


def _bridge(states: np.ndarray, parameters: DrydenParameters, spacing: float, rng: np.random.Generator) -> np.ndarray:
    """The states at the midpoints too: each drawn from its law given the states at both ends of its interval
    (the processes are Markov in the filters' states), so the finer realization passes through the coarser."""
    half = _discretized(parameters, 0.5 * spacing)
    draws = rng.standard_normal((states.shape[0] - 1, 3))
    middles = np.empty((states.shape[0] - 1, 3))
    for (transition, _, _, _, noise), columns in zip(half, (slice(0, 1), slice(1, 3))):
        start, end = states[:-1, columns], states[1:, columns]
        whole = transition @ noise @ transition.T + noise  # the covariance over the whole interval
        gain = noise @ transition.T @ np.linalg.inv(whole)
        mean = start @ transition.T + (end - start @ (transition @ transition).T) @ gain.T
        covariance = noise - gain @ transition @ noise
        factor = np.linalg.cholesky(0.5 * (covariance + covariance.T))
        middles[:, columns] = mean + draws[:, columns] @ factor.T
    refined = np.empty((2 * states.shape[0] - 1, 3))
    refined[0::2], refined[1::2] = states, middles
    return refined


@dataclasses.dataclass(frozen=True)
class TurbulenceRealization:
    """One episode's turbulence: ``knots`` (M, 2), ``(u, w)`` in m/s at ``t = k * spacing``, the parameters
    drawn from, and ``aircraft_lag`` ``(tau_x, tau_y)`` s with ``lagged`` (M, 2), the aircraft's lagged wind
    at the knots (:func:`lagged_knots`). Between knots and beyond the last one see :func:`turbulence_and_rate`."""

    knots: np.ndarray
    parameters: DrydenParameters
    spacing: float = KNOT_SPACING
    aircraft_lag: tuple[float, float] = (0.0, 0.0)

    @functools.cached_property
    def lagged(self) -> np.ndarray:
        lagged = lagged_knots(np.ascontiguousarray(self.knots, dtype=float), float(self.spacing), *self.aircraft_lag)
        lagged.flags.writeable = False
        return lagged

    @functools.cached_property
    def table(self) -> np.ndarray:
        """``(1, M, 4)``: ``u, w, u_a, w_a`` at the knots, as :func:`turbulence_and_rate` takes them."""
        table = np.concatenate([self.knots, self.lagged], axis=1)[None]
        table.flags.writeable = False
        return table

    def wind_and_rate(self, time: float) -> np.ndarray:
        """``(u, w, a_u, a_w)`` at ``time`` (s): the wind and the acceleration it gives the aircraft."""
        return np.array(turbulence_and_rate(float(time), self.table, 0, self.spacing, *self.aircraft_lag))

    def wind(self, time: float) -> np.ndarray:
        return self.wind_and_rate(time)[:2]

    def aircraft_acceleration(self, time: float) -> np.ndarray:
        return self.wind_and_rate(time)[2:]

    def sample(self, times) -> np.ndarray:
        """``(u, w, a_u, a_w)`` at each of ``times`` (s): an ``(n, 4)`` array, evaluated in one compiled loop."""
        times = np.ascontiguousarray(times, dtype=float)
        return _sample(times.ravel(), self.table, float(self.spacing), *map(float, self.aircraft_lag)).reshape(
            (*times.shape, 4))


@cached_njit()
def _sample(times, table, spacing, lag_u, lag_w):
    out = np.empty((times.size, 4))
    for i in range(times.size):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = _compiled_turbulence_and_rate(times[i], table, 0, spacing, lag_u,
                                                                                   lag_w)
    return out


def turbulence_knot_count(duration: float, spacing: float = KNOT_SPACING) -> int:
    """Knots of a realization lasting ``duration`` s (two beyond its end, for the slopes)."""
    duration = real_number(duration, "turbulence duration (s)", above=0.0)
    refinements = _refinements(spacing)
    if refinements is None:
        return int(math.ceil(duration / spacing)) + 3
    return (int(math.ceil(duration / KNOT_SPACING)) + 2) * 2**refinements + 1


def _refinements(spacing: float) -> int | None:
    """``r`` where ``spacing = KNOT_SPACING / 2^r``, else None."""
    ratio = KNOT_SPACING / spacing
    refinements = int(round(math.log2(ratio))) if ratio >= 1.0 else -1
    return refinements if refinements >= 0 and abs(2.0**refinements - ratio) < 1e-9 * ratio else None


def sample_turbulence(rng: np.random.Generator, parameters: DrydenParameters, duration: float,
                      spacing: float = KNOT_SPACING, aircraft_lag=(0.0, 0.0)) -> TurbulenceRealization:
    """Draw a realization lasting at least ``duration`` s: ``u`` first, then ``w``, from ``rng``.

    A ``spacing`` of :data:`KNOT_SPACING` / 2^r refines the realization the same ``rng`` state draws at
    :data:`KNOT_SPACING` (its knots are kept; each midpoint is drawn given its interval's ends, r times): the
    same field on a finer mesh, which is how the numerics' convergence is tested. Another spacing draws a
    realization of its own."""
    spacing = real_number(spacing, "turbulence knot spacing (s)", above=0.0, maximum=10.0)
    aircraft_lag = real_pair(aircraft_lag, "aircraft_lag (s, per axis x, y)", minimum=0.0, ordered=False)
    refinements = _refinements(spacing)
    base = KNOT_SPACING if refinements is not None else spacing
    count = turbulence_knot_count(duration, base)  # a refined field's coarse knots, bridged below
    u, w = _discretized(parameters, float(base))
    states = _realization_states(rng.standard_normal((count, 3)), *u[:3], *w[:3])  # one draw of every knot's noise
    for level in range(refinements or 0):
        states = _bridge(states, parameters, base / 2**level, rng)
    knots = np.stack([states[:, 0] * u[3][0, 0], states[:, 1:] @ w[3][0]], axis=1)
    knots.flags.writeable = False
    return TurbulenceRealization(knots, parameters, float(spacing), aircraft_lag)


@numba.njit(inline="always")
def _hermite_pieces(knots, row, k, column, last):
    """Values and Catmull-Rom slopes (per knot interval, one-sided at the ends) of interval ``k``."""
    p0, p1 = knots[row, k, column], knots[row, k + 1, column]
    m0 = 0.5 * (p1 - knots[row, k - 1, column]) if k > 0 else p1 - p0
    m1 = 0.5 * (knots[row, k + 2, column] - p0) if k + 1 < last else p1 - p0
    return p0, p1, m0, m1


_INVERSE_FACTORIALS = tuple(1.0 / math.factorial(k) for k in range(21))


@numba.njit(inline="always")
def _phi_functions(z):
    """``(exp z, phi_1, phi_2, phi_3)``, ``phi_k(z) = sum_i z^i / (i + k)!``: by their series where ``|z| <= 1``
    (where the recurrence from ``exp z`` would cancel), by the recurrence elsewhere."""
    if abs(z) <= 1.0:
        # Horner on sum_i z^i / (i + 3)!, as many terms as leave under 1e-17: a lag much longer than the
        # knots' spacing (33 s along the path) needs 6 of them, one of 1 s 12, |z| = 1 17.
        top = 5 if abs(z) <= 0.01 else (11 if abs(z) <= 0.3 else 16)
        phi3 = _INVERSE_FACTORIALS[top + 3]
        for i in range(top - 1, -1, -1):
            phi3 = _INVERSE_FACTORIALS[i + 3] + z * phi3
        phi2 = 0.5 + z * phi3
        phi1 = 1.0 + z * phi2
        return 1.0 + z * phi1, phi1, phi2, phi3
    phi0 = math.exp(z)
    phi1 = (phi0 - 1.0) / z
    phi2 = (phi1 - 1.0) / z
    return phi0, phi1, phi2, (phi2 - 0.5) / z


@numba.njit(inline="always")
def _lag_gap(p0, p1, m0, m1, s, spacing, lag, lagged_start):
    """``w - w_a`` at fraction ``s`` of a knot interval: the wind ``w`` the cubic Hermite through ``p0, p1``
    with slopes ``m0, m1`` (per interval), the aircraft's lagged wind ``w_a`` starting at ``lagged_start`` and
    following ``lag w_a' = w - w_a``. Exactly, in the form that does not cancel however long the lag:
    ``exp(z) (w(0) - w_a(0)) + integral of exp((t - r) / -lag) w'(r) dr``, ``z = -t / lag``, the integral of
    ``w'``'s monomials by the phi functions."""
    c1, c2, c3 = m0, 3.0 * (p1 - p0) - 2.0 * m0 - m1, 2.0 * (p0 - p1) + m0 + m1  # w = p0 + c1 s + c2 s^2 + c3 s^3
    exponential, phi1, phi2, phi3 = _phi_functions(-s * spacing / lag)
    return exponential * (p0 - lagged_start) + s * (c1 * phi1 + s * (2.0 * c2 * phi2 + 6.0 * s * c3 * phi3))


@numba.njit(inline="always")
def _lagged_rate(p0, p1, m0, m1, s, spacing, lag, lagged_start):
    """``d(w_a)/dt = (w - w_a) / lag`` at fraction ``s`` of the interval (:func:`_lag_gap`); ``lag`` 0: ``dw/dt``."""
    if lag <= 0.0:
        return (6.0 * s * (s - 1.0) * (p0 - p1) + (1.0 - s) * (1.0 - 3.0 * s) * m0 + s * (3.0 * s - 2.0) * m1) / spacing
    return _lag_gap(p0, p1, m0, m1, s, spacing, lag, lagged_start) / lag


@cached_njit()
def lagged_knots(knots, spacing, lag_u, lag_w):
    """The aircraft's lagged wind ``w_a`` (M, 2) at the ``knots`` (M, 2) of one realization, for lags
    ``(lag_u, lag_w)`` s: ``lag w_a' = w - w_a`` solved exactly over each cubic interval (:func:`_lag_gap`),
    from ``w_a = w`` at the first knot (the aircraft starts in equilibrium with the air it flies in)."""
    count = knots.shape[0]
    out = np.empty((count, 2))
    table = knots.reshape((1, count, 2))
    for column in range(2):
        lag = lag_u if column == 0 else lag_w
        out[0, column] = knots[0, column]
        for k in range(count - 1):
            p0, p1, m0, m1 = _hermite_pieces(table, 0, k, column, count - 1)
            gap = _lag_gap(p0, p1, m0, m1, 1.0, spacing, lag, out[k, column]) if lag > 0.0 else 0.0
            out[k + 1, column] = p1 - gap
    return out


def turbulence_and_rate(time: float, knots: np.ndarray, row: int, spacing: float, lag_u: float,
                        lag_w: float) -> tuple[float, float, float, float]:
    """Realization ``row`` of ``knots`` (rows, M, 4: ``u, w`` and the aircraft's lagged ``u_a, w_a`` at each
    knot, :func:`lagged_knots`) at ``time``: ``(u, w, a_u, a_w)``, the wind (cubic Hermite between knots with
    Catmull-Rom slopes, one-sided at the ends, constant beyond the last knot and before 0 s) and the
    acceleration it gives the aircraft through the lags ``(lag_u, lag_w)`` s (0: the wind's own rate);
    ``spacing <= 0``: none. (The table and a row index rather than a row's view: the compiled kernel
    calls this at every RK4 stage, and a view per call cost a third of its speed.)"""
    if spacing <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    last = knots.shape[1] - 1
    position = time / spacing
    if position < 0.0:
        return knots[row, 0, 0], knots[row, 0, 1], 0.0, 0.0
    if position >= last:  # constant air beyond the last knot: the lagged wind relaxes to it
        u, w = knots[row, last, 0], knots[row, last, 1]
        elapsed = time - last * spacing
        rate_u = (u - knots[row, last, 2]) / lag_u * math.exp(-elapsed / lag_u) if lag_u > 0.0 else 0.0
        rate_w = (w - knots[row, last, 3]) / lag_w * math.exp(-elapsed / lag_w) if lag_w > 0.0 else 0.0
        return u, w, rate_u, rate_w
    k = int(math.floor(position))  # at a knot, the interval that starts there (the rate is continuous anyway)
    s = position - k
    h00 = (1.0 + 2.0 * s) * (1.0 - s) * (1.0 - s)
    h10 = s * (1.0 - s) * (1.0 - s)
    h01 = s * s * (3.0 - 2.0 * s)
    h11 = s * s * (s - 1.0)
    u0, u1, mu0, mu1 = _hermite_pieces(knots, row, k, 0, last)
    w0, w1, mw0, mw1 = _hermite_pieces(knots, row, k, 1, last)
    return (h00 * u0 + h10 * mu0 + h01 * u1 + h11 * mu1, h00 * w0 + h10 * mw0 + h01 * w1 + h11 * mw1,
            _lagged_rate(u0, u1, mu0, mu1, s, spacing, lag_u, knots[row, k, 2]),
            _lagged_rate(w0, w1, mw0, mw1, s, spacing, lag_w, knots[row, k, 3]))


def turbulence_spec(value: Any, altitude: float, airspeed: float) -> DrydenParameters | None:
    """The env's ``turbulence`` argument as parameters at this ``altitude`` (m above the ground) and ``airspeed``.

    ``None``: none; ``"light"``, ``"moderate"``, ``"severe"``: MIL-HDBK-1797's; a dict: ``level`` (or the
    defaults of moderate) updated by explicit ``sigma_u``, ``sigma_w`` (m/s), ``length_u``, ``length_w`` (m),
    and ``knot_spacing`` (s, :func:`turbulence_knot_spacing`).
    """
    if value is None:
        return None
    if isinstance(value, str):
        return dryden_parameters(altitude, value, airspeed)
    if not isinstance(value, Mapping):
        raise ValueError(f"turbulence must be None, one of {TURBULENCE_LEVELS} or a dict, got {value!r}")
    allowed = ("level", "sigma_u", "sigma_w", "length_u", "length_w", "knot_spacing")
    unknown = sorted(set(value) - set(allowed))
    if unknown:
        raise ValueError(f"turbulence has unknown keys {unknown}; allowed: {list(allowed)}")
    turbulence_knot_spacing(value)
    base = dryden_parameters(altitude, value.get("level", "moderate"), airspeed)
    return dataclasses.replace(base, **{k: v for k, v in value.items() if k not in ("level", "knot_spacing")})


def turbulence_knot_spacing(value: Any) -> float:
    """The knot spacing (s) the env's ``turbulence`` argument asks for: :data:`KNOT_SPACING` unless a dict
    gives ``knot_spacing`` (at most 1 s; :data:`KNOT_SPACING` / 2^r refines the default realization)."""
    if isinstance(value, Mapping) and "knot_spacing" in value:
        return real_number(value["knot_spacing"], "turbulence knot_spacing (s)", above=0.0, maximum=1.0)
    return KNOT_SPACING


_compiled_turbulence_and_rate = numba.njit(inline="always")(turbulence_and_rate)
