import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.integrate import solve_ivp
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import towcable_env  # noqa: F401  (registers the ids)
from towcable_env.env import CableRendezvousEnv
from towcable_env.gusts import GustSchedule
from towcable_env.model import (
    ACCELERATION_SCALE, CONTROL_BOUNDS, INITIAL_STATE, TIME_SCALE, state_derivative, tip_position, tip_velocity,
)
from towcable_env.observation import observation_from_state, state_from_observation
from towcable_env.reward import RewardWeights, step_reward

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


def test_module_prefixed_id_works():
    env = gym.make("towcable_env:CableRendezvous-v0")
    assert env.spec.max_episode_steps == 600


def test_spaces():
    env = gym.make("CableRendezvous-v0")
    assert env.action_space == gym.spaces.Box(-1, 1, (3,), np.float32)
    assert env.observation_space.shape == (13,) and env.observation_space.dtype == np.float32
    observation, _ = env.reset(seed=0)
    np.testing.assert_allclose(observation, [0, 0, 0, 0, 0.5, 1, 0, 0, 0, 0, 2.0, -0.5, 0], atol=1e-7)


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


def test_paper_gusts_push_the_aircraft_and_show_in_info():
    env = gym.make("CableRendezvous-v0", gusts="paper")
    env.reset(seed=0)
    for _ in range(62):
        *_, info = env.step(ZERO)
    state = env.unwrapped.state
    wind = GustSchedule.paper().wind(6.2)
    np.testing.assert_allclose(info["wind"], wind)
    # The aircraft holds its air speed: ground speed = 65 m/s + wind.
    np.testing.assert_allclose(state[5:7], [65 + wind[0], wind[1]], atol=1e-9)


def test_time_limit_truncates_at_60_s():
    env = gym.make("CableRendezvous-v0", gusts="none")
    _, rewards, infos = run(env, [ZERO] * 700)
    assert len(rewards) == 600 and infos[-1]["time"] == pytest.approx(60.0)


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
    assert rewards[-1] < -10 + 1  # the crash penalty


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
    assert rewards[-1] > 9.0


def test_step_reward_terms():
    weights = RewardWeights(cost_weight=2.0, shaping_weight=3.0, success_bonus=7.0, miss_weight=5.0,
                            crash_penalty=11.0).as_tuple()
    assert step_reward(0.1, 1000.0, 900.0, False, False, False, 0.0, weights) == pytest.approx(-0.2 + 0.3)
    assert step_reward(0.0, 10.0, 0.0, True, True, False, 1.0, weights) == pytest.approx(0.03 + 7.0)
    assert step_reward(0.0, 0.0, 0.0, True, False, False, 200.0, weights) == pytest.approx(-1.0)
    assert step_reward(0.0, 0.0, 0.0, False, False, True, 1000.0, weights) == pytest.approx(-5.0 - 11.0)


def test_shaping_telescopes_over_an_episode():
    env = CableRendezvousEnv(gusts="none", cost_weight=0.0, shaping_weight=1.0, miss_weight=0.0, crash_penalty=0.0)
    _, rewards, infos = run(env, [np.array([0.2, -0.5, 0.3], dtype=np.float32)] * 80)
    assert rewards.sum() == pytest.approx((infos[0]["distance_to_target"] - infos[-1]["distance_to_target"]) / 1000)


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
