"""PPO on CableRendezvous-v0 with RLlib: two env runners on the native vector env, the project's metrics.

    pip install -e ".[rllib]"            # Ray pins its own Gymnasium: a separate environment is simplest
    python examples/rllib_ppo.py [--iterations 3] [--env-runners 2] [--envs-per-runner 16] [--single]

Each env runner steps ``--envs-per-runner`` episodes in one native vector env
(``gym_env_vectorize_mode="vector_entry_point"``, the module-prefixed id so that each
worker imports the package); ``--single`` uses single envs under the plain id instead
(:func:`agents.rllib.register`).

Prints, per iteration, the env steps sampled, the sampling rate and the mean episode
return, success rate, cost J and miss distance (:class:`agents.rllib.TowcableMetrics`).
"""
import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--env-runners", type=int, default=2)
    parser.add_argument("--envs-per-runner", type=int, default=16)
    parser.add_argument("--single", action="store_true", help="single envs under the plain id, not the vector env")
    parser.add_argument("--batch", type=int, default=8000, help="train batch size (env steps per iteration)")
    args = parser.parse_args()

    import ray
    from ray.rllib.algorithms.ppo import PPOConfig

    from agents.rllib import ENV_ID, TowcableMetrics, register

    ray.init(num_cpus=max(args.env_runners + 1, 2), include_dashboard=False, log_to_driver=False)
    if args.single:
        register()  # the plain id in every worker
        environment, runners = ENV_ID, {"num_envs_per_env_runner": 1}
    else:
        environment = f"towcable_env:{ENV_ID}"
        runners = {"num_envs_per_env_runner": args.envs_per_runner, "gym_env_vectorize_mode": "vector_entry_point"}
    config = (PPOConfig()
              .environment(environment, env_config={"gamma": 0.999})
              .env_runners(num_env_runners=args.env_runners, **runners)
              .training(train_batch_size_per_learner=args.batch, minibatch_size=1000, num_epochs=2, gamma=0.999)
              .callbacks(TowcableMetrics))
    algorithm = config.build_algo()
    for iteration in range(args.iterations):
        started = time.perf_counter()
        result = algorithm.train()
        runners = result["env_runners"]
        seconds = time.perf_counter() - started
        steps = runners.get("num_env_steps_sampled", float("nan"))
        print(f"iteration {iteration + 1}: {steps:.0f} env steps in {seconds:.1f} s ({steps / seconds:.0f} steps/s), "
              f"return {runners.get('episode_return_mean', float('nan')):.2f}, "
              f"success {runners.get('towcable/is_success', float('nan')):.2f}, "
              f"cost J {runners.get('towcable/cost_J', float('nan')):.3f}, "
              f"miss {runners.get('towcable/miss_distance', float('nan')):.1f} m")
    algorithm.stop()
    ray.shutdown()


if __name__ == "__main__":
    main()
