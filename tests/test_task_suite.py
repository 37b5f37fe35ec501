"""The task suite's environments: the rendezvous from any start, and from any start in a wrong model and rough air."""
from collections import Counter

import gymnasium as gym
import numpy as np
import pytest

import towcable_env
from towcable_env import ANY_START_ENV_ID, ROBUST_ENV_ID, ROBUST_TURBULENCE
from towcable_env.scenario import INITIAL_STATE_RANGES, TARGET_RANGES
from towcable_env.turbulence import dryden_parameters


def test_the_any_start_task_draws_the_target_and_the_start():
    env = gym.make(ANY_START_ENV_ID)
    starts = []
    for seed in range(20):
        env.reset(seed=seed)
        scenario = env.unwrapped.scenario
        starts.append((scenario.target[0], *scenario.initial_state[[2, 3, 4, 5]]))
        assert scenario.turbulence is None and scenario.params == towcable_env.CableParams()
    starts = np.array(starts)
    for column, (low, high) in zip(starts.T, (TARGET_RANGES["x"], INITIAL_STATE_RANGES["theta"],
                                              INITIAL_STATE_RANGES["theta"], INITIAL_STATE_RANGES["length"],
                                              INITIAL_STATE_RANGES["speed"])):
        assert low <= column.min() < column.max() <= high
        assert column.max() - column.min() > 0.5 * (high - low)  # spread over the range, 20 draws


def test_the_robust_task_draws_the_air_per_episode_from_its_levels():
    env = gym.make(ROBUST_ENV_ID)
    levels, masses = Counter(), set()
    for seed in range(60):
        env.reset(seed=seed)
        scenario = env.unwrapped.scenario
        levels[scenario.turbulence_level] += 1
        masses.add(scenario.params.payload_mass)
        if scenario.turbulence_level is None:
            assert scenario.turbulence is None
        else:  # the level's own parameters, at the start's altitude and airspeed
            speed = float(np.hypot(*scenario.initial_state[5:7]))
            assert scenario.turbulence.parameters == dryden_parameters(1500.0, scenario.turbulence_level, speed)
    assert set(levels) == {None, "light", "moderate"} and ROBUST_TURBULENCE == ("none", "light", "moderate")
    assert min(levels.values()) >= 10  # uniform: 20 expected of each in 60
    assert len(masses) == 60  # the physics randomized


def test_a_drawn_level_comes_after_the_other_draws_and_single_and_vector_envs_agree():
    """The level is drawn after the physics: a seed gives the robust task the any-start task's gusts, target and
    start plus the physics randomization's parameters; the vector env's sub-env i is the single env at seed + i."""
    robust, physical = gym.make(ROBUST_ENV_ID), gym.make(ANY_START_ENV_ID, randomize_physics=True)
    envs = gym.make_vec(ROBUST_ENV_ID, num_envs=6, vectorization_mode="vector_entry_point")
    observations, _ = envs.reset(seed=40)
    for i in range(6):
        observation, _ = robust.reset(seed=40 + i)
        physical.reset(seed=40 + i)
        ours, theirs, vector = robust.unwrapped.scenario, physical.unwrapped.scenario, envs.unwrapped.scenarios[i]
        assert ours.gusts == theirs.gusts and ours.params == theirs.params
        np.testing.assert_array_equal(ours.initial_state, theirs.initial_state)
        assert vector.turbulence_level == ours.turbulence_level
        np.testing.assert_array_equal(observations[i], observation)
        if ours.turbulence is not None:
            np.testing.assert_array_equal(vector.turbulence.knots, ours.turbulence.knots)
    actions = np.tile([0.1, -0.3, 0.2], (6, 1))
    for _ in range(30):
        observations, *_ = envs.step(actions)
    for i in range(6):
        robust.reset(seed=40 + i)
        for _ in range(30):
            observation, *_ = robust.step(actions[i])
        np.testing.assert_array_equal(observations[i], observation)


def test_a_list_of_choices_holds_levels_dicts_and_calm_air():
    env = gym.make("CableRendezvous-v0", turbulence=[None, {"level": "light", "knot_spacing": 0.125}])
    spacings = set()
    for seed in range(12):
        env.reset(seed=seed)
        turbulence = env.unwrapped.scenario.turbulence
        spacings.add(None if turbulence is None else turbulence.spacing)
        for _ in range(5):
            env.step(np.zeros(3))
    assert spacings == {None, 0.125}  # the finer choice's knots fit the batch's table


@pytest.mark.parametrize("turbulence, match", [
    ([], "at least one"),
    (["light", "hurricane"], "turbulence level must be one of"),
    (("moderate", {"sigma": 1.0}), "unknown keys"),
])
def test_bad_turbulence_choices_raise(turbulence, match):
    with pytest.raises(ValueError, match=match):
        gym.make("CableRendezvous-v0", turbulence=turbulence)
