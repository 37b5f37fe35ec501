"""The baselines re-planned on N links: the N-link optimum replayed and tracked on the full observation."""
import gymnasium as gym
import numpy as np
import pytest

import towcable_env  # noqa: F401  (registers the envs)
from baselines.chain_policies import ChainOptimumPolicy, ChainTracker, chain_optimum
from checks import fly_episode




def test_the_three_link_optimum_replayed_on_three_links_lands_on_the_target():
    info = fly_episode(ChainOptimumPolicy("open-loop"), 0, cable_links=3, observation="full", gusts="none")
    assert info["is_success"] and info["miss_distance"] < 0.03  # 8 mm reached (0.1 s holds of the optimum)
    info = fly_episode(ChainOptimumPolicy("lqr"), 0, cable_links=3, observation="full", gusts="none")
    assert info["is_success"] and info["miss_distance"] < 0.1  # 23 mm reached


def test_the_tracker_has_no_feedback_on_the_plan_and_corrects_a_deviation():
    solution = chain_optimum(3)
    tracker = ChainTracker(solution)
    at = np.array([0.0, 10.0, 20.0])
    states = solution.state_at(at)
    np.testing.assert_allclose(tracker.control(states, at), tracker.controls[[0, 100, 200]], atol=1e-12)
    pushed = states.copy()
    pushed[:, 1] -= 20.0  # the aircraft 20 m low: it is told to climb (u2 up)
    assert np.all(tracker.control(pushed, at)[:, 1] > tracker.controls[[0, 100, 200], 1])


def test_the_policy_reads_the_link_count_off_the_full_observation():
    policy = ChainOptimumPolicy("open-loop")
    assert repr(policy) == "ChainOptimumPolicy(kind='open-loop', control_period=0.1)"
    assert ChainOptimumPolicy.env_kwargs == {"observation": "full"}
    with pytest.raises(ValueError, match="full observation"):
        policy.predict(np.zeros(17, dtype=np.float32))
    with pytest.raises(ValueError, match="kind must be one of"):
        ChainOptimumPolicy("mpc")
    env = gym.make("CableRendezvous-v0", cable_links=3, observation="full")
    observation, _ = env.reset(seed=0)
    single, _ = policy.predict(observation)
    batch, _ = policy.predict(np.stack([observation, observation]))
    assert single.shape == (3,) and batch.shape == (2, 3) and np.array_equal(batch[0], single)
