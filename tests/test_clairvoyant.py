"""The clairvoyant optimum of one episode (``baselines/clairvoyant.py``) and the public scenarios."""
import gymnasium as gym
import numpy as np
import pytest

import towcable_env  # noqa: F401
from baselines.clairvoyant import clairvoyant_costs, clairvoyant_optimum
from baselines.scenario_policies import ScenarioPolicy
from towcable_env.vector_env import CableRendezvousVectorEnv

SEED = 1003  # one gust (0.5 s of solving)


def _fly(policy, seed, **env_kwargs):
    env = gym.make("CableRendezvous-v0", **env_kwargs)
    observation, info = env.reset(seed=seed)
    while True:
        action, _ = policy.predict(observation)
        observation, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return info


@pytest.fixture(scope="module")
def scenario():
    env = gym.make("CableRendezvous-v0")
    env.reset(seed=SEED)
    return env.unwrapped.scenario


def test_vector_env_exposes_the_single_envs_scenarios(scenario):
    envs = CableRendezvousVectorEnv(num_envs=2)
    envs.reset(seed=[SEED, SEED + 1])
    first = envs.scenarios[0]
    assert first.gusts == scenario.gusts and first.params == scenario.params
    np.testing.assert_array_equal(first.initial_state, scenario.initial_state)
    np.testing.assert_array_equal(first.target, scenario.target)


def test_clairvoyant_replay_touches_down_on_the_target(scenario):
    best = clairvoyant_optimum(scenario)
    assert best.wind == scenario.gusts and len(best.segment_starts) > 1
    info = _fly(best.as_policy(), SEED)
    # 0.014 m reached; with docs/model.md's exact floors (no safety margin) the replay may fail the pull-out check.
    assert info["termination_reason"] == "touchdown" and info["miss_distance"] < 0.05


def test_clairvoyant_cost_is_mesh_converged(scenario):
    coarse = clairvoyant_optimum(scenario, cache=False)
    fine = clairvoyant_optimum(scenario, node_count=135, cache=False)
    assert abs(fine.cost - coarse.cost) < 1e-6  # 90 -> 135 nodes: 7e-8 reached (the bar: 1e-4)


def test_clairvoyant_cost_is_below_the_trackers(scenario):
    best = clairvoyant_optimum(scenario)
    info = _fly(ScenarioPolicy("lqr"), SEED)
    assert info["is_success"] and 0.0 < info["cost_J"] - best.cost < 0.03  # 0.0074 reached


def test_clairvoyant_costs_reads_the_kept_optimum_back(scenario):
    (entry,) = clairvoyant_costs([scenario], processes=1, progress=False)
    assert entry["cost"] == clairvoyant_optimum(scenario).cost and entry["status"] == "Solve_Succeeded"


def test_clairvoyant_rejects_what_is_not_a_scenario():
    with pytest.raises(ValueError, match="Scenario"):
        clairvoyant_optimum({"gusts": "paper"})
    with pytest.raises(ValueError, match="node_count"):
        clairvoyant_optimum(_any_scenario(), node_count=2)


def _any_scenario():
    env = gym.make("CableRendezvous-v0")
    env.reset(seed=0)
    return env.unwrapped.scenario


def test_scenario_policy_flies_a_random_target_and_start():
    info = _fly(ScenarioPolicy("lqr"), 2001, randomize_target=True, randomize_initial_state=True, gusts="none")
    assert info["is_success"] and info["miss_distance"] < 0.05
