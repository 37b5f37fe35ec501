"""Env steps per second of SB3 PPO and SAC training (collection plus updates) on CableRendezvous-v0
against the same algorithms and settings on Pendulum-v1, in one run.

    python benchmarks/bench_training.py [--steps 8192] [--repeats 3] [--n-envs 8] [--algos ppo sac] [--csv PATH]

Each case times ``model.learn`` over ``--steps`` env steps after a warm-up ``learn`` of
``--warmup`` steps (the kernel's JIT or cache load, torch's first calls, SAC's
``learning_starts``), on the CPU with torch and BLAS pinned to one thread; the cases of
an algorithm take turns, ``--repeats`` rounds, and the best round counts (the machine
may be shared). Settings, the
same for every env: PPO n_steps 256 per env, batch 256, 4 epochs, MlpPolicy 64x64; SAC
batch 256, train_freq 1, gradient_steps 1, learning_starts 256, buffer 100k, 256x256.
CableRendezvous-v0 runs in SB3's ``DummyVecEnv`` of single envs (with ``Monitor``, as for
Pendulum-v1) and in the project's ``SB3CableVecEnv`` (the native vector env, one batch,
with ``VecMonitor``); no residual. The ratio is against Pendulum-v1 in the same run.
``--csv`` writes the rows (``benchmarks/bench_results.py``): each case's best and slowest
round, against the same algorithm's Pendulum-v1 case.
"""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

import torch  # noqa: E402

import towcable_env  # noqa: E402,F401

ALGO_SETTINGS = {
    "ppo": dict(n_steps=256, batch_size=256, n_epochs=4, policy_kwargs=dict(net_arch=[64, 64])),
    "sac": dict(batch_size=256, train_freq=1, gradient_steps=1, learning_starts=256, buffer_size=100_000,
                policy_kwargs=dict(net_arch=[256, 256])),
}
CASES = (("Pendulum-v1", "DummyVecEnv"), ("CableRendezvous-v0", "DummyVecEnv"),
         ("CableRendezvous-v0", "SB3CableVecEnv (native batch)"))


def make_env(env_id: str, vec_env: str, n_envs: int):
    """``n_envs`` envs of ``env_id``: SB3's DummyVecEnv of Monitor-wrapped single envs, or SB3CableVecEnv."""
    if vec_env.startswith("SB3CableVecEnv"):
        from agents.vec_env import make_sb3_vec_env

        return make_sb3_vec_env(n_envs, seed=0)
    from stable_baselines3.common.env_util import make_vec_env

    return make_vec_env(env_id, n_envs=n_envs, seed=0)


def warmed_up_model(algo: str, env, warmup: int):
    """A ``algo`` model on ``env`` (``ALGO_SETTINGS``, CPU) after an untimed ``learn`` of ``warmup`` steps."""
    from stable_baselines3 import PPO, SAC

    cls = {"ppo": PPO, "sac": SAC}[algo]
    model = cls("MlpPolicy", env, seed=0, device="cpu", verbose=0, **ALGO_SETTINGS[algo])
    model.learn(warmup, progress_bar=False)
    return model


def training_rate(model, steps: int) -> float:
    """Env steps per second of ``model.learn`` over ``steps`` more env steps."""
    before = model.num_timesteps
    started = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False, progress_bar=False)
    return (model.num_timesteps - before) / (time.perf_counter() - started)


def result_rows(algo: str, rates: list[list[float]]) -> list[dict]:
    """The CSV's rows of one algorithm: per case of :data:`CASES` (``rates[i]``, steps/s per round) the best round
    and the slowest, each against the best and the slowest of Pendulum-v1's (the first case)."""
    from bench_results import row

    peer = f"{algo.upper()} / {CASES[0][0]} / {CASES[0][1]}"
    rows = []
    for measure, pick in (("steps/s (best round)", max), ("steps/s (slowest round)", min)):
        rows += [row(f"{algo.upper()} / {env_id} / {vec_env}", measure, pick(case), "steps/s", peer, pick(rates[0]))
                 for (env_id, vec_env), case in zip(CASES, rates)]
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=8192, help="timed env steps per case (default: %(default)s)")
    parser.add_argument("--warmup", type=int, default=2048, help="untimed env steps first (default: %(default)s)")
    parser.add_argument("--repeats", type=int, default=3,
                        help="timed rounds per case, the best counts (default: %(default)s)")
    parser.add_argument("--n-envs", type=int, default=8, help="envs per vector env (default: %(default)s)")
    parser.add_argument("--algos", nargs="+", choices=sorted(ALGO_SETTINGS), default=["ppo", "sac"])
    parser.add_argument("--csv", default=None, metavar="PATH", help="also write the rows there (CSV)")
    args = parser.parse_args()
    for name in ("steps", "warmup", "repeats", "n_envs"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be an integer >= 1, got {getattr(args, name)}")
    torch.set_num_threads(1)
    import stable_baselines3
    from bench_results import machine

    print(f"{machine()}, "
          f"torch {torch.__version__} ({torch.get_num_threads()} thread), "
          f"stable-baselines3 {stable_baselines3.__version__}")
    print(f"n_envs={args.n_envs}, {args.steps} timed steps after {args.warmup} warm-up steps per case, "
          f"best of {args.repeats}\n")
    rows, csv_rows = [], []
    for algo in args.algos:
        envs = [make_env(env_id, vec_env, args.n_envs) for env_id, vec_env in CASES]
        models = [warmed_up_model(algo, env, args.warmup) for env in envs]
        rates = [[] for _ in CASES]
        for round_ in range(args.repeats):
            for case, model in enumerate(models):
                rates[case].append(training_rate(model, args.steps))
            print(f"  {algo.upper()} round {round_ + 1}: " + ", ".join(f"{r[-1]:,.0f}" for r in rates) + " steps/s",
                  flush=True)
        for env in envs:
            env.close()
        csv_rows += result_rows(algo, rates)
        pendulum = max(rates[0])
        rows += [(algo.upper(), env_id, vec_env, max(r), max(r) / pendulum)
                 for (env_id, vec_env), r in zip(CASES, rates)]
    print("\n| algorithm | environment | vector env | steps/s | × Pendulum-v1 |\n|---|---|---|---|---|")
    for algo, env_id, vec_env, rate, ratio in rows:
        print(f"| {algo} | {env_id} | {vec_env} | {rate:,.0f} | {ratio:.2f} |")
    if args.csv:
        from bench_results import write_benchmark_csv

        write_benchmark_csv(args.csv, csv_rows,
                            f"steps={args.steps}, warmup={args.warmup}, repeats={args.repeats}, n_envs={args.n_envs}, "
                            f"CPU, torch {torch.__version__} (1 thread), stable-baselines3 "
                            f"{stable_baselines3.__version__}; "
                            + "; ".join(f"{algo.upper()} {ALGO_SETTINGS[algo]}" for algo in args.algos))


if __name__ == "__main__":
    main()
