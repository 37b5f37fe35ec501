"""Steps/s of SB3 vector envs for CableRendezvous-v0: our adapter of the native vector env against
SB3's DummyVecEnv / SubprocVecEnv of single envs (random actions, optionally the LQR residual).

    python benchmarks/bench_vec_env_sb3.py [--steps 4000] [--n-envs 16] [--residual]
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import gymnasium as gym
import numpy as np


def _single(residual: bool):
    def make():
        import towcable_env  # noqa: F401
        from agents.residual import ResidualActionWrapper
        from stable_baselines3.common.monitor import Monitor

        env = gym.make("CableRendezvous-v0")
        if residual:
            env = ResidualActionWrapper(env, scale=0.2)
        return Monitor(env)
    return make


def measure(env, steps: int) -> float:
    env.seed(0)
    env.reset()
    rng = np.random.default_rng(0)
    n = env.num_envs
    actions = rng.uniform(-1, 1, (max(steps // n, 1), n, 3)).astype(np.float32)
    env.step(actions[0])  # warm-up (JIT)
    started = time.perf_counter()
    for a in actions:
        env.step(a)
    return len(actions) * n / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--n-envs", type=int, default=16)
    parser.add_argument("--residual", action="store_true")
    args = parser.parse_args()
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from agents.residual import lqr_policy
    from agents.vec_env import make_sb3_vec_env

    base = lqr_policy() if args.residual else None
    rows = []
    env = make_sb3_vec_env(args.n_envs, seed=0, base_policy=base)
    rows.append(("SB3CableVecEnv (native vector env) + VecMonitor", measure(env, args.steps)))
    env.close()
    env = DummyVecEnv([_single(args.residual)] * args.n_envs)
    rows.append(("DummyVecEnv of single envs + Monitor", measure(env, args.steps)))
    env.close()
    env = SubprocVecEnv([_single(args.residual)] * args.n_envs, start_method="fork")
    rows.append(("SubprocVecEnv (fork) of single envs + Monitor", measure(env, args.steps)))
    env.close()
    print(f"n_envs={args.n_envs}, residual={args.residual}, {args.steps} steps, random actions")
    for name, rate in rows:
        print(f"  {name:50s} {rate:10.0f} steps/s")


if __name__ == "__main__":
    main()
