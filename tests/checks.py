"""Checks shared by several test modules (imported by name: pytest puts tests/ on the path)."""
import gymnasium as gym
import numpy as np

import towcable_env  # noqa: F401  (registers the envs)


def fly_episode(policy, seed: int, env_id: str = "CableRendezvous-v0", *, tell_scenario: bool = False,
                **env_kwargs) -> dict:
    """One episode of ``env_id`` (made with ``env_kwargs``, reset with ``seed``) flown by ``policy.predict`` on
    single observations (``tell_scenario``: with ``scenarios=`` the env's scenario, as the runner tells a
    privileged policy); its last ``info``."""
    env = gym.make(env_id, **env_kwargs)
    observation, info = env.reset(seed=seed)
    told = {"scenarios": env.unwrapped.scenario} if tell_scenario else {}
    while True:
        action, _ = policy.predict(observation, **told)
        observation, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return info


def central_difference_jacobian(function, z, relative_step: float = 1e-6) -> np.ndarray:
    """The Jacobian of ``function`` (a vector of ``z``) at ``z`` by central differences, each step
    ``relative_step * max(1, |z_j|)``."""
    z = np.asarray(z, dtype=float)
    columns = []
    for j in range(z.size):
        h = relative_step * max(1.0, abs(z[j]))
        plus, minus = z.copy(), z.copy()
        plus[j] += h
        minus[j] -= h
        columns.append((np.asarray(function(plus)) - np.asarray(function(minus))) / (2.0 * h))
    return np.stack(columns, axis=-1)


def assert_vector_env_follows_single_envs(envs, singles, actions, seed: int) -> int:
    """Vector sub-environment ``i`` equals single env ``i`` reset with ``seed + i`` (NEXT_STEP autoreset) under
    ``actions`` (steps, n, 3): observations, rewards, ends and infos, exactly; returns how many episodes ended."""
    vector_observation, _ = envs.reset(seed=seed)
    done = [False] * len(singles)
    for i, env in enumerate(singles):
        observation, _ = env.reset(seed=seed + i)
        np.testing.assert_array_equal(vector_observation[i], observation)
    ends = 0
    for step_actions in actions:
        vector_observation, rewards, terminated, truncated, infos = envs.step(step_actions)
        for i, env in enumerate(singles):
            if done[i]:
                observation, info = env.reset()
                reward, term, trunc = 0.0, False, False
            else:
                observation, reward, term, trunc, info = env.step(step_actions[i])
            done[i] = term or trunc
            ends += done[i]
            np.testing.assert_array_equal(vector_observation[i], observation)
            assert rewards[i] == reward and terminated[i] == term and truncated[i] == trunc
            assert infos["cost_J"][i] == info["cost_J"] and infos["is_success"][i] == info["is_success"]
            assert infos["termination_reason"][i] == info["termination_reason"]
            np.testing.assert_array_equal(infos["wind"][i], info["wind"])
            np.testing.assert_array_equal(infos["tip_position"][i], info["tip_position"])
            if "miss_distance" in info:
                assert infos["_miss_distance"][i] and infos["miss_distance"][i] == info["miss_distance"]
    return ends


#: The env block of a tiny SAC run (with sac.yml's keys): 2 envs, 5-s episodes, an update every 4 steps from the first.
TINY_SAC_BLOCK = {"n_envs": 2, "learning_starts": 0, "batch_size": 32, "buffer_size": 1000, "train_freq": 4,
                  "gradient_steps": 1, "env_kwargs": {"time_limit": 5.0}, "policy_kwargs": "dict(net_arch=[32, 32])"}
#: The towcable section of a tiny fine-tuning run: no evaluation or checkpoints, RLPD's sampling, and demonstrations
#: of two expert (LQR) episodes fitted for one epoch.
TINY_FINE_TUNING = {"eval_freq": 0, "checkpoint_freq": 0, "actor_warmup_steps": 0, "demonstration_fraction": 0.5,
                    "demonstrations": {"episodes": 2, "dagger_rounds": 0, "epochs": 1, "batch_size": 256}}


def tiny_sac_file(path, **towcable) -> tuple[dict, dict]:
    """Write a tiny SAC fine-tuning file of CableRendezvous-v0 to ``path``: sac.yml's block with
    :data:`TINY_SAC_BLOCK`, and :data:`TINY_FINE_TUNING` updated with ``towcable``; returns (block, section)."""
    import yaml

    from agents.train import load_hyperparams

    block = {**load_hyperparams("agents/hyperparams/sac.yml"), **TINY_SAC_BLOCK}
    section = {**TINY_FINE_TUNING, **towcable}
    path.write_text(yaml.safe_dump({"CableRendezvous-v0": block, "towcable": section}))
    return block, section
