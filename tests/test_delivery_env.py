"""CableDelivery-v0 and the touchdown-speed limit: the speed where the tip crosses the ground."""
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.integrate import solve_ivp

import towcable_env  # noqa: F401  (registers the ids)
from towcable_env.model import state_derivative, tip_position, tip_velocity

ZERO = np.zeros(3, dtype=np.float32)


def _falling_start(theta2d):
    """The tip 3 m above the ground, 2000 m ahead of the origin, falling; the lower link turning at ``theta2d``."""
    state = np.array([0.0, -600.0, 0.2, 0.3, 300.0, 40.0, -15.0, -0.02, theta2d, -3.0])
    tip = tip_position(state)
    state[0] += 2000.0 - tip[0]
    state[1] += -1500.0 + 3.0 - tip[1]
    return state


def _reference_crossing(start, instant=False):
    """The tip's ground-frame velocity where its path meets the ground (or the instant, ``instant``), by
    solve_ivp's event at rtol 1e-11."""

    def ground(t, s):
        return tip_position(s)[1] + 1500.0

    ground.terminal = True
    result = solve_ivp(lambda t, s: state_derivative(s, np.zeros(3)), (0, 2), start, events=ground, rtol=1e-11,
                       atol=1e-11)
    return result.t_events[0][0] if instant else tip_velocity(result.y_events[0][0])


def _touch_down(env, start):
    env.reset(seed=0, options={"initial_state": start, "target": [tip_position(start)[0], -1500.0]})
    for _ in range(20):
        _, reward, terminated, _, info = env.step(ZERO)
        if terminated:
            return reward, info
    raise AssertionError("no touchdown")


@pytest.mark.parametrize("theta2d", [0.0, 0.08])
def test_touchdown_speed_is_the_tips_speed_at_the_crossing(theta2d):
    start = _falling_start(theta2d)
    expected = float(np.linalg.norm(_reference_crossing(start)))
    _, info = _touch_down(gym.make("CableRendezvous-v0", gusts="none", capture_radius=100.0), start)
    assert info["termination_reason"] == "touchdown"
    assert info["touchdown_speed"] == pytest.approx(expected, abs=3e-4)  # reached 7e-5 m/s
    # A limit just above the speed lets the touchdown succeed, one just below fails it.
    for limit, success in ((expected + 1e-3, True), (expected - 1e-3, False)):
        env = gym.make("CableRendezvous-v0", gusts="none", capture_radius=100.0, max_touchdown_speed=limit)
        _, info = _touch_down(env, start)
        assert info["is_success"] is success, (limit, info)


@pytest.mark.parametrize("theta2d", [0.0, 0.08])
def test_touchdown_time_is_the_instant_of_the_crossing(theta2d):
    """``info["touchdown_time"]``: where the Hermite interpolant meets the ground, inside the last step,
    against solve_ivp's event; ``info["time"]`` stays the step's end. Single and vector env agree."""
    start = _falling_start(theta2d)
    expected = _reference_crossing(start, instant=True)
    _, info = _touch_down(gym.make("CableRendezvous-v0", gusts="none", capture_radius=100.0), start)
    assert info["touchdown_time"] == pytest.approx(expected, abs=1e-5)  # reached 2e-7 s
    assert info["time"] - 0.1 < info["touchdown_time"] < info["time"]
    envs = gym.make_vec("CableRendezvous-v0", num_envs=1, vectorization_mode="vector_entry_point", gusts="none",
                        capture_radius=100.0)
    envs.reset(seed=0, options={"initial_state": start, "target": [tip_position(start)[0], -1500.0]})
    for _ in range(20):
        _, _, terminated, _, infos = envs.step(ZERO[None])
        if terminated[0]:
            break
    assert infos["_touchdown_time"][0] and infos["touchdown_time"][0] == info["touchdown_time"]


def test_the_two_starts_touch_down_at_different_speeds():
    # The test above would pass for a speed that ignored the link rates; these differ by tens of m/s.
    speeds = [np.linalg.norm(_reference_crossing(_falling_start(rate))) for rate in (0.0, 0.08)]
    assert abs(speeds[0] - speeds[1]) > 10.0


@pytest.mark.parametrize("theta2d", [0.0, 0.08])
def test_delivery_adds_the_graded_touchdown_speed_to_the_last_reward(theta2d):
    start = _falling_start(theta2d)
    speed = float(np.linalg.norm(_reference_crossing(start)))
    limit = math.ceil(speed) + 1.0  # within the limit: both succeed, only the grading differs
    delivery = gym.make("CableDelivery-v0", gusts="none", capture_radius=100.0, max_touchdown_speed=limit)
    rendezvous = gym.make("CableRendezvous-v0", gusts="none", capture_radius=100.0)
    (delivered, info), (flown, _) = _touch_down(delivery, start), _touch_down(rendezvous, start)
    assert info["is_success"]
    assert delivered - flown == pytest.approx(10.0 * math.exp(-info["touchdown_speed"] / 20.0), rel=1e-9)
    assert delivered - flown == pytest.approx(10.0 * math.exp(-speed / 20.0), abs=2e-4)


def test_delivery_env_defaults_and_checkers():
    env = gym.make("CableDelivery-v0")
    assert env.unwrapped.config.max_touchdown_speed == 5.0
    assert env.unwrapped.config.reward_weights.speed_bonus == 10.0
    check_env(env.unwrapped, skip_render_check=True)
    envs = gym.make_vec("CableDelivery-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert envs.unwrapped.config.max_touchdown_speed == 5.0 and envs.unwrapped.config.time_limit == 90.0


def test_vector_env_reports_the_touchdown_speed_where_a_row_touched_down():
    start = _falling_start(0.08)
    envs = gym.make_vec("CableRendezvous-v0", num_envs=2, vectorization_mode="vector_entry_point", gusts="none")
    envs.reset(seed=0, options={"initial_state": start})
    single = gym.make("CableRendezvous-v0", gusts="none")
    _, info = _touch_down(single, start)
    for _ in range(20):
        _, _, terminated, _, infos = envs.step(np.zeros((2, 3)))
        if terminated.any():
            break
    assert infos["_touchdown_speed"].all()
    np.testing.assert_allclose(infos["touchdown_speed"], info["touchdown_speed"], rtol=1e-12)


@pytest.mark.parametrize("limit", [-1.0, 0.0, float("nan"), float("inf"), "5", True])
def test_bad_touchdown_speed_limits_raise(limit):
    with pytest.raises(ValueError, match="max_touchdown_speed"):
        gym.make("CableRendezvous-v0", max_touchdown_speed=limit)
    with pytest.raises(ValueError, match="max_touchdown_speed"):
        gym.make("CableDelivery-v0", max_touchdown_speed=limit)


def test_delivery_without_a_limit_raises():
    with pytest.raises(ValueError, match="CableDelivery-v0 needs a max_touchdown_speed"):
        gym.make("CableDelivery-v0", max_touchdown_speed=None)
    with pytest.raises(ValueError, match="speed_scale"):
        gym.make("CableDelivery-v0", speed_scale=0.0)
