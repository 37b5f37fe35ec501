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
  Catmull-Rom slopes. The Dryden processes themselves are continuous but nowhere
  differentiable; the interpolant is smooth, so the wind has a time derivative (which
  the model needs: the aircraft holds its air-relative acceleration) and the RK4 steps
  keep their order. Its spectrum is Dryden's below about 0.4 Hz (tested) and falls off
  above the knots' Nyquist frequency (2 Hz), where the cable does not respond.

:func:`turbulence_and_rate` is the one source of the wind between the knots; the
integrator compiles it with Numba, as it does the gusts.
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
from .validation import real_number

__all__ = ["TURBULENCE_LEVELS", "KNOT_SPACING", "DrydenParameters", "dryden_parameters", "dryden_psd",
           "TurbulenceRealization", "sample_turbulence", "turbulence_and_rate", "turbulence_spec",
           "turbulence_knot_count"]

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
    """State-space ``(A, B, C)`` of each component's filter driven by unit white noise (E xi xi' = delta)."""
    tau_u, tau_w = parameters.time_constants
    # u: sigma_u sqrt(2 tau) / (1 + tau s)
    u = (np.array([[-1.0 / tau_u]]), np.array([[parameters.sigma_u * math.sqrt(2.0 * tau_u) / tau_u]]),
         np.array([[1.0]]))
    # w: sigma_w sqrt(tau) (1 + sqrt(3) tau s) / (1 + tau s)^2, in controllable canonical form
    gain = parameters.sigma_w * math.sqrt(tau_w) / tau_w**2
    a = np.array([[0.0, 1.0], [-1.0 / tau_w**2, -2.0 / tau_w]])
    w = (a, np.array([[0.0], [1.0]]), gain * np.array([[1.0, math.sqrt(3.0) * tau_w]]))
    return u, w


@functools.lru_cache(maxsize=64)
def _discretized(parameters: DrydenParameters, step: float) -> tuple:
    """Per component: the exact discretization of ``dx = A x dt + B dW`` over ``step`` (Van Loan's method),
    ``(transition, noise factor, stationary factor, C)``, the factors Cholesky factors of the covariances."""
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
        stationary = scipy.linalg.solve_continuous_lyapunov(a, -b @ b.T)
        components.append((transition, np.linalg.cholesky(0.5 * (noise + noise.T)),
                           np.linalg.cholesky(0.5 * (stationary + stationary.T)), c))
    return tuple(components)


@numba.njit(inline="always")
def _filter_output(out, column, draws, first, transition, noise_factor, stationary_factor, output):
    """One filter's output at every knot into ``out[:, column]``, from standard normal ``draws[:, first:first+n]``:
    the state drawn from the stationary law, then ``x_k = Phi x_(k-1) + L_q n_k``; ``y_k = C x_k``."""
    count, n = draws.shape[0], transition.shape[0]
    state = np.zeros(n)
    fresh = np.zeros(n)
    for i in range(n):
        for j in range(n):
            state[i] += stationary_factor[i, j] * draws[0, first + j]
    for k in range(count):
        if k > 0:
            for i in range(n):
                fresh[i] = 0.0
                for j in range(n):
                    fresh[i] += transition[i, j] * state[j] + noise_factor[i, j] * draws[k, first + j]
            for i in range(n):
                state[i] = fresh[i]
        value = 0.0
        for i in range(n):
            value += output[0, i] * state[i]
        out[k, column] = value


@cached_njit()
def _realization(draws, u_transition, u_noise, u_stationary, u_output, w_transition, w_noise, w_stationary,
                 w_output):
    """The knots ``(u, w)`` from ``draws`` (count, 3): ``u``'s filter takes column 0, ``w``'s columns 1-2."""
    out = np.empty((draws.shape[0], 2))
    _filter_output(out, 0, draws, 0, u_transition, u_noise, u_stationary, u_output)
    _filter_output(out, 1, draws, 1, w_transition, w_noise, w_stationary, w_output)
    return out


@dataclasses.dataclass(frozen=True)
class TurbulenceRealization:
    """One episode's turbulence: ``knots`` (M, 2), ``(u, w)`` in m/s at ``t = k * spacing``, and the
    parameters drawn from. Between knots and beyond the last one see :func:`turbulence_and_rate`."""

    knots: np.ndarray
    parameters: DrydenParameters
    spacing: float = KNOT_SPACING

    def wind_and_rate(self, time: float) -> np.ndarray:
        """``(u, w, du/dt, dw/dt)`` at ``time`` (s)."""
        return np.array(turbulence_and_rate(float(time), self.knots[None], 0, self.spacing))

    def wind(self, time: float) -> np.ndarray:
        return self.wind_and_rate(time)[:2]

    def wind_rate(self, time: float) -> np.ndarray:
        return self.wind_and_rate(time)[2:]


def turbulence_knot_count(duration: float, spacing: float = KNOT_SPACING) -> int:
    """Knots of a realization lasting ``duration`` s (two beyond its end, for the slopes)."""
    return int(math.ceil(real_number(duration, "turbulence duration (s)", above=0.0) / spacing)) + 3


def sample_turbulence(rng: np.random.Generator, parameters: DrydenParameters, duration: float,
                      spacing: float = KNOT_SPACING) -> TurbulenceRealization:
    """Draw a realization lasting at least ``duration`` s: ``u`` first, then ``w``, from ``rng``."""
    count = turbulence_knot_count(duration, spacing)
    u, w = _discretized(parameters, float(spacing))
    knots = _realization(rng.standard_normal((count, 3)), *u, *w)  # one draw of every knot's noise
    knots.flags.writeable = False
    return TurbulenceRealization(knots, parameters, spacing)


def turbulence_and_rate(time: float, knots: np.ndarray, row: int, spacing: float) -> tuple[float, float, float, float]:
    """Realization ``row`` of ``knots`` (rows, M, 2) at ``time``: ``(u, w, du/dt, dw/dt)``, cubic Hermite
    between knots with Catmull-Rom slopes (one-sided at the ends), constant beyond the last knot and
    before 0 s; ``spacing <= 0``: none. (The table and a row index rather than a row's view: the
    compiled kernel calls this at every RK4 stage, and a view per call cost a third of its speed.)"""
    if spacing <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    last = knots.shape[1] - 1
    inverse = 1.0 / spacing
    position = time * inverse
    if position < 0.0:
        return knots[row, 0, 0], knots[row, 0, 1], 0.0, 0.0
    if position >= last:
        return knots[row, last, 0], knots[row, last, 1], 0.0, 0.0
    k = int(math.floor(position))  # at a knot, the interval that starts there (the rate is continuous anyway)
    s = position - k
    h00 = (1.0 + 2.0 * s) * (1.0 - s) * (1.0 - s)
    h10 = s * (1.0 - s) * (1.0 - s)
    h01 = s * s * (3.0 - 2.0 * s)
    h11 = s * s * (s - 1.0)
    d00 = 6.0 * s * (s - 1.0)
    d10 = (1.0 - s) * (1.0 - 3.0 * s)
    d01 = -d00
    d11 = s * (3.0 * s - 2.0)
    # Catmull-Rom slopes per knot interval, one-sided at the ends; written out per component (no
    # temporary list: the compiled kernel evaluates this at every RK4 stage of every row).
    u0, u1, w0, w1 = knots[row, k, 0], knots[row, k + 1, 0], knots[row, k, 1], knots[row, k + 1, 1]
    if k > 0:
        mu0, mw0 = 0.5 * (u1 - knots[row, k - 1, 0]), 0.5 * (w1 - knots[row, k - 1, 1])
    else:
        mu0, mw0 = u1 - u0, w1 - w0
    if k + 1 < last:
        mu1, mw1 = 0.5 * (knots[row, k + 2, 0] - u0), 0.5 * (knots[row, k + 2, 1] - w0)
    else:
        mu1, mw1 = u1 - u0, w1 - w0
    return (h00 * u0 + h10 * mu0 + h01 * u1 + h11 * mu1, h00 * w0 + h10 * mw0 + h01 * w1 + h11 * mw1,
            (d00 * u0 + d10 * mu0 + d01 * u1 + d11 * mu1) * inverse,
            (d00 * w0 + d10 * mw0 + d01 * w1 + d11 * mw1) * inverse)


def turbulence_spec(value: Any, altitude: float, airspeed: float) -> DrydenParameters | None:
    """The env's ``turbulence`` argument as parameters at this ``altitude`` (m above the ground) and ``airspeed``.

    ``None``: none; ``"light"``, ``"moderate"``, ``"severe"``: MIL-HDBK-1797's; a dict: ``level`` (or the
    defaults of moderate) updated by explicit ``sigma_u``, ``sigma_w`` (m/s), ``length_u``, ``length_w`` (m).
    """
    if value is None:
        return None
    if isinstance(value, str):
        return dryden_parameters(altitude, value, airspeed)
    if not isinstance(value, Mapping):
        raise ValueError(f"turbulence must be None, one of {TURBULENCE_LEVELS} or a dict, got {value!r}")
    allowed = ("level", "sigma_u", "sigma_w", "length_u", "length_w")
    unknown = sorted(set(value) - set(allowed))
    if unknown:
        raise ValueError(f"turbulence has unknown keys {unknown}; allowed: {list(allowed)}")
    base = dryden_parameters(altitude, value.get("level", "moderate"), airspeed)
    return dataclasses.replace(base, **{k: v for k, v in value.items() if k != "level"})
