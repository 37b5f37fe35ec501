import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.integrate import quad, solve_ivp
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import towcable_env  # noqa: F401  (registers the ids)
from towcable_env.env import CableRendezvousEnv
from towcable_env.gusts import GustSchedule
from towcable_env.model import (
    AIRCRAFT_LAG,
    ACCELERATION_SCALE, CONTROL_BOUNDS, INITIAL_STATE, TIME_SCALE, state_derivative, tip_position, tip_velocity,
)
from towcable_env.observation import observation_from_state, state_from_observation
from towcable_env.reward import RewardWeights, shaping_potential, step_reward, terminal_reward

ZERO = np.zeros(3, dtype=np.float32)


def run(env, actions, seed=0, options=None):
    observation, info = env.reset(seed=seed, options=options)
    observations, rewards, infos = [observation], [], [info]
    for action in actions:
        observation, reward, terminated, truncated, info = env.step(action)
        observations.append(observation)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards), infos


def test_gymnasium_and_sb3_checkers_pass_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("CableRendezvous-v0").unwrapped)
        check_env(gym.make("CableRendezvous-v0", gusts="paper", randomize_target=True,
                           randomize_initial_state=True, randomize_physics=True).unwrapped)
        sb3_check_env(gym.make("CableRendezvous-v0"))


def test_module_prefixed_id_works_and_the_env_keeps_its_own_time_limit():
    env = gym.make("towcable_env:CableRendezvous-v0")
    assert env.spec.max_episode_steps is None  # no TimeLimit wrapper: the env ends at its time_limit
    assert env.unwrapped.config.time_limit == 60.0


def test_spaces():
    env = gym.make("CableRendezvous-v0")
    assert env.action_space == gym.spaces.Box(-1, 1, (3,), np.float32)
    assert env.observation_space.shape == (17,) and env.observation_space.dtype == np.float32
    observation, _ = env.reset(seed=0)
    # The tip hangs still, 500 m up: "impact" 60 s away (the cap), 65 m/s * 60 s downrange of the tip.
    expected = [0, 0, 0, 0, 0.5, 1, 0, 0, 0, 0, 2.0, -0.5, 0, 1.0, 0.0, (2000 - 65 * 60) / 1000, 60 / TIME_SCALE]
    np.testing.assert_allclose(observation, expected, atol=1e-6)


@pytest.mark.parametrize("action, match", [
    (np.array([np.nan, 0, 0]), "finite"),
    (np.array([0, np.inf, 0]), "finite"),
    (np.zeros(2), r"shape \(3,\)"),
    (np.zeros((1, 3)), r"shape \(3,\)"),
])
def test_bad_actions_raise(action, match):
    env = gym.make("CableRendezvous-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_out_of_range_actions_are_clipped():
    env = CableRendezvousEnv(gusts="none")
    big = run(env, [np.array([5.0, -3.0, 2.0])] * 20)[0]
    unit = run(env, [np.array([1.0, -1.0, 1.0])] * 20)[0]
    np.testing.assert_array_equal(big, unit)


@pytest.mark.parametrize("kwargs, match", [
    ({"gust": "paper"}, "unknown keyword argument.*allowed"),
    ({"gusts": "storm"}, "gusts must be one of"),
    ({"capture_radius": -1.0}, "capture_radius"),
    ({"control_period": 5.0}, "control_period"),
    ({"randomize_target": {"y": (0, 1)}}, "unknown keys.*allowed"),
    ({"randomize_physics": {"drag_scale": (2.0, 1.0)}}, "low <= high"),
    ({"success_bonus": -1.0}, "success_bonus"),
    ({"gamma": 1.5}, "gamma"),
    ({"precision_scale": 0.0}, "precision_scale"),
    ({"miss_weight": 10.0}, "unknown keyword argument.*allowed"),
    ({"time_limit": 0.01}, "time_limit"),
    ({"time_limit": float("nan")}, "time_limit"),
    ({"params": {"gravity": -9.81}}, "gravity"),
    ({"gust_shape": "square"}, "shape"),
])
def test_bad_arguments_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("CableRendezvous-v0", **kwargs)


def test_bad_reset_options_raise():
    env = gym.make("CableRendezvous-v0")
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"state": INITIAL_STATE})
    with pytest.raises(ValueError, match="initial_state"):
        env.reset(options={"initial_state": np.zeros(9)})
    with pytest.raises(ValueError, match="gusts"):
        env.reset(options={"gusts": 3})


def test_same_seed_and_actions_give_the_same_trajectory_bit_for_bit():
    kwargs = dict(randomize_target=True, randomize_initial_state=True, randomize_physics=True)
    actions = np.random.default_rng(1).uniform(-1, 1, (150, 3)).astype(np.float32)
    first = run(gym.make("CableRendezvous-v0", **kwargs), actions, seed=42)
    second = run(gym.make("CableRendezvous-v0", **kwargs), actions, seed=42)
    other = run(gym.make("CableRendezvous-v0", **kwargs), actions, seed=43)
    np.testing.assert_array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[1], second[1])
    assert not np.array_equal(first[0][0], other[0][0])


def test_observation_round_trip():
    env = CableRendezvousEnv(randomize_target=True)
    observation, _ = env.reset(seed=5)
    for _ in range(30):
        observation, *_ = env.step(np.array([0.3, -0.2, 0.5], dtype=np.float32))
    state, time, target = state_from_observation(observation)
    np.testing.assert_allclose(state, env.state, rtol=1e-6, atol=1e-4)
    assert time == pytest.approx(3.0, rel=1e-6)
    np.testing.assert_allclose(target, env.scenario.target, atol=1e-3)
    np.testing.assert_allclose(observation_from_state(env.state, 3.0, env.scenario.target), observation, rtol=1e-6, atol=1e-6)


def test_info_and_cost_J():
    env = gym.make("CableRendezvous-v0", gusts="none")
    _, info = env.reset(seed=0)
    assert set(info) >= {"tip_position", "distance_to_target", "is_success", "cost_J", "wind", "termination_reason"}
    action = np.array([0.5, 0.2, -0.1], dtype=np.float32)
    for _ in range(10):
        *_, info = env.step(action)
    u = action.astype(float) * CONTROL_BOUNDS / ACCELERATION_SCALE
    assert info["cost_J"] == pytest.approx(10 * 0.1 / TIME_SCALE * (1 + 0.5 * u @ u), rel=1e-12)
    np.testing.assert_allclose(info["tip_position"], tip_position(env.unwrapped.state))
    assert info["distance_to_target"] == pytest.approx(np.hypot(*(np.array([2000, -1500]) - info["tip_position"])))
    assert "miss_distance" not in info and info["termination_reason"] == ""


@pytest.mark.parametrize("aircraft_lag", [(0.0, 0.0), AIRCRAFT_LAG])
def test_paper_gusts_push_the_aircraft_and_show_in_info(aircraft_lag):
    env = gym.make("CableRendezvous-v0", gusts="paper", aircraft_lag=aircraft_lag)
    env.reset(seed=0)
    for _ in range(62):
        *_, info = env.step(ZERO)
    state = env.unwrapped.state
    wind = GustSchedule.paper().wind(6.2)
    np.testing.assert_allclose(info["wind"], wind)
    # Ground speed = 65 m/s + the aircraft's lagged wind: the wind itself when pushed instantly (the paper's).
    schedule = GustSchedule.paper(aircraft_lag=aircraft_lag)
    lagged = [quad(lambda t: schedule.aircraft_acceleration(t)[j], 2.5, 6.2, epsabs=1e-12)[0] for j in range(2)]
    np.testing.assert_allclose(state[5:7], [65 + lagged[0], lagged[1]], atol=1e-9)
    if aircraft_lag == (0.0, 0.0):
        np.testing.assert_allclose(lagged, wind, atol=1e-9)
    else:  # the 33 s lag along the path barely moves the aircraft; the 1 s one follows the updraft closely
        assert abs(lagged[0]) < 0.1 * abs(wind[0]) and 0.7 * wind[1] < lagged[1] < wind[1]


@pytest.mark.parametrize("control_period, steps", [(0.1, 600), (0.5, 120)])
def test_time_limit_ends_the_episode_at_60_s_with_the_failure_penalty(control_period, steps):
    env = gym.make("CableRendezvous-v0", gusts="none", control_period=control_period)
    env.reset(seed=0)
    for step in range(1, steps + 1):
        _, reward, terminated, truncated, info = env.step(ZERO)
        assert not truncated
        if terminated:
            break
    assert step == steps and info["time"] == pytest.approx(60.0)
    assert info["termination_reason"] == "time_limit" and not info["is_success"]
    assert reward < -RewardWeights().failure_penalty + 0.1  # the penalty, and a small shaping term


def test_aircraft_too_low_terminates():
    env = gym.make("CableRendezvous-v0", gusts="none")
    start = INITIAL_STATE.copy()
    start[1] = -1390.0  # 110 m above ground, cable reeled in
    start[4] = 20.0
    start[3] = 1.5  # lower link nearly horizontal, tip clear of the ground
    _, _, infos = run(env, [np.array([0, -1, 0], dtype=np.float32)] * 100, options={"initial_state": start})
    assert infos[-1]["termination_reason"] == "aircraft_too_low" and not infos[-1]["is_success"]


def test_reeling_in_terminates_on_the_cable_limit():
    env = gym.make("CableRendezvous-v0", gusts="none")
    _, rewards, infos = run(env, [np.array([0, 0, -1], dtype=np.float32)] * 200)
    assert infos[-1]["termination_reason"] == "cable_too_short"
    # The failure penalty and the time cost of the rest of the time limit, besides the step's cost and shaping.
    weights = RewardWeights()
    remaining = (60.0 - infos[-1]["time"]) / TIME_SCALE
    before, after = (shaping_potential(*(np.array([2000.0, -1500.0]) - info["tip_position"]), weights.as_tuple())
                     for info in infos[-2:])
    cost = infos[-1]["cost_J"] - infos[-2]["cost_J"]
    assert rewards[-1] == pytest.approx(
        -cost + weights.gamma * after - before - weights.failure_penalty - remaining, rel=1e-9)
    assert remaining > 2.0


def _touchdown_start(offset):
    """A state whose tip is 2 m above the ground, `offset` m before the target, falling."""
    state = np.array([0.0, -500.0, 0.0, 0.0, 500.0, 65.0, -20.0, 0.0, 0.0, 0.0])
    tip = tip_position(state)
    state[0] += 2000.0 - offset - tip[0]
    state[1] += -1500.0 + 2.0 - tip[1]
    return state


@pytest.mark.parametrize("offset", [12.0, 40.0])
def test_miss_distance_is_measured_where_the_tip_crosses_the_ground(offset):
    env = gym.make("CableRendezvous-v0", gusts="none", capture_radius=5.0)
    start = _touchdown_start(offset)
    _, rewards, infos = run(env, [ZERO] * 5, options={"initial_state": start})
    assert infos[-1]["termination_reason"] == "touchdown"

    def ground(t, s):
        return tip_position(s)[1] + 1500.0

    ground.terminal = True
    reference = solve_ivp(lambda t, s: state_derivative(s, np.zeros(3)), (0, 1), start, events=ground,
                          rtol=1e-11, atol=1e-11)
    crossing = tip_position(reference.y_events[0][0])
    expected = abs(2000.0 - crossing[0])
    assert infos[-1]["miss_distance"] == pytest.approx(expected, abs=0.01)
    assert infos[-1]["is_success"] == (expected <= 5.0)


def test_rendezvous_is_a_success_with_the_bonus():
    env = gym.make("CableRendezvous-v0", gusts="none")
    start = _touchdown_start(0.0)
    # Aim so that the tip crosses the ground at the target: it moves about 65 m/s * t.
    speed = tip_velocity(start)
    start[0] -= speed[0] * 2.0 / -speed[1]
    _, rewards, infos = run(env, [ZERO] * 5, options={"initial_state": start})
    assert infos[-1]["is_success"] and infos[-1]["miss_distance"] < 1.0
    weights = RewardWeights()
    assert rewards[-1] > weights.success_bonus + weights.precision_bonus + weights.approach_bonus - 1.0


def test_step_reward_terms():
    weights = RewardWeights(cost_weight=2.0, shaping_weight=3.0, shaping_vertical_weight=2.0, gamma=0.5,
                            success_bonus=7.0, precision_bonus=4.0, precision_scale=10.0, approach_bonus=6.0,
                            approach_scale=100.0, failure_penalty=11.0, speed_bonus=8.0, speed_scale=20.0).as_tuple()
    graded = 4.0 * np.exp(-1.0) + 6.0 * np.exp(-0.1) + 8.0 * np.exp(-0.5)  # miss 10 m, speed 10 m/s
    assert shaping_potential(300.0, -200.0, weights) == pytest.approx(-3.0 * 0.5)  # sqrt(300^2 + 400^2) = 500 m
    assert step_reward(0.1, -2.0, -1.0, False, False, False, 0.0, 0.0, 1.0, weights) == pytest.approx(-0.2 - 0.5 + 2.0)
    assert terminal_reward(True, True, 10.0, 10.0, weights) == pytest.approx(7.0 + graded)
    assert terminal_reward(True, False, 10.0, 10.0, weights) == pytest.approx(graded)
    assert terminal_reward(False, False, 10.0, 10.0, weights) == -11.0
    # A touchdown: its terminal terms, no charge for the time left.
    assert step_reward(0.0, 0.0, 0.0, True, True, True, 10.0, 10.0, 3.0, weights) == pytest.approx(
        terminal_reward(True, True, 10.0, 10.0, weights))
    # Any other end: the penalty and the time cost of the time left to the limit.
    assert step_reward(0.0, 0.0, 0.0, True, False, False, 500.0, 0.0, 3.0, weights) == pytest.approx(-11.0 - 2.0 * 3.0)
    # The default weights leave the touchdown speed out (the fly-through task).
    default = RewardWeights().as_tuple()
    assert terminal_reward(True, True, 1.0, 80.0, default) == terminal_reward(True, True, 1.0, 0.0, default)


@pytest.mark.parametrize("gamma", [1.0, 0.99])
def test_shaping_telescopes_over_an_episode_at_its_discount(gamma):
    env = CableRendezvousEnv(gusts="none", cost_weight=0.0, shaping_weight=1.0, gamma=gamma, success_bonus=0.0,
                             precision_bonus=0.0, approach_bonus=0.0, failure_penalty=0.0)
    _, rewards, infos = run(env, [np.array([0.2, -0.5, 0.3], dtype=np.float32)] * 80)
    weights = env.config.reward_weights.as_tuple()

    def potential(info):
        return shaping_potential(*(np.array([2000.0, -1500.0]) - info["tip_position"]), weights)

    discounted = sum(gamma**k * r for k, r in enumerate(rewards))
    assert len(rewards) == 80
    assert discounted == pytest.approx(gamma ** len(rewards) * potential(infos[-1]) - potential(infos[0]), rel=1e-9)


def test_randomization_stays_in_its_documented_ranges():
    env = CableRendezvousEnv(randomize_target=True, randomize_initial_state=True, randomize_physics=True)
    masses, targets = [], []
    for seed in range(30):
        env.reset(seed=seed)
        scenario = env.scenario
        assert 1500 <= scenario.target[0] <= 2500 and scenario.target[1] == -1500
        assert 55 <= scenario.initial_state[5] <= 75 and 400 <= scenario.initial_state[4] <= 600
        assert np.all(np.abs(scenario.initial_state[2:4]) <= 0.1)
        assert 0.8 * 220.89 <= scenario.params.payload_mass <= 1.2 * 220.9
        masses.append(scenario.params.payload_mass)
        targets.append(scenario.target[0])
    assert np.std(masses) > 10 and np.std(targets) > 100


def test_render_rgb_array(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = gym.make("CableRendezvous-v0", render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    for _ in range(50):
        env.step(np.array([1, 0, 1], dtype=np.float32))
    later = env.render()
    assert first.shape == later.shape and first.shape[2] == 3 and first.dtype == np.uint8
    assert not np.array_equal(first, later)
    env.close()
    assert CableRendezvousEnv.metadata["render_fps"] == 10
    with pytest.raises(ValueError, match="render_mode"):
        CableRendezvousEnv(render_mode="ascii")
