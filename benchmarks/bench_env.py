"""Steps per second of CableRendezvous-v0, single and vectorized, against Pendulum-v1.

Run by hand:  python benchmarks/bench_env.py  [--seconds 3] [--csv docs/results/speed_env.csv]

BLAS threads are pinned to one before NumPy loads (the machine is shared). The
figures are ratios against Pendulum-v1 measured in the same run; the native
vector env is reported at 64, 1024 and 4096 sub-environments (one core), with
moderate Dryden turbulence at 4096 against the calm one, and on the 8-link cable
(``CableRendezvousEightLink-v0``) at 4096 against the two-link one. ``--csv`` writes the rows
(``benchmarks/bench_results.py``): steps/s, each against Pendulum-v1, the turbulent one and the
8-link one against the calm two-link one.
"""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import time  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import towcable_env  # noqa: E402,F401


def single_env_rate(env_id: str, seconds: float) -> float:
    env = gym.make(env_id)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (4096,) + env.action_space.shape).astype(np.float32)
    actions *= env.action_space.high
    for action in actions[:100]:  # warm-up (and the JIT)
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        steps += len(actions)
    return steps / (time.perf_counter() - start)


def vector_env_rate(num_envs: int, seconds: float, env_id: str = "CableRendezvous-v0") -> float:
    envs = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (64, num_envs, 3)).astype(np.float32)
    envs.step(actions[0])
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for batch in actions:
            envs.step(batch)
        steps += len(actions) * num_envs
    return steps / (time.perf_counter() - start)


def result_rows(rates: list[tuple[str, float]], turbulent: float, eight_links: float) -> list[dict]:
    """The CSV's rows: ``rates`` ((case, steps/s), Pendulum-v1 first, the calm x4096 last) against Pendulum-v1,
    then the turbulent x4096 (``turbulent`` steps/s) and the 8-link x4096 (``eight_links``) against the calm one."""
    from bench_results import row

    (peer, pendulum), (calm_name, calm) = rates[0], rates[-1]
    rows = [row(name, "steps/s", rate, "steps/s", peer, pendulum) for name, rate in rates]
    return rows + [row("CableRendezvousTurbulent-v0 vector x4096", "steps/s", turbulent, "steps/s", calm_name, calm),
                   row("CableRendezvousEightLink-v0 vector x4096", "steps/s", eight_links, "steps/s", calm_name, calm)]


def main() -> None:
    from bench_results import machine, timing_arguments

    args = timing_arguments(__doc__.splitlines()[0], 3.0)
    print(f"machine: {machine()}, OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}, uniform random actions")
    pendulum = single_env_rate("Pendulum-v1", args.seconds)
    rows = [("Pendulum-v1", pendulum), ("CableRendezvous-v0 single", single_env_rate("CableRendezvous-v0", args.seconds))]
    for num_envs in (64, 1024, 4096):
        rows.append((f"CableRendezvous-v0 vector x{num_envs}", vector_env_rate(num_envs, args.seconds)))
    calm = rows[-1][1]
    # Dryden turbulence (moderate, plus the random gusts): the same kernel, its knots interpolated at every stage.
    turbulent = vector_env_rate(4096, args.seconds, "CableRendezvousTurbulent-v0")
    # The 8-link cable (towcable_env.chain): the same kernel, the chain's equations link by link in SIMD lanes.
    eight_links = vector_env_rate(4096, args.seconds, "CableRendezvousEightLink-v0")
    print(f"{'environment':40s} {'steps/s':>12s} {'x Pendulum-v1':>14s}")
    for index, (name, rate) in enumerate([*rows, ("CableRendezvousTurbulent-v0 vector x4096", turbulent),
                                          ("CableRendezvousEightLink-v0 vector x4096", eight_links)]):
        print(f"{name + (' (peer)' if index == 0 else ''):40s} {rate:12,.0f} {rate / pendulum:14.2f}")
    print(f"turbulent / calm vector x4096: {turbulent / calm:.2f}")
    print(f"8 links / 2 links vector x4096: {eight_links / calm:.2f}")
    print("bars: single >= 0.33 x Pendulum-v1; vector x4096 >= 1,000,000 steps/s; turbulent >= 0.70 x calm; "
          "8 links x4096 >= 300,000 steps/s")
    if args.csv:
        from bench_results import write_benchmark_csv

        write_benchmark_csv(args.csv, result_rows(rows, turbulent, eight_links),
                            f"seconds={args.seconds:g}, one core, OPENBLAS_NUM_THREADS="
                            f"{os.environ['OPENBLAS_NUM_THREADS']}, uniform random actions")


if __name__ == "__main__":
    main()
