"""NMPC re-planned on N links: the receding horizon on the chain's NLP, on the full observation."""
import gymnasium as gym
import numpy as np
import pytest

import towcable_env  # noqa: F401  (registers the envs)
from agents import fidelity, robustness
from baselines.chain_mpc import ChainNMPCPolicy
from checks import fly_episode


def test_the_three_link_nmpc_lands_through_random_gusts_without_a_failed_re_solve():
    """Seed 6000 of the reality-gap study on three links, where the two-link NMPC misreads the cable: the
    re-planned NMPC lands (miss 0.13 mm reached), every re-solve within its 50 iterations."""
    policy = ChainNMPCPolicy()
    info = fly_episode(policy, 6000, cable_links=3, observation="full", gusts="random")
    assert info["is_success"] and info["miss_distance"] < 1e-3
    statistics = policy.solve_statistics()
    assert statistics["solves"] >= 35 and statistics["failures"] == 0  # one a second over a 41 s flight


def test_the_chain_nmpc_refuses_what_it_cannot_fly():
    policy = ChainNMPCPolicy()
    assert repr(policy) == ("ChainNMPCPolicy(node_count=30, resolve_period=1, max_iterations=50, safety_margin=1, "
                            "min_horizon=0.5, control_period=0.1)")
    assert ChainNMPCPolicy.env_kwargs == {"observation": "full"}
    with pytest.raises(ValueError, match="full observation"):
        policy.predict(np.zeros(17, dtype=np.float32))
    env = gym.make("CableRendezvous-v0", cable_links=3, observation="full")
    observation, _ = env.reset(seed=0)
    for _ in range(3):
        observation, *_ = env.step(np.zeros(3, dtype=np.float32))
    with pytest.raises(ValueError, match="starts an episode at 0 s"):
        policy.predict(observation)
    with pytest.raises(ValueError, match="node_count"):
        ChainNMPCPolicy(node_count=2)


def test_the_chain_nmpc_is_a_study_row_paired_with_the_two_link_nmpc():
    label, policy = robustness.OPTIONAL_ROWS["chain-nmpc"]()
    assert isinstance(policy, ChainNMPCPolicy) and label == "NMPC (N-link model, N = 30, every 1 s)"
    assert fidelity.COUNTERPARTS[label] == "NMPC (N = 30, every 1 s)"
