"""Wind gusts: docs/model.md's pulse shapes, the paper's two-gust preset and a random sampler.

A gust of amplitude ``(Wx, Wy)``, onset ``t0`` and duration ``T`` blows
``(Wx, Wy) * shape((t - t0) / T)`` for ``t0 <= t <= t0 + T`` and nothing outside;
gusts add. The wind is uniform in space. Shapes (``phase = (t - t0) / T``):

* ``"half-sine"`` (default, docs/model.md's reading of the paper): ``sin(pi phase)``,
  one positive lobe;
* ``"full-sine"``: ``sin(2 pi phase)``, a whole period with zero mean;
* ``"one-minus-cosine"``: ``(1 - cos(2 pi phase)) / 2``, the standard discrete gust.

The aircraft follows the air through a first-order lag per axis (docs/model.md,
"The aircraft's response to wind"): a gust accelerates it by ``d(w_a)/dt = (w - w_a) / tau``,
also after the gust has ended, while ``w_a`` relaxes; ``tau = 0`` is the instant push
(the wind's own rate), the paper's model. :func:`gust_response` solves the lag exactly.

The scalar functions :func:`shape_coefficients`, :func:`gust_shape`, :func:`gust_response`,
:func:`gust_end_push`, :func:`wind_and_rate` and :func:`next_breakpoint` are the one source of the wind; the
integrator compiles them with Numba, the transcription evaluates them on CasADi symbols.
"""
from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from .validation import integer, real_number, real_pair

GUST_SHAPES = ("half-sine", "full-sine", "one-minus-cosine")


def shape_coefficients(shape_code: int, duration: float) -> tuple[float, float, float, float]:
    """``(a0, a1, b1, omega)`` of a shape over a gust of ``duration`` s: ``a0 + a1 sin(omega s) + b1 cos(omega s)``,
    ``s`` the time since the onset (docs/model.md's shapes, written once)."""
    if shape_code == 0:
        return 0.0, 1.0, 0.0, math.pi / duration
    if shape_code == 1:
        return 0.0, 1.0, 0.0, 2.0 * math.pi / duration
    return 0.5, 0.0, -0.5, 2.0 * math.pi / duration


def gust_shape(shape_code: int, phase: float) -> tuple[float, float]:
    """Shape value and its derivative with respect to ``phase`` (the formula, unclamped)."""
    a0, a1, b1, omega = shape_coefficients(shape_code, 1.0)
    sine, cosine = math.sin(omega * phase), math.cos(omega * phase)
    return a0 + a1 * sine + b1 * cosine, omega * (a1 * cosine - b1 * sine)


def gust_response(shape_code: int, elapsed: float, duration: float, lag_x: float,
                  lag_y: float) -> tuple[float, float, float]:
    """One gust of unit amplitude, ``elapsed`` s after its onset (``0 <= elapsed <= duration``): its wind
    and the acceleration it gives an aircraft that follows the air through a first-order lag per axis,
    ``d(w_a)/dt = (w - w_a) / lag`` from ``w_a = 0`` at the onset (a lag of 0: the wind's own rate):
    ``(value, push_x, push_y)``.

    Every shape is ``a0 + a1 sin(omega s) + b1 cos(omega s)`` with ``a0 + b1 = 0``, so the lag's response
    is the steady sinusoid plus the transient that starts it from rest (``docs/model.md``).
    """
    a0, a1, b1, omega = shape_coefficients(shape_code, duration)
    sine, cosine = math.sin(omega * elapsed), math.cos(omega * elapsed)
    return (a0 + a1 * sine + b1 * cosine, lagged_push(a1, b1, omega, sine, cosine, elapsed, lag_x),
            lagged_push(a1, b1, omega, sine, cosine, elapsed, lag_y))


def lagged_push(a1: float, b1: float, omega: float, sine: float, cosine: float, elapsed: float,
                lag: float) -> float:
    """:func:`gust_response`'s push on one axis, the shape's sine and cosine at ``elapsed`` given."""
    if lag <= 0.0:
        return omega * (a1 * cosine - b1 * sine)
    steady_sine = (a1 + lag * omega * b1) / (1.0 + (lag * omega) ** 2)
    steady_cosine = (b1 - lag * omega * a1) / (1.0 + (lag * omega) ** 2)
    return omega * (steady_sine * cosine - steady_cosine * sine - steady_sine * math.exp(-elapsed / lag))


def gust_end_push(shape_code: int, duration: float, lag: float) -> float:
    """The acceleration a unit gust gives the aircraft just after its end (0 without a lag): its lagged
    wind ``w_a(T)`` relaxing to still air, ``-w_a(T) / lag``; after it, ``exp(-(t - T) / lag)`` times that."""
    if lag <= 0.0:
        return 0.0
    a0, a1, b1, omega = shape_coefficients(shape_code, duration)
    steady_sine = (a1 + lag * omega * b1) / (1.0 + (lag * omega) ** 2)
    steady_cosine = (b1 - lag * omega * a1) / (1.0 + (lag * omega) ** 2)
    at_end = (a0 + steady_sine * math.sin(omega * duration) + steady_cosine * math.cos(omega * duration)
              + lag * omega * steady_sine * math.exp(-duration / lag))
    return -at_end / lag


def gust_response_after(shape_code: int, elapsed: float, duration: float, lag: float) -> float:
    """The aircraft's acceleration ``elapsed >= duration`` s after the onset of a unit gust that has ended."""
    if lag <= 0.0:
        return 0.0
    return gust_end_push(shape_code, duration, lag) * math.exp(-(elapsed - duration) / lag)


def wind_and_rate(time: float, gusts: np.ndarray, shapes: np.ndarray, active_time: float, lag_x: float,
                  lag_y: float) -> tuple[float, float, float, float]:
    """Sum of gusts at ``time``: ``(wx, wy, ax, ay)``, the wind and the acceleration it gives the aircraft.

    ``gusts`` is an ``(n, 6)`` array of rows ``(Wx, Wy, t0, T, Ex, Ey)``, ``E`` the push each gust leaves
    the aircraft with at its end (its amplitude times :func:`gust_end_push`, for these lags: kept in the
    row because the kernel evaluates the tails at every RK4 stage); ``shapes`` the matching shape codes
    (indices into :data:`GUST_SHAPES`). Rows with ``T = 0`` are unused slots. ``lag_x``, ``lag_y`` (s):
    the aircraft follows the wind through a first-order lag per axis (:func:`gust_response`); with 0 the
    acceleration is the wind's own rate. A gust blows when ``t0 <= active_time <= t0 + T`` and, with a
    lag, still accelerates the aircraft after its end: the wind rate jumps at a gust's ends, and an
    integrator that steps up to a jump evaluates the side its step lies on by passing the step's midpoint.
    """
    wx = wy = rate_x = rate_y = 0.0
    for k in range(gusts.shape[0]):
        onset, duration = gusts[k, 2], gusts[k, 3]
        if duration <= 0.0 or active_time < onset:
            continue
        elapsed = time - onset
        if active_time > onset + duration:  # ended: the lagged wind relaxes
            if lag_x > 0.0:
                rate_x += gusts[k, 4] * math.exp(-(elapsed - duration) / lag_x)
            if lag_y > 0.0:
                rate_y += gusts[k, 5] * math.exp(-(elapsed - duration) / lag_y)
            continue
        value, push_x, push_y = gust_response(shapes[k], elapsed, duration, lag_x, lag_y)
        wx += gusts[k, 0] * value
        wy += gusts[k, 1] * value
        rate_x += gusts[k, 0] * push_x
        rate_y += gusts[k, 1] * push_y
    return wx, wy, rate_x, rate_y


def next_breakpoint(start: float, end: float, gusts: np.ndarray) -> float:
    """The first gust onset or end strictly inside ``(start, end)``, else ``end``."""
    margin = 1e-9 * max(1.0, abs(end))
    first = end
    for k in range(gusts.shape[0]):
        if gusts[k, 3] <= 0.0:
            continue
        for edge in (gusts[k, 2], gusts[k, 2] + gusts[k, 3]):
            if start + margin < edge < first - margin:
                first = edge
    return first


@dataclasses.dataclass(frozen=True)
class Gust:
    """One gust: amplitude ``(wx, wy)`` in m/s, ``onset`` and ``duration`` in s."""

    amplitude: tuple[float, float]
    onset: float
    duration: float
    shape: str = "half-sine"

    def __post_init__(self) -> None:
        if self.shape not in GUST_SHAPES:
            raise ValueError(f"gust shape must be one of {GUST_SHAPES}, got {self.shape!r}")
        object.__setattr__(self, "amplitude", real_pair(self.amplitude, "gust amplitude (m/s)", ordered=False))
        object.__setattr__(self, "onset", real_number(self.onset, "gust onset (s)", minimum=0.0))
        object.__setattr__(self, "duration", real_number(self.duration, "gust duration (s)", above=0.0))


@dataclasses.dataclass(frozen=True)
class GustSchedule:
    """A sum of gusts, evaluated at any time, and ``aircraft_lag`` ``(tau_x, tau_y)`` (s): how the aircraft
    follows them (:func:`gust_response`; ``(0, 0)``, the default here, is the instant push)."""

    gusts: tuple[Gust, ...] = ()
    aircraft_lag: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "gusts", tuple(self.gusts))
        object.__setattr__(self, "aircraft_lag", real_pair(self.aircraft_lag, "aircraft_lag (s, per axis x, y)",
                                                           minimum=0.0, ordered=False))

    @classmethod
    def paper(cls, shape: str = "half-sine", aircraft_lag=(0.0, 0.0)) -> "GustSchedule":
        """The paper's scenario: (-2.5, 3.75) m/s at 2.5 s for 7.5 s, (1.5, -3.0) m/s at 15 s for 5 s."""
        return cls((Gust((-2.5, 3.75), 2.5, 7.5, shape), Gust((1.5, -3.0), 15.0, 5.0, shape)), aircraft_lag)

    @functools.cached_property
    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, shape_codes)`` as :func:`wind_and_rate` takes them (read-only)."""
        rows, codes = self.as_arrays()
        rows.flags.writeable = codes.flags.writeable = False
        return rows, codes

    def as_arrays(self, max_gusts: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, shape_codes)`` as :func:`wind_and_rate` takes them (with this schedule's ``aircraft_lag``),
        padded to ``max_gusts``."""
        size = len(self.gusts) if max_gusts is None else max_gusts
        if len(self.gusts) > size:
            raise ValueError(f"schedule has {len(self.gusts)} gusts, more than the {size} slots allowed")
        rows = np.zeros((size, 6))
        codes = np.zeros(size, dtype=np.int64)
        for k, gust in enumerate(self.gusts):
            code = GUST_SHAPES.index(gust.shape)
            ends = [amplitude * gust_end_push(code, gust.duration, lag)
                    for amplitude, lag in zip(gust.amplitude, self.aircraft_lag)]
            rows[k] = (*gust.amplitude, gust.onset, gust.duration, *ends)
            codes[k] = code
        return rows, codes

    def wind(self, time: float) -> np.ndarray:
        """Wind velocity ``(wx, wy)`` at ``time`` (m/s)."""
        rows, codes = self.arrays
        return np.array(wind_and_rate(float(time), rows, codes, float(time), *self.aircraft_lag)[:2])

    def wind_rate(self, time: float) -> np.ndarray:
        """Time derivative of the wind at ``time`` (m/s^2)."""
        rows, codes = self.arrays  # with lags 0 the rows' end pushes are not read
        return np.array(wind_and_rate(float(time), rows, codes, float(time), 0.0, 0.0)[2:])

    def aircraft_acceleration(self, time: float, active_time: float | None = None) -> np.ndarray:
        """The acceleration the gusts give the aircraft at ``time`` (m/s^2) through its ``aircraft_lag``;
        ``active_time`` (default ``time``) picks the side of a gust's edge, as in :func:`wind_and_rate`."""
        rows, codes = self.arrays
        active = float(time) if active_time is None else float(active_time)
        return np.array(wind_and_rate(float(time), rows, codes, active, *self.aircraft_lag)[2:])


@dataclasses.dataclass(frozen=True)
class GustSampler:
    """Random gust schedules for domain randomization, drawn from a ``np.random.Generator``.

    Defaults: 0 to 3 gusts, each component of the amplitude uniform in
    ``[-4, 4]`` m/s (the paper's gusts reach 3.75 m/s), onsets uniform in
    ``[0, 30]`` s, durations uniform in ``[3, 10]`` s, all of ``shape``.
    """

    count_range: tuple[int, int] = (0, 3)
    amplitude_max: tuple[float, float] = (4.0, 4.0)
    onset_range: tuple[float, float] = (0.0, 30.0)
    duration_range: tuple[float, float] = (3.0, 10.0)
    shape: str = "half-sine"

    def __post_init__(self) -> None:
        try:
            low, high = self.count_range
        except (TypeError, ValueError):
            raise ValueError(f"count_range must be a pair (low, high) of integers, got {self.count_range!r}") from None
        low, high = integer(low, "count_range[0]", minimum=0), integer(high, "count_range[1]", minimum=0)
        if low > high:
            raise ValueError(f"count_range must have low <= high, got {self.count_range!r}")
        object.__setattr__(self, "count_range", (low, high))
        object.__setattr__(self, "amplitude_max",
                           real_pair(self.amplitude_max, "amplitude_max (m/s, per component)", minimum=0.0,
                                     ordered=False))
        object.__setattr__(self, "onset_range", real_pair(self.onset_range, "onset_range (s)", minimum=0.0))
        durations = real_pair(self.duration_range, "duration_range (s)", minimum=0.0)
        if durations[0] <= 0:
            raise ValueError(f"duration_range must be > 0 s, got {self.duration_range!r}")
        object.__setattr__(self, "duration_range", durations)
        if self.shape not in GUST_SHAPES:
            raise ValueError(f"gust shape must be one of {GUST_SHAPES}, got {self.shape!r}")

    def sample(self, rng: np.random.Generator) -> GustSchedule:
        """Draw a schedule: the count, then one row ``(wx, wy, onset, duration)`` per gust."""
        count = int(rng.integers(self.count_range[0], self.count_range[1] + 1))
        if count == 0:
            return GustSchedule()
        unit = rng.random((count, 4))
        amplitude_max = np.asarray(self.amplitude_max)
        amplitudes = (2.0 * unit[:, :2] - 1.0) * amplitude_max
        onsets = self.onset_range[0] + unit[:, 2] * (self.onset_range[1] - self.onset_range[0])
        durations = self.duration_range[0] + unit[:, 3] * (self.duration_range[1] - self.duration_range[0])
        return GustSchedule(tuple(
            Gust((float(a[0]), float(a[1])), float(t0), float(T), self.shape)
            for a, t0, T in zip(amplitudes, onsets, durations)
        ))
