"""Shrinking-horizon NMPC (``baselines/mpc.py``) and the per-episode policy protocol (``baselines/episodic.py``)."""
import dataclasses
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import towcable_env  # noqa: F401
from baselines.mpc import NMPCPolicy
from baselines.solution import RendezvousSolution
from towcable_env import model
from towcable_env.vector_env import CableRendezvousVectorEnv


def _fly(policy, seed, **env_kwargs):
    env = gym.make("CableRendezvous-v0", **env_kwargs)
    observation, info = env.reset(seed=seed)
    actions = []
    while True:
        action, _ = policy.predict(observation)
        actions.append(action)
        observation, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return info, np.array(actions)


@pytest.fixture(scope="module")
def flown():
    policy = NMPCPolicy()
    info, actions = _fly(policy, 1001)
    return policy, info, actions


def test_nmpc_lands_on_the_target_through_random_gusts(flown):
    policy, info, _ = flown
    assert info["is_success"] and info["miss_distance"] < 0.01  # 0.4 mm reached
    statistics = policy.solve_statistics()
    assert statistics["failures"] == 0 and statistics["solves"] >= 35  # one a second, about 40 s


def test_batched_episodes_with_state_ids_fly_as_single_episodes(flown):
    """Two episodes in one vector env, the controller ids passed back and forth as SB3 does."""
    _, _, single_actions = flown
    policy = NMPCPolicy()
    envs = CableRendezvousVectorEnv(num_envs=2)
    observations, _ = envs.reset(seed=[1001, 1002])
    state, start = None, np.ones(2, dtype=bool)
    for step in range(30):
        actions, state = policy.predict(observations, state=state, episode_start=start)
        start[:] = False
        np.testing.assert_allclose(actions[0], single_actions[step], atol=1e-6)
        observations, *_ = envs.step(actions)
    assert len(policy.controllers) == 2


def test_a_new_episode_starts_a_new_controller():
    policy = NMPCPolicy()
    env = gym.make("CableRendezvous-v0", gusts="none")
    observation, _ = env.reset(seed=0)
    _, first = policy.predict(observation)
    observation, *_ = env.step(env.action_space.sample())
    _, same = policy.predict(observation)
    observation, _ = env.reset(seed=1)  # time goes back to 0: a new episode
    _, new = policy.predict(observation)
    assert first[0] == same[0] != new[0]


def test_a_re_solve_past_its_budget_keeps_the_plan_and_is_counted():
    policy = NMPCPolicy(max_iterations=1)  # no warm re-solve converges in one IPOPT iteration
    info, _ = _fly(policy, 1001, time_limit=12.0)
    statistics = policy.solve_statistics()
    assert statistics["timeouts"] == statistics["failures"] > 5
    assert info["termination_reason"] == "time_limit"  # flew the first plan on


def test_the_re_solve_budget_is_iterations_so_that_no_machine_or_load_moves_an_episode():
    """With IPOPT's max_wall_time, and still with max_cpu_time, study episodes flown on a loaded machine ended
    elsewhere (baselines.solver_defaults): both receding-horizon controllers bound a re-solve by IPOPT
    iterations, and by no time limit."""
    from baselines.adaptive_mpc import AdaptiveNMPCPolicy

    for policy in (NMPCPolicy(max_iterations=40), AdaptiveNMPCPolicy(max_iterations=40)):
        assert policy.problem.ipopt_options == {"max_iter": 40}
    for policy in (NMPCPolicy(), AdaptiveNMPCPolicy()):
        assert policy.problem.ipopt_options == {"max_iter": 50}


@pytest.mark.parametrize("arguments, message", [
    ({"resolve_period": 0.0}, "resolve_period"), ({"max_iterations": 0}, "max_iterations"),
    ({"max_iterations": 2.5}, "max_iterations"),
    ({"min_horizon": float("nan")}, "min_horizon"), ({"node_count": 2}, "node_count"),
])
def test_nmpc_rejects_bad_arguments(arguments, message):
    with pytest.raises(ValueError, match=message):
        NMPCPolicy(**arguments)


def test_predict_rejects_mismatched_state():
    policy = NMPCPolicy()
    with pytest.raises(ValueError, match="one controller id per observation"):
        policy.predict(np.zeros((2, 17), dtype=np.float32), state=np.array([0]))


SHIPPED_SOFT_OPTIMUM = Path(__file__).resolve().parents[1] / "agents" / "trained" / "solution_soft5.npz"


@pytest.fixture(scope="module")
def soft_nominal():
    return RendezvousSolution.load(SHIPPED_SOFT_OPTIMUM)


def test_nmpc_takes_a_nominal_of_its_own_problem(soft_nominal):
    policy = NMPCPolicy(touchdown="soft", max_touchdown_speed=5.0, nominal=soft_nominal)
    assert policy.nominal is soft_nominal


@pytest.mark.parametrize("arguments, nominal_changes, message", [
    ({"max_touchdown_speed": 10.0}, {}, r"speed bound of 4\.5 m/s, this NMPC's plans to 9\.5 m/s"),
    ({"max_touchdown_speed": math.inf}, {}, r"speed bound of 4\.5 m/s, this NMPC's plans to inf m/s"),
    ({"max_touchdown_speed": 5.0}, {"max_touchdown_speed": math.inf}, r"speed bound of inf m/s"),
    ({"max_touchdown_speed": 5.0}, {"constraints": "paper"}, "nominal's constraints are 'paper'"),
    ({"max_touchdown_speed": 5.0}, {"params": dataclasses.replace(model.DEFAULT_PARAMS, lower_link_length=450.0)},
     "nominal's params are .*lower_link_length=450"),
])
def test_nmpc_refuses_a_nominal_of_another_problem(soft_nominal, arguments, nominal_changes, message):
    nominal = dataclasses.replace(soft_nominal, **nominal_changes)
    with pytest.raises(ValueError, match=message):
        NMPCPolicy(touchdown="soft", nominal=nominal, **arguments)
