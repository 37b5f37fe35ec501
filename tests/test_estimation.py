"""The iterated EKF on the state, the wind and the identifiable parameters (``baselines/estimation.py``).

Issue 17's estimation bars: on 200 physics-randomized calm episodes (seeds 5000-5199, used by nothing else)
both scales within 5 % of the truth at half of each episode; in moderate turbulence the wind's RMS error
below half the turbulence's sigma. Then the model: the step is the env's integration, its Jacobian CasADi's.
"""
import csv
import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

import towcable_env  # noqa: F401
from baselines import estimation
from baselines.estimation import (ESTIMATE_NAMES, ESTIMATE_SCALE, WindParameterEKF, augmented_step_function,
                                  estimation_report, fly_estimated_episodes, summarize_report)
from towcable_env import model
from towcable_env.model import true_scales
from towcable_env.turbulence import dryden_parameters

BAR = 0.05  # issue 17: both scales within 5 % of the truth by half-way


@pytest.fixture(scope="module")
def calm_report():
    """The 200 episodes of the bar (about 30 s on one core)."""
    return estimation_report(200, 5000, progress=False)


def test_scales_within_five_percent_at_half_way_on_200_calm_episodes(calm_report):
    assert len(calm_report) == 200 and [row["seed"] for row in calm_report] == list(range(5000, 5200))
    for row in calm_report:
        assert 0.0 < row["half_time_s"] <= 0.5 * row["end_time_s"] + 1e-9
    worst = {name: max(row[f"{name}_error_half"] for row in calm_report) for name in ("payload_mass", "drag")}
    assert worst["payload_mass"] < BAR and worst["drag"] < BAR, worst
    summary = {(row["scale"], row["at"]): row for row in summarize_report(calm_report)}
    for scale in ("payload_mass_scale", "drag_scale"):
        assert summary[(scale, "half")]["within_tolerance"] == 1.0
        assert summary[(scale, "half")]["median_error"] <= summary[(scale, "half")]["p95_error"] \
            <= summary[(scale, "half")]["max_error"] < BAR
    # The truth is the randomization's: payload mass 0.8-1.2, the drag factors 0.8-1.2 times 0.9-1.1.
    masses = np.array([row["payload_mass_scale"] for row in calm_report])
    drags = np.array([row["drag_scale"] for row in calm_report])
    assert masses.min() >= 0.8 and masses.max() <= 1.2 and drags.min() >= 0.72 and drags.max() <= 1.32
    assert masses.std() > 0.08 and drags.std() > 0.08  # really randomized


def test_the_report_is_written_by_the_module_entry(tmp_path, capsys):
    path = tmp_path / "estimation.csv"
    estimation.main(["--episodes", "2", "--seed", "5300", "--output", str(path)])
    with open(path) as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 2 and tuple(rows[0]) == estimation.REPORT_COLUMNS
    assert "within 5 %" in capsys.readouterr().out


@pytest.mark.parametrize("wind_model, count", [("gauss-markov", 20), ("random-walk", 10)])
def test_wind_rms_below_half_sigma_in_moderate_turbulence(wind_model, count):
    """Physics randomized too, the filter told the level; RMS per axis over each episode from 5 s on (reached:
    at most 0.44 m/s along x, 0.29 m/s along y, against half of 3.18 m/s)."""
    sigma = dryden_parameters(1500.0, "moderate", 65.0)
    half_sigma = 0.5 * np.array([sigma.sigma_u, sigma.sigma_w])
    episodes = fly_estimated_episodes(range(5200, 5200 + count), env_kwargs={"turbulence": "moderate",
                                                                             "randomize_physics": True},
                                      estimator_options={"wind_model": wind_model})
    rms = np.array([episode.wind_rms(5.0) for episode in episodes])
    assert np.all(np.isfinite(rms)) and rms.shape == (count, 2)
    assert np.all(rms < half_sigma), (rms.max(axis=0), half_sigma)
    # The wind is really tracked: the air moved by more than the error.
    spread = np.array([episode.true_wind[episode.times >= 5.0].std(axis=0) for episode in episodes])
    assert np.all(np.median(spread, axis=0) > 2.0 * np.median(rms, axis=0))


# ---------------------------------------------------------------------------------
# The model: one source.

def _flight_point(rng):
    state = np.array([120.0, -40.0, 0.3, 0.5, 450.0, 66.0, -3.0, 0.02, -0.03, 1.5])
    z = np.concatenate([state / model.STATE_SCALE, [1.5, -0.8, 0.9, -0.3], [math.log(1.1), math.log(0.9)]])
    return z + rng.normal(0.0, 1e-2, z.size)


@pytest.mark.parametrize("wind_time_constants", [None, (8.2, 8.2)])
def test_jacobian_is_the_step_functions_derivative(wind_time_constants):
    step = augmented_step_function(wind_time_constants=wind_time_constants)
    rng = np.random.default_rng(0)
    h = 1e-6
    for _ in range(3):
        z, u = _flight_point(rng), np.array([2.0, -1.0, 0.5])
        jacobian = np.asarray(step(z, u)[1])
        differences = np.empty_like(jacobian)
        for j in range(z.size):
            e = np.zeros(z.size)
            e[j] = h
            forward, backward = np.asarray(step(z + e, u)[0]).ravel(), np.asarray(step(z - e, u)[0]).ravel()
            differences[:, j] = (forward - backward) / (2 * h)
        # reached 2.5e-10 of the largest entry (central differences: rounding over h)
        assert np.max(np.abs(jacobian - differences)) <= 1e-8 * np.max(np.abs(jacobian))


@pytest.mark.parametrize("wind_model", ["random-walk", "gauss-markov"])
def test_step_is_the_envs_integration_in_calm_air(wind_model):
    """From the env's state at each period: the filter's step with the true scales and no wind against the env's
    RK4 with the true parameters (reached 2e-15 of docs/model.md's scales)."""
    nominal = model.DEFAULT_PARAMS
    truth = dataclasses.replace(nominal, payload_density=1130.0, cable_drag_coefficient=1.1 * 0.87,
                                payload_drag_coefficient=0.5 * 0.87, air_density=1.23 * 1.06)
    mass, drag = true_scales(truth, nominal)
    assert mass == pytest.approx(1.13, rel=1e-12) and drag == pytest.approx(0.87 * 1.06, rel=1e-12)
    ekf = WindParameterEKF(wind_model=wind_model)
    step = augmented_step_function(nominal, model.AIRCRAFT_LAG, 0.1,
                                   ekf.wind_time_constants if wind_model == "gauss-markov" else None)
    env = gym.make("CableRendezvous-v0", gusts="none", params=truth)
    state = np.array([120.0, -40.0, 0.3, 0.5, 450.0, 66.0, -3.0, 0.02, -0.03, 1.5])
    env.reset(seed=0, options={"initial_state": state})
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(30):
        state = env.unwrapped.state
        action = np.clip(rng.normal(0.0, 0.5, 3), -1.0, 1.0)
        z = np.concatenate([state / model.STATE_SCALE, np.zeros(4), [math.log(mass), math.log(drag)]])
        predicted = np.asarray(step(z, action * model.CONTROL_BOUNDS)[0]).ravel()
        env.step(action)
        worst = max(worst, float(np.max(np.abs(predicted[:10] - env.unwrapped.state / model.STATE_SCALE))))
        assert np.all(predicted[10:] == z[10:])  # no wind stays no wind; the scales are constant
    assert worst <= 1e-13


def test_step_function_is_built_once_per_configuration():
    assert augmented_step_function() is augmented_step_function(control_period=0.1)
    assert augmented_step_function(control_period=0.05) is not augmented_step_function()


# ---------------------------------------------------------------------------------
# The filter's interface.

def _flown_observations(seed=5300, steps=40, **env_kwargs):
    from towcable_env.observation import state_from_observation

    env = gym.make("CableRendezvous-v0", randomize_physics=True, **env_kwargs)
    observation, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    state, time, _ = state_from_observation(observation)
    states, times, controls = [state], [float(time)], []
    for _ in range(steps):
        action = np.clip(rng.normal(0.0, 0.3, 3), -1.0, 1.0)
        observation, *_ = env.step(action)
        state, time, _ = state_from_observation(observation)
        states.append(state)
        times.append(float(time))
        controls.append(action * model.CONTROL_BOUNDS)
    return env.unwrapped.scenario, states, times, controls


def test_estimate_fields_params_and_uncertainties():
    scenario, states, times, controls = _flown_observations()
    ekf = WindParameterEKF()
    first = ekf.reset(states[0], times[0])
    assert first.payload_mass_scale == 1.0 and first.drag_scale == 1.0 and np.all(first.wind == 0.0)
    assert first.covariance.shape == (len(ESTIMATE_NAMES),) * 2
    assert np.allclose(first.scale_std, 0.2) and np.allclose(first.wind_std, estimation.WIND_STD_FLOOR)
    for state, time, control in zip(states[1:], times[1:], controls):
        estimate = ekf.update(state, time, control)
    assert ekf.estimate is estimate and len(ekf.update_seconds) == len(controls) == len(ekf.iterations)
    assert estimate.time == pytest.approx(times[-1], abs=1e-5)
    assert np.allclose(estimate.aircraft_acceleration,
                       (estimate.wind - estimate.aircraft_wind) / np.array(model.AIRCRAFT_LAG))
    params = estimate.params
    nominal = model.DEFAULT_PARAMS
    assert params.payload_density == pytest.approx(nominal.payload_density * estimate.payload_mass_scale, rel=1e-14)
    assert params.cable_drag_coefficient == pytest.approx(nominal.cable_drag_coefficient * estimate.drag_scale,
                                                          rel=1e-14)
    assert params.payload_drag_coefficient == pytest.approx(nominal.payload_drag_coefficient * estimate.drag_scale,
                                                            rel=1e-14)
    assert params.air_density == nominal.air_density
    # 4 s of random flight close in on the truth (reached 4e-6; the filter's own standard
    # deviation, 2e-3, is conservative in calm air)
    truth = np.array(true_scales(scenario.params))
    error = np.abs(np.array([estimate.payload_mass_scale, estimate.drag_scale]) - truth)
    assert np.all(error < 1e-3) and np.all(estimate.scale_std < 5e-3)
    assert np.all(estimate.wind_std > 0.0) and np.allclose(np.sqrt(np.diag(estimate.covariance))[10:12],
                                                           estimate.wind_std)
    assert np.allclose(ESTIMATE_SCALE[:10], model.STATE_SCALE)


def test_start_wind_uncertainty_follows_the_env():
    calm = WindParameterEKF()
    assert np.allclose(calm.start_wind_std(0.0), estimation.WIND_STD_FLOOR)  # no gust blows at 0 s
    assert np.allclose(calm.start_wind_std(10.0), 4.0 / math.sqrt(3.0))
    turbulent = WindParameterEKF(turbulence="moderate", wind_model="gauss-markov")
    sigma = dryden_parameters(1500.0, "moderate", 65.0)
    assert np.allclose(turbulent.start_wind_std(0.0), [sigma.sigma_u, sigma.sigma_w])
    assert turbulent.wind_time_constants == pytest.approx(sigma.time_constants)
    estimate = turbulent.reset(model.INITIAL_STATE, 0.0)
    covariance = estimate.covariance
    for axis in range(2):  # w and w_a start equal: the aircraft in equilibrium with the air
        w, a = 10 + axis, 12 + axis
        correlation = covariance[w, a] / math.sqrt(covariance[w, w] * covariance[a, a])
        assert correlation == pytest.approx(1.0, abs=1e-5)


def test_true_scales_are_the_identifiable_combinations():
    nominal = model.DEFAULT_PARAMS
    drag_and_density = dataclasses.replace(nominal, cable_drag_coefficient=1.1 * 1.2,
                                           payload_drag_coefficient=0.5 * 1.2, air_density=1.23 / 1.2)
    assert true_scales(drag_and_density) == pytest.approx((1.0, 1.0), rel=1e-12)  # indistinguishable from nominal
    with pytest.raises(ValueError, match="more than a payload-mass scale"):
        true_scales(dataclasses.replace(nominal, gravity=9.7))
    with pytest.raises(ValueError, match="more than a payload-mass scale"):
        true_scales(dataclasses.replace(nominal, cable_drag_coefficient=1.2))


def test_bad_inputs_raise_naming_the_value():
    with pytest.raises(ValueError, match="aircraft_lag.*instant push"):
        WindParameterEKF(aircraft_lag=(0.0, 0.0))
    with pytest.raises(ValueError, match="aircraft_lag"):
        augmented_step_function(aircraft_lag=(33.0, 0.0))
    with pytest.raises(ValueError, match="wind_model.*'ar1'"):
        WindParameterEKF(wind_model="ar1")
    with pytest.raises(ValueError, match="turbulence.*'rough'"):
        WindParameterEKF(turbulence="rough")
    with pytest.raises(ValueError, match="wind_noise"):
        WindParameterEKF(wind_noise=(-1.0, 1.0))
    with pytest.raises(ValueError, match="params"):
        WindParameterEKF(params={"gravity": 9.81})
    with pytest.raises(ValueError, match="control_period"):
        WindParameterEKF(control_period=0.0)
    with pytest.raises(ValueError, match="wind_time_constants"):
        augmented_step_function(wind_time_constants=(0.0, 1.0))
    ekf = WindParameterEKF()
    with pytest.raises(RuntimeError, match="reset"):
        ekf.update(model.INITIAL_STATE, 0.1, np.zeros(3))
    with pytest.raises(ValueError, match="state must be 10"):
        ekf.reset(model.INITIAL_STATE[:9], 0.0)
    ekf.reset(model.INITIAL_STATE, 0.0)
    with pytest.raises(ValueError, match=r"time 0\.3 s.*at 0\.0 s.*at 0\.1 s"):
        ekf.update(model.INITIAL_STATE, 0.3, np.zeros(3))
    with pytest.raises(ValueError, match="control must be"):
        ekf.update(model.INITIAL_STATE, 0.1, np.array([11.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="state must be 10 finite"):
        ekf.update(np.full(10, np.nan), 0.1, np.zeros(3))


def test_numerical_failures_are_raised():
    diverged = WindParameterEKF(initial_scale_std=(1e150, 1e150))  # variances of 1e300: the innovation's overflow
    diverged.reset(model.INITIAL_STATE, 0.0)
    with pytest.raises(np.linalg.LinAlgError, match="at time 0.1 s is not positive definite"):
        diverged.update(model.INITIAL_STATE, 0.1, np.zeros(3))
    overflowed = WindParameterEKF(initial_scale_std=(1e200, 1e200))
    with np.errstate(over="ignore", invalid="ignore"):
        overflowed.reset(model.INITIAL_STATE, 0.0)
        with pytest.raises(FloatingPointError, match="not finite.*0.1 s"):
            overflowed.update(model.INITIAL_STATE, 0.1, np.zeros(3))
