"""The environment's fixed-step integration against scipy's adaptive solve_ivp."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from towcable_env.env import CableRendezvousEnv
from towcable_env.gusts import Gust, GustSchedule, wind_and_rate
from towcable_env.integrator import MAX_RK4_STEP, MIN_AIRCRAFT_LAG, rk4_step_batch, rk4_substeps
from towcable_env.model import AIRCRAFT_LAG, CONTROL_BOUNDS, DEFAULT_PARAMS, INITIAL_STATE, STATE_SCALE, state_derivative, tip_position
from towcable_env.turbulence import dryden_parameters, sample_turbulence


def reference_trajectory(initial_state, controls, schedule, period, turbulence=None):
    """solve_ivp at rtol 1e-10, one hold interval at a time, split at the gust edges (and at the
    turbulence's knots, where its second derivative jumps); the aircraft follows the wind through the
    schedule's (and the realization's) lags."""
    edges = sorted({edge for g in schedule.gusts for edge in (g.onset, g.onset + g.duration)})
    rows, codes = schedule.as_arrays()
    state = np.array(initial_state, dtype=float)
    states = [state]
    for k, control in enumerate(controls):
        start, end = k * period, (k + 1) * period
        knots = [] if turbulence is None else list(np.arange(0.0, end + 1e-9, turbulence.spacing))
        cuts = sorted({start, end, *(e for e in edges + knots if start + 1e-12 < e < end - 1e-12)})
        for a, b in zip(cuts[:-1], cuts[1:]):
            # Within (a, b) no gust starts or ends: evaluate the side of the edges the piece lies on.
            def rhs(t, s, control=control, middle=0.5 * (a + b)):
                wx, wy, rx, ry = wind_and_rate(t, rows, codes, middle, *schedule.aircraft_lag)
                if turbulence is not None:
                    u, w, ru, rw = turbulence.wind_and_rate(t)
                    wx, wy, rx, ry = wx + u, wy + w, rx + ru, ry + rw
                return state_derivative(s, control, (wx, wy), (rx, ry))

            state = solve_ivp(rhs, (a, b), state, method="DOP853", rtol=1e-10, atol=1e-10).y[:, -1]
        states.append(state)
    return np.array(states)


@pytest.mark.parametrize("aircraft_lag", [(0.0, 0.0), AIRCRAFT_LAG])
@pytest.mark.parametrize("period", [0.05, 0.1, 0.5, 1.0])
def test_env_episode_agrees_with_solve_ivp(period, aircraft_lag):
    """30 s of random actions held ``period`` each, through gusts, within 1e-3 m of the tip at every step,
    the aircraft pushed by the gusts instantly (the paper's) or through its lags (the default)."""
    rng = np.random.default_rng(3)
    steps = round(30.0 / period)
    actions = np.clip(rng.normal(0.0, 0.3, (steps, 3)), -1, 1)
    # The paper's gusts and one whose edges fall inside a step.
    schedule = GustSchedule((*GustSchedule.paper().gusts, Gust((1.0, 2.0), 20.537, 4.21)))
    env = CableRendezvousEnv(gusts="none", control_period=period, aircraft_lag=aircraft_lag)
    env.reset(seed=0, options={"gusts": schedule})
    schedule = env.unwrapped.scenario.gusts
    assert schedule.aircraft_lag == aircraft_lag  # the env's aircraft, whoever gave the gusts
    tips = []
    for action in actions:
        _, _, terminated, _, info = env.step(action.astype(np.float32))
        assert not terminated
        tips.append(info["tip_position"])
    controls = actions.astype(np.float32).astype(float) * CONTROL_BOUNDS
    reference = reference_trajectory(INITIAL_STATE, controls, schedule, period)
    error = np.linalg.norm(np.array(tips) - tip_position(reference[1:]), axis=1)
    assert error.max() < 1e-3
    assert np.linalg.norm(reference[-1, :2] - reference[0, :2]) > 1000  # it went somewhere


@pytest.mark.parametrize("length, speed", [(10.0, 120.0), (10.0, 30.0), (3000.0, 120.0)])
def test_stable_and_accurate_where_the_cable_is_shortest_and_longest(length, speed):
    """60 s of free swing at the stiff end (10 m upper link) and the slow end (3000 m)."""
    start = np.array([0.0, 0.0, 0.5, 0.3, length, speed, 0.0, 0.3, -0.1, 0.0])
    state = start[None].copy()
    rows, codes = np.zeros((1, 1, 4)), np.zeros((1, 1), dtype=np.int64)
    params = DEFAULT_PARAMS.as_vector()[None]
    for k in range(600):
        rk4_step_batch(state, np.zeros((1, 3)), np.array([0.1 * k]), rows, codes, np.zeros((1, 1, 4)), np.zeros(1),
                       np.zeros((1, 2)), params, 0.1, 2)
    reference = solve_ivp(lambda t, s: state_derivative(s, np.zeros(3)), (0, 60), start,
                          method="DOP853", rtol=1e-11, atol=1e-11).y[:, -1]
    assert np.linalg.norm(tip_position(state[0]) - tip_position(reference)) < 0.05


def test_substeps_keep_every_rk4_step_within_the_checked_size():
    assert [rk4_substeps(p) for p in (0.005, 0.05, 0.1, 0.15, 0.5, 1.0)] == [2, 2, 2, 3, 10, 20]
    assert all(p / rk4_substeps(p) <= MAX_RK4_STEP + 1e-12 for p in np.linspace(0.005, 1.0, 200))


def test_a_held_action_at_one_second_flies_as_at_a_twentieth():
    """The constant action that ran the link rate to 5 rad/s at 2 RK4 steps per second: now the same flight."""
    action = np.array([0.5, -0.3, 0.8], dtype=np.float32)
    ends = []
    for period in (0.05, 1.0):
        env = CableRendezvousEnv(gusts="none", control_period=period)
        env.reset(seed=0)
        for _ in range(round(10.0 / period)):
            _, _, terminated, _, info = env.step(action)
            assert not terminated
        ends.append(env.unwrapped.state)
    # RK4 steps of 0.05 s against 0.025 s: 1.6e-6 of a scale reached (two steps of 0.5 s: 0.043)
    assert np.max(np.abs(ends[0] - ends[1]) / STATE_SCALE) < 1e-5


@pytest.mark.parametrize("level, period", [("moderate", 0.1), ("severe", 0.05), ("severe", 0.07), ("severe", 0.1),
                                           ("severe", 1.0)])
def test_env_episode_in_turbulence_agrees_with_solve_ivp(level, period):
    """30 s of random actions through the paper's gusts plus a Dryden realization, the aircraft following the
    wind through its default lags: the same tip within 1e-3 m, also at a period (0.07 s) whose RK4 steps the
    knots fall inside (split there)."""
    rng = np.random.default_rng(4)
    steps = round(30.0 / period)
    actions = np.clip(rng.normal(0.0, 0.3, (steps, 3)), -1, 1)
    env = CableRendezvousEnv(gusts="none", turbulence=level, control_period=period)
    env.reset(seed=7, options={"gusts": "paper"})
    realization = env.unwrapped.scenario.turbulence
    schedule = env.unwrapped.scenario.gusts
    assert realization.aircraft_lag == schedule.aircraft_lag == AIRCRAFT_LAG
    tips, winds = [], []
    for action in actions:
        _, _, terminated, _, info = env.step(action.astype(np.float32))
        assert not terminated
        tips.append(info["tip_position"])
        winds.append(info["wind"])
    controls = actions.astype(np.float32).astype(float) * CONTROL_BOUNDS
    reference = reference_trajectory(INITIAL_STATE, controls, schedule, period, realization)
    error = np.linalg.norm(np.array(tips) - tip_position(reference[1:]), axis=1)
    assert error.max() < 1e-3
    # info["wind"] is the total: the gusts' plus the turbulence's
    expected = GustSchedule.paper().wind(steps * period) + realization.wind(steps * period)
    np.testing.assert_allclose(winds[-1], expected, atol=1e-12)
    assert np.std(np.array(winds), axis=0).min() > 0.5  # the turbulence is there


def test_a_vanishing_lag_is_the_instant_push():
    """The lagged model tends to the paper's instant push (the model, by solve_ivp, which resolves the lag's
    transients): through the paper's gusts and severe turbulence under a varying control, 20 s, the tip's
    distance from the instant flight falls with the lag, to first order."""
    rng = np.random.default_rng(6)
    controls = np.clip(rng.normal(0.0, 0.3, (20, 3)), -1, 1) * CONTROL_BOUNDS
    parameters = dryden_parameters(1500.0, "severe")
    ends = {}
    for lag in (0.0, 1e-2, 1e-3):
        schedule = GustSchedule.paper(aircraft_lag=(lag, lag))
        realization = sample_turbulence(np.random.default_rng(9), parameters, 25.0, aircraft_lag=(lag, lag))
        ends[lag] = tip_position(reference_trajectory(INITIAL_STATE, controls, schedule, 1.0, realization)[-1])
    far, near = (np.linalg.norm(ends[lag] - ends[0.0]) for lag in (1e-2, 1e-3))
    assert near < 0.2 * far and near < 0.05, (far, near)


@pytest.mark.parametrize("lag", [(0.05, 1.0), (1.0, -1.0), (float("nan"), 1.0)])
def test_a_lag_the_steps_cannot_resolve_is_refused(lag):
    with pytest.raises(ValueError, match="aircraft_lag"):
        CableRendezvousEnv(aircraft_lag=lag)


def test_the_shortest_lag_is_resolved():
    """At MIN_AIRCRAFT_LAG (0.1 s) the RK4 steps still agree with solve_ivp within 1e-3 m (reached 5e-4 m)."""
    rng = np.random.default_rng(3)
    actions = np.clip(rng.normal(0.0, 0.3, (300, 3)), -1, 1)
    env = CableRendezvousEnv(gusts="none", aircraft_lag=(MIN_AIRCRAFT_LAG, MIN_AIRCRAFT_LAG), turbulence="severe")
    env.reset(seed=0, options={"gusts": GustSchedule((*GustSchedule.paper().gusts, Gust((1.0, 2.0), 20.537, 4.21)))})
    tips = [env.step(action.astype(np.float32))[4]["tip_position"] for action in actions]
    controls = actions.astype(np.float32).astype(float) * CONTROL_BOUNDS
    reference = reference_trajectory(INITIAL_STATE, controls, env.unwrapped.scenario.gusts, 0.1,
                                     env.unwrapped.scenario.turbulence)
    assert np.linalg.norm(np.array(tips) - tip_position(reference[1:]), axis=1).max() < 1e-3
