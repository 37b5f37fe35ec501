"""The observation history: Gymnasium's frame stack over the observation and the last action, and its batch twin."""
import gymnasium as gym
import numpy as np
import pytest

import towcable_env  # noqa: F401
from towcable_env.wrappers import HistoryBuffer, LastActionObservation, observation_history


def test_the_history_holds_the_last_observations_each_with_the_action_that_led_to_it():
    env = observation_history(gym.make("CableRendezvous-v0"), length=4)
    assert env.observation_space.shape == (80,)
    history, _ = env.reset(seed=3)
    frames = history.reshape(4, 20)
    assert np.all(frames == frames[0]) and np.all(frames[:, 17:] == 0.0)  # padded with the first observation
    raw = []
    for action in ([0.5, -2.0, 0.1], [0.0, 0.3, -0.4], [1.5, 0.0, 0.0]):
        history, *_ = env.step(np.array(action, dtype=np.float32))
        raw.append(np.concatenate([env.unwrapped._batch.observations[0], np.clip(action, -1, 1)]))
    frames = history.reshape(4, 20)
    np.testing.assert_array_equal(frames[1:], np.array(raw, dtype=np.float32))  # oldest first
    np.testing.assert_array_equal(frames[3, 17:], [1.0, 0.0, 0.0])  # clipped as the env applies it
    assert env.observation_space.contains(history)


def test_the_batch_buffer_gives_the_wrappers_vectors_to_the_bit_through_new_episodes():
    length, rows, steps = 5, 3, 160
    rng = np.random.default_rng(0)
    singles = [observation_history(gym.make("CableRendezvous-v0", time_limit=6.0), length) for _ in range(rows)]
    raw = [LastActionObservation(gym.make("CableRendezvous-v0", time_limit=6.0)) for _ in range(rows)]
    buffer = HistoryBuffer(rows, length, 17)
    observations = []
    for i in range(rows):
        expected, _ = singles[i].reset(seed=10 + i)
        observation, _ = raw[i].reset(seed=10 + i)
        observations.append(observation[:17])
    buffer.start(range(rows), np.array(observations))
    ends = 0
    for _ in range(steps):
        actions = rng.uniform(-1.3, 1.3, (rows, 3)).astype(np.float32)
        for i in range(rows):
            expected, _, terminated, truncated, _ = singles[i].step(actions[i])
            observation, *_ = raw[i].step(actions[i])
            buffer.push([i], observation[None, :17], actions[i][None])
            np.testing.assert_array_equal(buffer.vectors([i])[0], expected)
            if terminated or truncated:
                ends += 1
                expected, _ = singles[i].reset()
                observation, _ = raw[i].reset()
                buffer.start([i], observation[None, :17])
                np.testing.assert_array_equal(buffer.vectors([i])[0], expected)
    assert ends >= rows  # the comparison went through new episodes (6 s episodes, 16 s flown)


def test_bad_history_arguments_raise():
    with pytest.raises(ValueError, match="history length must be an integer >= 1"):
        observation_history(gym.make("CableRendezvous-v0"), 0)
    buffer = HistoryBuffer(2, 3, 17)
    with pytest.raises(ValueError, match=r"observations must have shape \(2, 17\)"):
        buffer.start([0, 1], np.zeros((2, 16)))
    with pytest.raises(ValueError, match=r"actions must have shape \(1, 3\)"):
        buffer.push([0], np.zeros((1, 17)), np.zeros((1, 2)))
