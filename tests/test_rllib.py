"""RLlib (``agents/rllib.py``): the plain id in Ray's workers and the project's episode metrics.

Ray pins its own Gymnasium, so this file runs in an environment of its own (``.ci/run``
installs ``.[rllib]`` beside the main one); where Ray is not installed, ``conftest.py``
does not collect it.
"""
import math

import ray
from ray.rllib.algorithms.ppo import PPOConfig

from agents.rllib import ENV_ID, TowcableMetrics, register


def _warm_kernel_cache() -> None:
    """Compile the env's kernels here, into the disk cache, before Ray's workers start: each would
    otherwise compile them itself (15-30 s apiece, longer on a busy machine)."""
    import gymnasium as gym
    import numpy as np

    import towcable_env  # noqa: F401  (registers the ids)

    envs = gym.make_vec(ENV_ID, num_envs=1, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    envs.step(np.zeros((1, 3)))


def _one_iteration(environment: str, batch: int, **env_runners) -> dict:
    """One PPO iteration on 5-s episodes; its ``env_runners`` results."""
    _warm_kernel_cache()
    ray.init(num_cpus=3, include_dashboard=False, log_to_driver=False)
    try:
        # sample_timeout_s: RLlib's 60 s default ran out on a loaded 2-core machine (no samples, no result).
        config = (PPOConfig().environment(environment, env_config={"time_limit": 5.0})
                  .env_runners(sample_timeout_s=600.0, **env_runners)
                  .training(train_batch_size_per_learner=batch, minibatch_size=batch // 4, num_epochs=1)
                  .callbacks(TowcableMetrics))
        algorithm = config.build_algo()
        result = algorithm.train()
        algorithm.stop()
    finally:
        ray.shutdown()
    return result["env_runners"]


def test_one_ppo_iteration_with_two_env_runners_reports_the_metrics():
    register()
    runners = _one_iteration(ENV_ID, 400, num_env_runners=2, num_envs_per_env_runner=1)
    assert runners["num_env_steps_sampled"] >= 400
    # 5-s episodes end at the time limit: no touchdown, no success, a cost J of 5 s worth at least.
    assert runners["towcable/is_success"] == 0.0
    assert runners["towcable/cost_J"] >= 5.0 / 15.4 and math.isfinite(runners["towcable/miss_distance"])


def test_env_runners_step_the_native_vector_env():
    runners = _one_iteration(f"towcable_env:{ENV_ID}", 800, num_env_runners=1, num_envs_per_env_runner=8,
                             gym_env_vectorize_mode="vector_entry_point")
    assert runners["num_env_steps_sampled"] >= 800
    assert runners["towcable/is_success"] == 0.0  # 5-s episodes: no touchdown
