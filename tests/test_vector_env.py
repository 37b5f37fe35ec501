import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import towcable_env  # noqa: F401
from towcable_env.env import CableRendezvousEnv
from towcable_env.vector_env import CableRendezvousVectorEnv
from checks import assert_vector_env_follows_single_envs

KWARGS = dict(randomize_target=True, randomize_initial_state=True, randomize_physics=True)


def make_vec(num_envs, **kwargs):
    return gym.make_vec("CableRendezvous-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)


def test_make_vec_builds_the_native_vector_env():
    envs = make_vec(8)
    assert isinstance(envs.unwrapped, CableRendezvousVectorEnv)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert envs.observation_space.shape == (8, 17) and envs.action_space.shape == (8, 3)
    assert envs.unwrapped.config.time_limit == 60.0


def test_vector_sub_envs_follow_single_envs_exactly_through_autoresets():
    """N vector sub-environments = N single environments with seeds seed + i, NEXT_STEP autoreset."""
    num_envs, steps, seed = 5, 260, 11
    rng = np.random.default_rng(0)
    # Dive and reel: episodes end at different times, then autoreset.
    actions = np.clip(rng.normal([0.0, -0.6, 0.4], 0.5, (steps, num_envs, 3)), -1, 1).astype(np.float32)
    envs = make_vec(num_envs, time_limit=12.0, **KWARGS)
    singles = [gym.make("CableRendezvous-v0", time_limit=12.0, **KWARGS) for _ in range(num_envs)]

    ends = assert_vector_env_follows_single_envs(envs, singles, actions, seed)
    assert ends >= 2 * num_envs  # the comparison went through autoresets


def _assert_same_infos(native, sync):
    assert set(native) == set(sync)
    for key in sync:
        assert native[key].dtype == sync[key].dtype, key
        np.testing.assert_array_equal(native[key], sync[key], err_msg=key)


def test_native_vector_env_equals_sync_vector_env_with_reset_options():
    """Observations, rewards, flags and infos of the native env = SyncVectorEnv's, through autoresets.

    The reset options apply to the first episodes only (SyncVectorEnv's autoreset calls
    ``reset()`` without them); the time limit ends episodes as ``terminated``.
    """
    num_envs, seed, kwargs = 4, 3, dict(time_limit=3.0, **KWARGS)
    options = {"gusts": "paper", "target": [1800.0, -1500.0]}
    native = make_vec(num_envs, **kwargs)
    sync = gym.make_vec("CableRendezvous-v0", num_envs=num_envs, vectorization_mode="sync", **kwargs)
    native_observation, native_info = native.reset(seed=seed, options=options)
    sync_observation, sync_info = sync.reset(seed=seed, options=options)
    np.testing.assert_array_equal(native_observation, sync_observation)
    _assert_same_infos(native_info, sync_info)
    rng = np.random.default_rng(2)
    ends, targets = 0, set()
    for _ in range(200):
        # Dives, reel-outs and level flight: episodes end by touchdown, crash and the time limit.
        actions = np.clip(rng.normal([0.0, -0.5, 0.5], 0.8, (num_envs, 3)), -1, 1).astype(np.float32)
        native_step, sync_step = native.step(actions), sync.step(actions)
        for native_part, sync_part in zip(native_step[:4], sync_step[:4]):
            assert native_part.dtype == sync_part.dtype
            np.testing.assert_array_equal(native_part, sync_part)
        _assert_same_infos(native_step[4], sync_step[4])
        ends += int((native_step[2] | native_step[3]).sum())
        targets.update(float(env.unwrapped.scenario.target[0]) for env in sync.envs)
    assert ends >= 10
    assert len(targets) > 1  # the autoresets drew new targets instead of re-applying the reset's


def test_vector_actions_are_validated():
    envs = make_vec(3)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3, 3\)"):
        envs.step(np.zeros((2, 3)))
    bad = np.zeros((3, 3))
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        envs.step(bad)


def test_vector_arguments_are_validated():
    with pytest.raises(ValueError, match="unknown keyword"):
        make_vec(2, gust="paper")
    with pytest.raises(ValueError, match="num_envs"):
        CableRendezvousVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="seed"):
        make_vec(2).reset(seed=[1, 2, 3])


def test_reset_options_apply_to_every_sub_env():
    envs = make_vec(3)
    observations, _ = envs.reset(seed=0, options={"gusts": "paper", "target": [2500.0, -1500.0]})
    single = CableRendezvousEnv()
    expected, _ = single.reset(seed=0, options={"gusts": "paper", "target": [2500.0, -1500.0]})
    for row in observations:
        np.testing.assert_array_equal(row, expected)


def test_vector_render_rgb_array(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    envs = make_vec(2, render_mode="rgb_array")
    envs.reset(seed=0)
    frame = envs.render()
    assert frame.ndim == 3 and frame.dtype == np.uint8
    envs.close()


def test_reset_rows_starts_the_next_episode_of_those_rows_now():
    """Same-step reset for SB3: the rows draw the scenario the NEXT_STEP autoreset would have."""
    envs = make_vec(3, **KWARGS).unwrapped
    twin = make_vec(3, **KWARGS).unwrapped
    envs.reset(seed=4)
    twin.reset(seed=4)
    observations, infos = envs.reset_rows([1])
    twin_observations, _ = twin.reset(seed=[None, None, None])  # continues each generator's stream
    np.testing.assert_array_equal(observations[1], twin_observations[1])
    assert infos["time"][1] == 0.0
    with pytest.raises(ValueError, match="rows"):
        envs.reset_rows([3])


#: Every id towcable_env registers (each with a native vector entry point).
TOWCABLE_IDS = [env_id for env_id, spec in gym.registry.items()
                if isinstance(spec.entry_point, str) and spec.entry_point.startswith("towcable_env.")]


@pytest.mark.parametrize("env_id", TOWCABLE_IDS)
def test_max_episode_steps_truncates_the_vector_env_as_time_limit_the_single_env(env_id):
    """``gym.make_vec(..., max_episode_steps=N)`` truncates at the N-th step, as ``gym.make``'s TimeLimit does."""
    num_envs, limit, seed = 2, 4, 3
    envs = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", max_episode_steps=limit)
    singles = [gym.make(env_id, max_episode_steps=limit) for _ in range(num_envs)]
    assert envs.unwrapped.max_episode_steps == limit
    vector_observation, _ = envs.reset(seed=seed)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(vector_observation[i], env.reset(seed=seed + i)[0])
    actions = np.zeros((num_envs, 3), dtype=np.float32)
    single_done, truncations = [False] * num_envs, []
    for _ in range(2 * limit + 1):  # two episodes and the autoreset step between them
        vector_observation, rewards, terminated, truncated, _ = envs.step(actions)
        truncations.append(truncated.copy())
        for i, env in enumerate(singles):
            if single_done[i]:
                observation, reward, term, trunc = env.reset()[0], 0.0, False, False
            else:
                observation, reward, term, trunc, _ = env.step(actions[i])
            single_done[i] = term or trunc
            np.testing.assert_array_equal(vector_observation[i], observation)
            assert (rewards[i], terminated[i], truncated[i]) == (reward, term, trunc)
    truncated_at = [step for step, row in enumerate(truncations, start=1) if row.all()]
    assert truncated_at == [limit, 2 * limit + 1]  # the N-th step of each episode (the reset step between: none)
    assert not np.any(truncations[limit])  # the autoreset step
    envs.close()


def test_no_max_episode_steps_is_no_step_limit_and_bad_ones_are_rejected():
    envs = make_vec(2)
    assert envs.unwrapped.max_episode_steps is None
    envs.reset(seed=0)
    assert not any(envs.step(np.zeros((2, 3), dtype=np.float32))[3].any() for _ in range(5))
    for bad in (0, -3, 2.5, True, "10"):
        with pytest.raises(ValueError, match=rf"max_episode_steps must be an integer >= 1 or None.*{bad!r}"):
            CableRendezvousVectorEnv(num_envs=2, max_episode_steps=bad)
