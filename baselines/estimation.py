"""What the model gets wrong, estimated from the observations alone: an iterated extended Kalman filter on
the state, the wind and the physical parameters.

:class:`WindParameterEKF` reads the state each observation holds
(:func:`towcable_env.observation.state_from_observation`) every control period and estimates the augmented
state (:data:`ESTIMATE_NAMES`)

* ``x`` (10), docs/model.md's state, SI;
* the wind ``w`` (2, m/s) that the cable and the payload feel;
* the aircraft's lagged wind ``w_a`` (2, m/s): docs/model.md's ``d(w_a)/dt = (w - w_a) / tau`` per axis,
  the aircraft's acceleration the control plus ``(w - w_a) / tau``;
* the logarithms of two scales of the physical parameters: ``s_m``, the payload's mass, and ``s_d``, both
  drag factors.

**Why these two scales.** The physics randomization (:func:`towcable_env.scenario.sample_scenario`) draws
three: the payload's mass, both drag coefficients together, and the air's density. The equations see the
parameters only through :meth:`towcable_env.model.CableParams.as_vector`: the payload mass ``mp`` and the
drag factors ``1/2 rho C_DC d_C`` and ``1/2 rho C_DP A_P``. The drag coefficients' scale and the air
density's multiply both factors by their product, so no flight can tell them apart: only ``s_m`` and
``s_d = drag_scale * air_density_scale`` are identifiable, and :attr:`Estimate.params` puts ``s_d`` on the
drag coefficients (the air density stays nominal). Their logarithms are estimated: the scales stay positive
and their uncertainty is relative.

**One model, one source.** The prediction is the augmented dynamics (:func:`towcable_env.model.casadi_equations`
with the wind, the aircraft's lag and the scaled parameter vector; the wind's own model; constant
parameters) integrated by RK4 over the control period in the environment's own steps
(:func:`towcable_env.integrator.rk4_substeps`), the control held; its Jacobian is CasADi's. Both are one
CasADi function per configuration (:func:`augmented_step_function`, kept once built), evaluated in place on
NumPy buffers.

**Wind model** (``wind_model``): a random walk, ``dw/dt`` white, or a first-order Gauss-Markov process,
``dw/dt = -w / T + white``, per axis. Its scales (:func:`wind_process`): a Dryden level's intensities and
time constants ``L / V`` (:func:`towcable_env.turbulence.dryden_parameters` at the start's altitude and
airspeed), with the random gusts' intensity added; in calm air the random gusts'
(:class:`towcable_env.gusts.GustSampler`). The white noise's intensity is ``2 sigma^2 / T``, the
Gauss-Markov process's with standard deviation ``sigma``. The gusts blow in every episode and are tracked by
the same process. The parameters are constant: a small random walk (``parameter_noise``) keeps the filter
from growing overconfident.

**Measurement.** The observation's state, ``H = [I 0]``; its noise the float32 rounding of each
non-dimensional entry (uniform over one unit in the last place: variance ``ulp^2 / 12``) plus a small floor
(``measurement_floor``, in docs/model.md's scales).

**Why iterated.** The observation pins the state to float32 precision, so one control period already says
much about the parameters, and a filter linearized at a start 20 % off applies that information at the wrong
point: the plain EKF's first steps left the scales several percent off with a standard deviation of 0.1 %,
and the flight after did not undo it (on the 200 calm episodes of the report, at half-way: median error
0.7 %, largest 6.4 %; iterated 1e-5 and 1.5 %). Each update is therefore Gauss-Newton on the previous
state given the new observation (the one-step smoother): the step relinearized there until the log-scales it
implies move by at most ``iteration_tolerance`` (one evaluation at most steps: the mean is 1.01 per update
in calm air, 1.3 in moderate turbulence).

**Start.** The aircraft starts in equilibrium with the air it flies in: the env starts a turbulence
realization's lagged wind at the wind itself (:func:`towcable_env.turbulence.lagged_knots`), and a gust
from rest at its onset (``w = w_a = 0`` there, onsets at ``gust_sampler.onset_range[0]`` or later). So ``w``
and ``w_a`` start at 0, equal (fully correlated per axis), with the turbulence's standard deviation, the
gusts' added where the start is later than the earliest onset (calm air at an episode's start: 0, a floor
of 0.01 m/s).

**Numerics.** The filter runs in docs/model.md's non-dimensional units (winds in m/s, log-scales as they
are), the covariance updated in Joseph's form. A non-finite estimate or covariance raises
``FloatingPointError``, an innovation covariance that is not positive definite ``numpy.linalg.LinAlgError``,
each naming the time: never passed on.

**What it reaches** (``tests/test_estimation.py``, ``docs/results/estimation.csv``), flown by the LQR tracker:

* calm air, physics randomized, the 200 episodes of seeds 5000-5199: at half of each episode the scales'
  relative errors have a median of 1e-5, a 95th percentile of 4e-4 and a largest of 1.5 % (the mass; 1.4 %
  the drag): every episode within 5 %. The largest are episodes whose first gust blows from the first
  second, while the scales are still being learnt. Here the filter's standard deviation (0.2-0.4 %)
  overstates the error a hundredfold (``model_noise``).
* moderate turbulence, physics randomized (seeds 5200-5219): the wind's RMS error from 5 s on is 0.26 m/s
  along x and 0.21 m/s along y (the episodes' mean; at most 0.44 and 0.29), against a sigma of 3.18 m/s.
  The scales' ratio (what the payload's own motion depends on) is within 1 % at half-way, but both scales
  are off together by 2 % (median; at most 7 %), about eight of the filter's standard deviations: the wind
  held over a period is what it misses there (``model_noise=1e-5`` makes the covariance consistent and
  raises the wind's error two- to threefold; a wind-rate state would model it).
* an update costs about 0.3 ms (two thirds of it CasADi's evaluation of the step and its Jacobian).

:func:`estimation_report` flies physics-randomized calm episodes with the LQR tracker and reports how far the
scale estimates are from the truth at half of each episode (:func:`summarize_report`);
``python -m baselines.estimation`` writes ``docs/results/estimation.csv``.
"""
from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import time as clock
from pathlib import Path

import numpy as np

from towcable_env import model
from towcable_env.gusts import GustSampler
from towcable_env.integrator import MIN_AIRCRAFT_LAG, rk4_substeps
from towcable_env.model import (AIRCRAFT_LAG, DEFAULT_PARAMS, CableParams, scaled_parameter_vector,
                                true_scales)
from towcable_env.turbulence import TURBULENCE_LEVELS, dryden_parameters
from towcable_env.validation import integer, real_number, real_pair

__all__ = ["WindParameterEKF", "Estimate", "ESTIMATE_NAMES", "ESTIMATE_SCALE", "WIND_MODELS",
           "augmented_step_function", "wind_process",
           "EstimatedEpisode", "fly_estimated_episodes", "estimation_report", "summarize_report", "REPORT_COLUMNS",
           "SUMMARY_COLUMNS", "DEFAULT_OUTPUT"]

#: The augmented state's entries, in order (the covariance's rows and columns).
ESTIMATE_NAMES = (*model.STATE_NAMES, "wind_x", "wind_y", "aircraft_wind_x", "aircraft_wind_y",
                  "log_payload_mass_scale", "log_drag_scale")
AUGMENTED_DIM = len(ESTIMATE_NAMES)
#: Each entry's unit in the filter's own coordinates: docs/model.md's scales for the state, 1 m/s for the
#: winds, 1 for the log-scales.
ESTIMATE_SCALE = np.concatenate([model.STATE_SCALE, np.ones(6)])
WIND_MODELS = ("random-walk", "gauss-markov")
_WIND, _LAGGED, _SCALES = slice(10, 12), slice(12, 14), slice(14, 16)
#: Altitude above the ground (m) and airspeed (m/s) of docs/model.md's start, where a turbulence level's
#: scales are taken unless told otherwise.
START_ALTITUDE = float(model.INITIAL_STATE[1] - model.GROUND_HEIGHT)
START_AIRSPEED = float(np.hypot(*model.INITIAL_STATE[5:7]))
#: The smallest initial standard deviation of the winds (m/s): where the wind is known (calm air at the
#: start), a floor that keeps the covariance positive definite.
WIND_STD_FLOOR = 0.01
#: Where ``python -m baselines.estimation`` writes its rows.
DEFAULT_OUTPUT = Path("docs/results/estimation.csv")


def _checked_lags(aircraft_lag) -> tuple[float, float]:
    lags = real_pair(aircraft_lag, "aircraft_lag (s, along x and y)", minimum=0.0, maximum=1e4, ordered=False)
    if min(lags) < MIN_AIRCRAFT_LAG:
        raise ValueError(f"aircraft_lag must be at least {MIN_AIRCRAFT_LAG:g} s per axis for the estimator (it "
                         f"carries the aircraft's lagged wind as a state, which the instant push, a lag of 0, does "
                         f"not have), got {aircraft_lag!r}")
    return lags


def _positive_pair(value, name: str, minimum: float | None = None) -> np.ndarray:
    try:
        first, second = value
    except (TypeError, ValueError):
        kind = "non-negative" if minimum is not None else "positive"
        raise ValueError(f"{name} must be a pair of {kind} real numbers, got {value!r}") from None
    if minimum is not None:
        return np.array([real_number(first, f"{name}[0]", minimum=minimum),
                         real_number(second, f"{name}[1]", minimum=minimum)])
    return np.array([real_number(first, f"{name}[0]", above=0.0), real_number(second, f"{name}[1]", above=0.0)])


@functools.lru_cache(maxsize=64)
def _step_function(params: CableParams, aircraft_lag: tuple[float, float], control_period: float,
                   wind_time_constants: tuple[float, float] | None):
    import casadi

    equations = model.casadi_equations()
    z = casadi.SX.sym("z", AUGMENTED_DIM)  # in the filter's units (ESTIMATE_SCALE)
    u = casadi.SX.sym("u", model.CONTROL_DIM)  # SI, held over the period
    scale = casadi.DM(ESTIMATE_SCALE)

    def rate(zeta):
        si = zeta * scale
        state, wind, lagged = si[0:10], si[10:12], si[12:14]
        p = scaled_parameter_vector(params, casadi.exp(si[14]), casadi.exp(si[15]))
        push = casadi.vertcat((wind[0] - lagged[0]) / aircraft_lag[0], (wind[1] - lagged[1]) / aircraft_lag[1])
        state_rate = casadi.vertcat(*equations(state, u, wind, push, p))
        if wind_time_constants is None:  # a random walk
            wind_rate = casadi.DM.zeros(2)
        else:
            wind_rate = casadi.vertcat(-wind[0] / wind_time_constants[0], -wind[1] / wind_time_constants[1])
        return casadi.vertcat(state_rate, wind_rate, push, casadi.DM.zeros(2)) / scale

    substeps = rk4_substeps(control_period)
    h = control_period / substeps
    zeta = z
    for _ in range(substeps):  # the classical RK4 of towcable_env.integrator, the wind a state here
        k1 = rate(zeta)
        k2 = rate(zeta + 0.5 * h * k1)
        k3 = rate(zeta + 0.5 * h * k2)
        k4 = rate(zeta + h * k3)
        zeta = zeta + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return casadi.Function("augmented_step", [z, u], [zeta, casadi.densify(casadi.jacobian(zeta, z))],
                           ["z", "u"], ["z_next", "jacobian"])


def augmented_step_function(params: CableParams = DEFAULT_PARAMS, aircraft_lag=AIRCRAFT_LAG,
                            control_period: float = 0.1, wind_time_constants=None):
    """The filter's prediction over one control period: a CasADi function ``(z, u) -> (z_next, jacobian)``.

    ``z`` (16) the augmented state in the filter's units (:data:`ESTIMATE_NAMES`, SI divided by
    :data:`ESTIMATE_SCALE`), ``u`` the SI control (3) held over the period; ``jacobian`` is
    ``d z_next / d z`` (16 x 16, dense). ``params``: the nominal parameters the scales multiply;
    ``aircraft_lag`` (s, each at least :data:`towcable_env.integrator.MIN_AIRCRAFT_LAG`); ``control_period``
    (s, 0.005 to 1), integrated in :func:`towcable_env.integrator.rk4_substeps` RK4 steps;
    ``wind_time_constants`` ``(T_x, T_y)`` (s) of a Gauss-Markov wind, None for a random walk. Built once per
    configuration and kept.
    """
    if not isinstance(params, CableParams):
        raise ValueError(f"params must be a towcable_env.model.CableParams, got {params!r}")
    lags = _checked_lags(aircraft_lag)
    period = real_number(control_period, "control_period (s)", minimum=0.005, maximum=1.0)
    if wind_time_constants is not None:
        wind_time_constants = tuple(float(t) for t in _positive_pair(
            wind_time_constants, "wind_time_constants (s, along x and y; None: a random walk)"))
    return _step_function(params, lags, period, wind_time_constants)


def wind_process(turbulence: str | None = None, *, gust_sampler: GustSampler = GustSampler(),
                 altitude: float = START_ALTITUDE, airspeed: float = START_AIRSPEED) -> tuple[np.ndarray, np.ndarray]:
    """``(sigma, time_constant)`` per axis (m/s, s) of the wind the filter expects.

    Calm air (``turbulence`` None): the random gusts' (``gust_sampler``): ``sigma`` the standard deviation of
    an amplitude uniform in ``[-max, max]``, ``max / sqrt(3)``, ``T`` the time scale ``D / pi`` of the
    shortest gust, ``sin(pi t / D)``. A level: its Dryden intensities ``(sigma_u, sigma_w)`` and time
    constants ``L / V`` at ``altitude`` (m above the ground) and ``airspeed`` (m/s), the gusts' ``sigma``
    added in quadrature (they blow in turbulence too).
    """
    if not isinstance(gust_sampler, GustSampler):
        raise ValueError(f"gust_sampler must be a towcable_env.gusts.GustSampler, got {gust_sampler!r}")
    gust_sigma = np.asarray(gust_sampler.amplitude_max, dtype=float) / math.sqrt(3.0)
    if turbulence is None:
        return gust_sigma, np.full(2, gust_sampler.duration_range[0] / math.pi)
    sigma, time_constant = _turbulence_scales(turbulence, altitude, airspeed)
    return np.hypot(sigma, gust_sigma), time_constant


def _turbulence_scales(turbulence, altitude, airspeed) -> tuple[np.ndarray, np.ndarray]:
    if turbulence not in TURBULENCE_LEVELS:
        raise ValueError(f"turbulence must be None (calm air) or one of {TURBULENCE_LEVELS}, got {turbulence!r}")
    parameters = dryden_parameters(altitude, turbulence, airspeed)
    return np.array([parameters.sigma_u, parameters.sigma_w]), np.array(parameters.time_constants)


@dataclasses.dataclass(frozen=True)
class Estimate:
    """The filter's estimate after an observation at ``time`` (s).

    ``state`` (10, SI), ``wind`` ``w`` (2, m/s), ``aircraft_wind`` the aircraft's lagged wind ``w_a`` (2,
    m/s), ``aircraft_acceleration`` what the wind gives the aircraft, ``(w - w_a) / tau`` (2, m/s^2),
    ``payload_mass_scale`` and ``drag_scale`` (the drag factors': :mod:`baselines.estimation`),
    ``covariance`` (16 x 16) of :data:`ESTIMATE_NAMES` in SI units (the log-scales' unitless); ``nominal``
    the parameters the scales multiply.
    """

    time: float
    state: np.ndarray
    wind: np.ndarray
    aircraft_wind: np.ndarray
    aircraft_acceleration: np.ndarray
    payload_mass_scale: float
    drag_scale: float
    covariance: np.ndarray
    nominal: CableParams = DEFAULT_PARAMS

    @property
    def params(self) -> CableParams:
        """The nominal parameters with the estimated scales: the payload's density times
        ``payload_mass_scale``, both drag coefficients times ``drag_scale`` (the air density nominal: only the
        product counts)."""
        return dataclasses.replace(
            self.nominal, payload_density=self.nominal.payload_density * self.payload_mass_scale,
            cable_drag_coefficient=self.nominal.cable_drag_coefficient * self.drag_scale,
            payload_drag_coefficient=self.nominal.payload_drag_coefficient * self.drag_scale)

    @property
    def wind_std(self) -> np.ndarray:
        """Standard deviation of ``wind`` (2, m/s)."""
        return np.sqrt(np.diag(self.covariance)[_WIND])

    @property
    def scale_std(self) -> np.ndarray:
        """Standard deviation of ``(payload_mass_scale, drag_scale)`` to first order (each scale times its
        logarithm's)."""
        return np.array([self.payload_mass_scale, self.drag_scale]) * np.sqrt(np.diag(self.covariance)[_SCALES])


class WindParameterEKF:
    """The iterated extended Kalman filter of :mod:`baselines.estimation`, one episode at a time.

    ``params``: the nominal parameters (the env's; the scales multiply them); ``aircraft_lag``
    ``(tau_x, tau_y)`` (s, each at least :data:`towcable_env.integrator.MIN_AIRCRAFT_LAG`: the filter carries
    ``w_a``, which the instant push, a lag of 0, does not have); ``control_period`` (s): the env's, the time
    between updates. ``wind_model``: ``"random-walk"`` (default) or ``"gauss-markov"``; ``turbulence``: None
    (calm air: the random gusts' scales) or a level, its scales at ``altitude`` (m above the ground) and
    ``airspeed`` (m/s), the start's by default (:func:`wind_process`); ``gust_sampler``: the env's gusts.

    Noise options (defaults, and why):

    * ``wind_noise`` ((m/s)^2/s per axis): the white noise's intensity driving the wind; None: ``2 sigma^2 / T``
      of :func:`wind_process` (calm air: 11). The estimates barely depend on it (the aircraft's response and
      the cable's drag measure the wind every period): from 0.2 to 50 the largest error of the 200 calm
      episodes at half-way stayed 1.5 %.
    * ``initial_wind_std`` (m/s per axis): None: the start's (:mod:`baselines.estimation`, "Start").
    * ``initial_scale_std`` ``(0.2, 0.2)``: of the log-scales: the randomization's +-20 % of the mass and of the
      drag coefficients as one standard deviation (their product with the density's +-10 % lies inside).
    * ``parameter_noise`` ``1e-6`` (1/s): the log-scales' random walk: without information their standard
      deviation grows by 0.8 % a minute, so the filter stays open to what its start got wrong (on the 200 calm
      episodes 1e-5 left 2.1 % at half-way, 1e-8 1.0 % at the end, against 1.5 % and 0.24 %).
    * ``model_noise`` ``1e-8``: white noise on the rates of the state's rates (the positions' one ten-thousandth
      of it), intensity in docs/model.md's non-dimensional units: what the wind's change within a period and
      the linearization leave. On the 200 calm episodes the largest error at half-way was 1.5 % at 1e-8
      (1.4 % at 1e-7, but 0.65 % left at the end against 0.24 %; 3.3 % at 1e-10).
    * ``measurement_floor`` ``1e-7``: the measurement's standard deviation beyond its float32 rounding,
      non-dimensional.
    * ``max_iterations`` ``5`` and ``iteration_tolerance`` ``1e-4``: the relinearizations of an update, until
      the log-scales move by at most the tolerance.

    :meth:`reset` starts an episode from its first observation; :meth:`update` takes each next one and the
    control applied since the previous. :attr:`estimate` is the latest, :attr:`update_seconds` the wall time
    of each update and :attr:`iterations` its step evaluations.
    """

    def __init__(self, *, params: CableParams = DEFAULT_PARAMS, aircraft_lag=AIRCRAFT_LAG,
                 control_period: float = 0.1, wind_model: str = "random-walk", turbulence: str | None = None,
                 altitude: float = START_ALTITUDE, airspeed: float = START_AIRSPEED,
                 gust_sampler: GustSampler = GustSampler(), wind_noise=None, initial_wind_std=None,
                 initial_scale_std=(0.2, 0.2), parameter_noise: float = 1e-6, model_noise: float = 1e-8,
                 measurement_floor: float = 1e-7, max_iterations: int = 5, iteration_tolerance: float = 1e-4):
        if not isinstance(params, CableParams):
            raise ValueError(f"params must be a towcable_env.model.CableParams, got {params!r}")
        if wind_model not in WIND_MODELS:
            raise ValueError(f"wind_model must be one of {WIND_MODELS}, got {wind_model!r}")
        self.params = params
        self.aircraft_lag = _checked_lags(aircraft_lag)
        self.control_period = real_number(control_period, "control_period (s)", minimum=0.005, maximum=1.0)
        self.wind_model = wind_model
        self.turbulence = turbulence
        altitude = real_number(altitude, "altitude (m above the ground)", minimum=0.0)
        airspeed = real_number(airspeed, "airspeed (m/s)", above=0.0)
        sigma, time_constant = wind_process(turbulence, gust_sampler=gust_sampler, altitude=altitude,
                                            airspeed=airspeed)
        self.gust_sampler = gust_sampler
        self.wind_time_constants = tuple(float(t) for t in time_constant)
        self.wind_noise = (2.0 * sigma**2 / time_constant if wind_noise is None
                           else _positive_pair(wind_noise, "wind_noise ((m/s)^2/s per axis)", minimum=0.0))
        self.initial_wind_std = None if initial_wind_std is None else _positive_pair(
            initial_wind_std, "initial_wind_std (m/s per axis)", minimum=0.0)
        self._turbulence_sigma = (np.zeros(2) if turbulence is None
                                  else _turbulence_scales(turbulence, altitude, airspeed)[0])
        self.initial_scale_std = _positive_pair(initial_scale_std, "initial_scale_std (of the log-scales)")
        self.parameter_noise = real_number(parameter_noise, "parameter_noise (1/s)", minimum=0.0)
        self.model_noise = real_number(model_noise, "model_noise (non-dimensional)", minimum=0.0)
        self.measurement_floor = real_number(measurement_floor, "measurement_floor (non-dimensional)", above=0.0)
        self.max_iterations = integer(max_iterations, "max_iterations", minimum=1)
        self.iteration_tolerance = real_number(iteration_tolerance, "iteration_tolerance (of the log-scales)",
                                               minimum=0.0)
        self._step = augmented_step_function(params, self.aircraft_lag, self.control_period,
                                             self.wind_time_constants if wind_model == "gauss-markov" else None)
        # CasADi's numeric buffers: the function reads and writes these arrays in place (no conversions).
        self._step_input, self._step_control = np.zeros(AUGMENTED_DIM), np.zeros(model.CONTROL_DIM)
        self._step_output, self._step_jacobian = np.zeros(AUGMENTED_DIM), np.zeros(AUGMENTED_DIM**2)
        self._buffer, self._evaluate = self._step.buffer()
        for index, array in enumerate((self._step_input, self._step_control)):
            self._buffer.set_arg(index, memoryview(array))
        for index, array in enumerate((self._step_output, self._step_jacobian)):
            self._buffer.set_res(index, memoryview(array))
        noise = np.zeros(AUGMENTED_DIM)  # the continuous noise's intensity (a diagonal)
        noise[5:10] = self.model_noise  # on the rates of the positions' rates: unmodelled accelerations
        noise[:5] = 1e-4 * self.model_noise
        noise[_WIND] = self.wind_noise
        noise[_SCALES] = self.parameter_noise
        self._half_noise = np.diag(0.5 * self.control_period * noise)
        self._covariance_scale = np.outer(ESTIMATE_SCALE, ESTIMATE_SCALE)
        self._lags = np.asarray(self.aircraft_lag)
        self._z: np.ndarray | None = None
        self._covariance: np.ndarray | None = None
        self._time = self._start = 0.0
        self._steps = 0
        self.estimate: Estimate | None = None
        self.update_seconds: list[float] = []
        self.iterations: list[int] = []

    def __repr__(self) -> str:
        return (f"WindParameterEKF(wind_model={self.wind_model!r}, turbulence={self.turbulence!r}, "
                f"aircraft_lag={self.aircraft_lag}, control_period={self.control_period:g})")

    # -- the filter ----------------------------------------------------------------

    def start_wind_std(self, time: float) -> np.ndarray:
        """The winds' standard deviation (m/s per axis) at a start at ``time`` (s): ``initial_wind_std`` if
        given, else the turbulence's, the gusts' added once one may blow (after their earliest onset)."""
        if self.initial_wind_std is not None:
            return np.maximum(self.initial_wind_std, WIND_STD_FLOOR)
        sigma = self._turbulence_sigma
        if time > self.gust_sampler.onset_range[0]:
            sigma = np.hypot(sigma, np.asarray(self.gust_sampler.amplitude_max) / math.sqrt(3.0))
        return np.maximum(sigma, WIND_STD_FLOOR)

    def reset(self, state, time) -> Estimate:
        """Start an episode from its first observation: SI ``state`` (10) at ``time`` (s)."""
        state = _checked_state(state)
        time = real_number(time, "time (s)", minimum=0.0)
        z = np.zeros(AUGMENTED_DIM)
        z[:10] = state / model.STATE_SCALE
        covariance = np.zeros((AUGMENTED_DIM, AUGMENTED_DIM))
        covariance[:10, :10] = np.diag(self._measurement_variance(z[:10]))
        for axis, std in enumerate(self.start_wind_std(time)):  # in equilibrium with the air: w_a = w
            w, a = _WIND.start + axis, _LAGGED.start + axis
            covariance[w, w] = covariance[a, a] = covariance[w, a] = covariance[a, w] = std**2
            covariance[a, a] += (1e-3 * std) ** 2  # positive definite
        covariance[_SCALES, _SCALES] = np.diag(self.initial_scale_std**2)
        self._z, self._covariance, self._time, self._start, self._steps = z, covariance, time, time, 0
        self.update_seconds, self.iterations = [], []
        self.estimate = self._make_estimate()
        return self.estimate

    def update(self, state, time, control) -> Estimate:
        """The next observation: SI ``state`` (10) at ``time`` (s), one control period after the previous (to
        1e-6 s beyond the float32 rounding of the observation's time), and the SI ``control`` (3) applied
        since it (the action clipped to [-1, 1] times :data:`towcable_env.model.CONTROL_BOUNDS`). It must be
        the control flown: another one reads as wind and parameters (fed zeros along a flown episode, the
        filter ends with a mass scale of 2.8 and a wind of 45 m/s, at 2.6 step evaluations an update)."""
        started = clock.perf_counter()
        if self._z is None:
            raise RuntimeError("call reset() with an episode's first observation before update()")
        state = _checked_state(state)
        time = real_number(time, "time (s)")
        expected = self._start + (self._steps + 1) * self.control_period  # on the grid, not a running sum
        resolution = float(np.spacing(np.float32(abs(expected) / model.TIME_SCALE))) * model.TIME_SCALE
        if abs(time - expected) > 1e-6 + resolution:
            raise ValueError(f"update at time {time!r} s: the previous observation was at {self._time!r} s, so this "
                             f"one must be at {expected!r} s (one control period, {self.control_period:g} s, "
                             f"later, to 1e-6 s)")
        control = np.asarray(control, dtype=float)
        if control.shape != (3,) or not np.all(np.isfinite(control)) or np.any(
                np.abs(control) > model.CONTROL_BOUNDS * (1.0 + 1e-12)):
            raise ValueError(f"control must be 3 finite SI values within +-{model.CONTROL_BOUNDS.tolist()} m/s^2 "
                             f"(the action clipped to [-1, 1] times CONTROL_BOUNDS), got {control!r}")
        measured = state / model.STATE_SCALE
        measurement_variance = self._measurement_variance(measured)
        prior, prior_covariance = self._z, self._covariance
        self._step_control[:] = control
        point = prior  # where the step is linearized: the prior, then the previous state given this observation
        iterations = 0
        while True:
            iterations += 1
            self._step_input[:] = point
            self._evaluate()
            jacobian = self._step_jacobian.reshape(AUGMENTED_DIM, AUGMENTED_DIM, order="F")  # column-major
            predicted = self._step_output + jacobian @ (prior - point)
            # P- = F P F' + Q, Q the continuous noise over the period by the trapezoid rule, (F Qc F' + Qc) h / 2:
            # F (P + Qc h / 2) F' + Qc h / 2.
            covariance = jacobian @ (prior_covariance + self._half_noise) @ jacobian.T + self._half_noise
            innovation = measured - predicted[:10]
            innovation_covariance = covariance[:10, :10] + np.diag(measurement_variance)
            try:
                np.linalg.cholesky(innovation_covariance)  # positive definite, or LinAlgError
                solved = np.linalg.solve(innovation_covariance,
                                         np.concatenate([innovation[:, None], covariance[:10, :]], axis=1))
            except np.linalg.LinAlgError as error:
                raise np.linalg.LinAlgError(f"the innovation covariance at time {time:g} s is not positive "
                                            f"definite ({error}): the filter has diverged") from None
            weighted, gain = solved[:, 0], solved[:, 1:].T
            if iterations >= self.max_iterations:
                break
            # The previous state given this observation (the one-step smoother): relinearize there while the
            # log-scales it implies move (the step is nonlinear in them: the payload's inertia, the exponentials).
            smoothed = prior + prior_covariance @ (jacobian[:10, :].T @ weighted)
            moved = float(np.max(np.abs(smoothed[_SCALES] - point[_SCALES])))
            if moved <= self.iteration_tolerance:
                break
            point = smoothed
        z = predicted + gain @ innovation
        # Joseph's form: (I - K H) P (I - K H)' + K R K', H = [I 0].
        reduce = np.eye(AUGMENTED_DIM)
        reduce[:, :10] -= gain
        covariance = reduce @ covariance @ reduce.T + (gain * measurement_variance) @ gain.T
        covariance = 0.5 * (covariance + covariance.T)
        if not math.isfinite(float(covariance.sum()) + float(z.sum())):  # a NaN or an infinity anywhere
            raise FloatingPointError(f"the estimate or its covariance is not finite after the update at time "
                                     f"{time:g} s")
        self._z, self._covariance, self._time = z, covariance, expected
        self._steps += 1
        self.estimate = self._make_estimate()
        self.iterations.append(iterations)
        self.update_seconds.append(clock.perf_counter() - started)
        return self.estimate

    # -- helpers -------------------------------------------------------------------

    def _measurement_variance(self, measured: np.ndarray) -> np.ndarray:
        ulp = np.spacing(np.abs(measured).astype(np.float32)).astype(float)
        return ulp**2 / 12.0 + self.measurement_floor**2

    def _make_estimate(self) -> Estimate:
        si = self._z * ESTIMATE_SCALE
        wind, lagged = si[_WIND], si[_LAGGED]
        return Estimate(time=self._time, state=si[:10].copy(), wind=wind.copy(), aircraft_wind=lagged.copy(),
                        aircraft_acceleration=(wind - lagged) / self._lags,
                        payload_mass_scale=float(np.exp(si[14])), drag_scale=float(np.exp(si[15])),
                        covariance=self._covariance * self._covariance_scale, nominal=self.params)


def _checked_state(state) -> np.ndarray:
    state = np.asarray(state, dtype=float)
    if state.shape != (10,) or not np.all(np.isfinite(state)):
        raise ValueError(f"state must be 10 finite SI values (docs/model.md's order), got {state!r}")
    return state


# ---------------------------------------------------------------------------------
# Episodes flown with the filter beside the controller.

@dataclasses.dataclass
class EstimatedEpisode:
    """One episode flown with a filter: ``seed``, its ``scenario``, the truth ``scales`` ``(s_m, s_d)``
    (:func:`towcable_env.model.true_scales`), ``end_time`` (s: the touchdown's instant, else the last step's end) and
    ``termination_reason``; per update (``times``, s): the estimated ``scales`` and ``scale_std`` (k, 2),
    ``wind`` and the env's ``true_wind`` (``info["wind"]``, k, 2); ``update_seconds`` and ``iterations``."""

    seed: int
    scenario: object
    scales: tuple[float, float]
    end_time: float
    termination_reason: str
    times: np.ndarray
    estimated_scales: np.ndarray
    scale_std: np.ndarray
    wind: np.ndarray
    true_wind: np.ndarray
    update_seconds: np.ndarray
    iterations: np.ndarray

    def at(self, time: float) -> int:
        """Index of the last update at or before ``time`` (s); ``ValueError`` before the first."""
        index = int(np.searchsorted(self.times, float(time) + 1e-9, side="right")) - 1
        if index < 0:
            raise ValueError(f"no update at or before {time:g} s (the first is at {self.times[0]:g} s)")
        return index

    def relative_errors(self, index: int) -> np.ndarray:
        """``|estimate / truth - 1|`` of both scales after update ``index``."""
        return np.abs(self.estimated_scales[index] / np.asarray(self.scales) - 1.0)

    def wind_rms(self, start: float) -> np.ndarray:
        """RMS of ``wind - true_wind`` per axis (m/s) over the updates at ``start`` s and later (NaN: none)."""
        rows = self.times >= start - 1e-9
        if not rows.any():
            return np.full(2, np.nan)
        return np.sqrt(np.mean((self.wind[rows] - self.true_wind[rows]) ** 2, axis=0))


def fly_estimated_episodes(seeds, *, env_kwargs: dict | None = None, estimator_options: dict | None = None,
                           kind: str = "lqr", progress: bool = False) -> list[EstimatedEpisode]:
    """Fly one ``CableRendezvous-v0`` episode per seed (one native vector env, ``env_kwargs``), each with
    :class:`baselines.scenario_policies.ScenarioPolicy` of ``kind`` and a :class:`WindParameterEKF` beside it
    that sees what the controller sees: the observations and the applied control, ``clip(action, -1, 1)``
    times the bounds (as the env applies it). The filter takes the env's parameters, lags, control period and
    gusts; ``estimator_options`` its other arguments (``turbulence`` defaults to the env's where that is a
    level, its scales at docs/model.md's start: the env's own differ only where it randomizes the start's
    speed).
    The controllers act on a whole batch at once (each episode's :meth:`ScenarioPolicy.start`, grouped)."""
    from baselines.scenario_policies import ScenarioPolicy
    from towcable_env.observation import state_from_observation
    from towcable_env.vector_env import CableRendezvousVectorEnv
    from tqdm.auto import tqdm

    seeds = [integer(seed, "seed") for seed in seeds]
    if not seeds:
        raise ValueError("seeds must hold at least one seed")
    env_kwargs = dict(env_kwargs or {})
    env = CableRendezvousVectorEnv(num_envs=len(seeds), **env_kwargs)
    config = env.config
    options = {"params": config.params, "aircraft_lag": config.aircraft_lag, "control_period": config.control_period,
               "gust_sampler": config.gust_sampler}
    if isinstance(config.turbulence, str):
        options["turbulence"] = config.turbulence
    options.update(estimator_options or {})
    policy = ScenarioPolicy(kind, control_period=config.control_period)
    observations, info = env.reset(seed=seeds)
    scenarios = env.scenarios
    states, times, targets = state_from_observation(observations)
    n = len(seeds)
    controllers = [policy.start(states[i], float(times[i]), targets[i]) for i in range(n)]
    filters = []
    for i in range(n):
        estimator = WindParameterEKF(**options)
        estimator.reset(states[i], float(times[i]))
        filters.append(estimator)
    traces = [[] for _ in range(n)]
    active = np.ones(n, dtype=bool)
    end_times, reasons = np.zeros(n), [""] * n
    actions = np.zeros((n, 3))
    bar = tqdm(total=n, desc="estimated episodes", unit="ep", disable=not progress)
    try:
        while active.any():
            rows = np.flatnonzero(active)
            actions[:] = 0.0
            groups: dict[int, list[int]] = {}
            for i in rows:
                groups.setdefault(id(controllers[i]), []).append(int(i))
            for group in groups.values():
                action, _ = controllers[group[0]].predict(observations[group])
                actions[group] = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
            observations, _, terminated, truncated, info = env.step(actions)
            states, times, _ = state_from_observation(observations)
            for i in rows:
                estimate = filters[i].update(states[i], float(times[i]), actions[i] * model.CONTROL_BOUNDS)
                traces[i].append((estimate.time, estimate.payload_mass_scale, estimate.drag_scale,
                                  *estimate.scale_std, *estimate.wind, *info["wind"][i]))
            for i in rows[(terminated | truncated)[rows]]:
                active[i] = False
                reasons[i] = str(info["termination_reason"][i]) or "truncated"
                touched = reasons[i] == "touchdown" and "touchdown_time" in info
                end_times[i] = float(info["touchdown_time"][i] if touched else info["time"][i])
                bar.update(1)
    finally:
        bar.close()
        env.close()
    episodes = []
    for i in range(n):
        trace = np.array(traces[i])
        episodes.append(EstimatedEpisode(
            seed=seeds[i], scenario=scenarios[i], scales=true_scales(scenarios[i].params, config.params),
            end_time=float(end_times[i]), termination_reason=reasons[i], times=trace[:, 0],
            estimated_scales=trace[:, 1:3], scale_std=trace[:, 3:5], wind=trace[:, 5:7], true_wind=trace[:, 7:9],
            update_seconds=np.array(filters[i].update_seconds), iterations=np.array(filters[i].iterations)))
    return episodes


# ---------------------------------------------------------------------------------
# The report: the scales at half-way on physics-randomized calm episodes.

#: The keys of :func:`estimation_report`'s rows (``docs/results/estimation.csv``).
REPORT_COLUMNS = ("seed", "termination_reason", "end_time_s", "half_time_s", "payload_mass_scale", "drag_scale",
                  "payload_mass_scale_half", "drag_scale_half", "payload_mass_error_half", "drag_error_half",
                  "payload_mass_std_half", "drag_std_half", "payload_mass_error_end", "drag_error_end",
                  "median_update_us", "mean_iterations")
#: The keys of :func:`summarize_report`'s rows.
SUMMARY_COLUMNS = ("scale", "at", "episodes", "median_error", "p95_error", "max_error", "tolerance",
                   "within_tolerance")


def estimation_report(episodes: int = 200, seed: int = 5000, *, env_kwargs: dict | None = None,
                      estimator_options: dict | None = None, progress: bool = True) -> list[dict]:
    """Issue 17's estimation bar: ``episodes`` physics-randomized calm episodes (seeds ``seed`` on, the default
    random gusts; ``env_kwargs`` over ``randomize_physics=True, turbulence=None``) flown by the LQR tracker
    with a :class:`WindParameterEKF` beside it; one row per episode (:data:`REPORT_COLUMNS`): the truth, the
    estimates at half the episode (the last update at or before half its end time: the touchdown or the
    episode's end) and their relative errors, and the errors at its end."""
    episodes = integer(episodes, "episodes", minimum=1)
    seed = integer(seed, "seed", minimum=0)
    kwargs = {"randomize_physics": True, "turbulence": None, **dict(env_kwargs or {})}
    flown = fly_estimated_episodes(range(seed, seed + episodes), env_kwargs=kwargs,
                                   estimator_options=estimator_options, progress=progress)
    rows = []
    for episode in flown:
        half = episode.at(0.5 * episode.end_time)
        half_errors, end_errors = episode.relative_errors(half), episode.relative_errors(-1)
        rows.append({
            "seed": episode.seed, "termination_reason": episode.termination_reason,
            "end_time_s": episode.end_time, "half_time_s": float(episode.times[half]),
            "payload_mass_scale": episode.scales[0], "drag_scale": episode.scales[1],
            "payload_mass_scale_half": float(episode.estimated_scales[half, 0]),
            "drag_scale_half": float(episode.estimated_scales[half, 1]),
            "payload_mass_error_half": float(half_errors[0]), "drag_error_half": float(half_errors[1]),
            "payload_mass_std_half": float(episode.scale_std[half, 0]),
            "drag_std_half": float(episode.scale_std[half, 1]),
            "payload_mass_error_end": float(end_errors[0]), "drag_error_end": float(end_errors[1]),
            "median_update_us": float(np.median(episode.update_seconds) * 1e6),
            "mean_iterations": float(np.mean(episode.iterations)),
        })
    return rows


def summarize_report(rows, tolerance: float = 0.05) -> list[dict]:
    """The distribution of :func:`estimation_report`'s relative errors (:data:`SUMMARY_COLUMNS`): per scale, at
    half-way and at the end, the median, 95th percentile and maximum, and the fraction within ``tolerance``
    (relative: 5 %, the issue's bar)."""
    rows = list(rows)
    if not rows:
        raise ValueError("rows must hold at least one episode (estimation_report's rows)")
    tolerance = real_number(tolerance, "tolerance (relative)", above=0.0)
    summary = []
    for scale, prefix in (("payload_mass_scale", "payload_mass"), ("drag_scale", "drag")):
        for at in ("half", "end"):
            errors = np.array([row[f"{prefix}_error_{at}"] for row in rows], dtype=float)
            summary.append({"scale": scale, "at": at, "episodes": int(errors.size),
                            "median_error": float(np.median(errors)), "p95_error": float(np.percentile(errors, 95)),
                            "max_error": float(errors.max()), "tolerance": tolerance,
                            "within_tolerance": float(np.mean(errors <= tolerance))})
    return summary


def main(argv=None) -> None:
    """``python -m baselines.estimation [--episodes N] [--seed S] [--output PATH]``: the report's rows, written
    atomically, and the summary printed."""
    from towcable_env.files import write_rows_atomically

    parser = argparse.ArgumentParser(prog="python -m baselines.estimation", description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=5000)
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    arguments = parser.parse_args(argv)
    started = clock.perf_counter()
    rows = estimation_report(arguments.episodes, arguments.seed)
    write_rows_atomically(arguments.output, rows, REPORT_COLUMNS)
    print(f"{len(rows)} episodes in {clock.perf_counter() - started:.1f} s -> {arguments.output}")
    print("| scale | at | median | p95 | max | within 5 % |\n|---|---|---|---|---|---|")
    for row in summarize_report(rows):
        print(f"| {row['scale']} | {row['at']} | {row['median_error']:.2e} | {row['p95_error']:.2e} | "
              f"{row['max_error']:.2e} | {row['within_tolerance']:.3f} |")
    updates = np.array([row["median_update_us"] for row in rows])
    print(f"median update {np.median(updates):.0f} us")


if __name__ == "__main__":
    main()
