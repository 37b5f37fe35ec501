"""Steps per second of CableRendezvous-v0, single and vectorized, against Pendulum-v1.

Run by hand:  python benchmarks/bench_env.py  [--seconds 3] [--runs 5] [--csv docs/results/speed_env.csv]

BLAS threads are pinned to one before NumPy loads (the machine is shared). The
figures are ratios against Pendulum-v1 measured in the same run; the native
vector env is reported at 64, 1024 and 4096 sub-environments (one core), with
moderate Dryden turbulence at 4096 against the calm one, and on the 8-link cable
(``CableRendezvousEightLink-v0``) at 4096 against the two-link one. ``--csv`` writes the rows
(``benchmarks/bench_results.py``): steps/s, each against Pendulum-v1, the turbulent one and the
8-link one against the calm two-link one. ``--runs N`` measures every case N times, one run after
another, and reports each case's median (its ratio: median over the peer's median) with the slowest
and the fastest run (measures ``steps/s, slowest run`` and ``steps/s, fastest run``): on a shared
virtual machine one run's rates move by a third.
"""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import functools  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from tqdm.auto import tqdm  # noqa: E402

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


#: The cases, each ``(name, function of the seconds to time it, peer)``: Pendulum-v1 is the peer of the single and
#: plain vector ones, the calm x4096 that of the turbulent and the 8-link ones.
PENDULUM, CALM_4096 = "Pendulum-v1", "CableRendezvous-v0 vector x4096"
CASES = (
    (PENDULUM, lambda seconds: single_env_rate("Pendulum-v1", seconds), PENDULUM),
    ("CableRendezvous-v0 single", lambda seconds: single_env_rate("CableRendezvous-v0", seconds), PENDULUM),
    *((f"CableRendezvous-v0 vector x{n}", functools.partial(vector_env_rate, n), PENDULUM) for n in (64, 1024, 4096)),
    # Dryden turbulence (moderate, plus the random gusts): the same kernel, its knots interpolated at every stage.
    ("CableRendezvousTurbulent-v0 vector x4096",
     lambda seconds: vector_env_rate(4096, seconds, "CableRendezvousTurbulent-v0"), CALM_4096),
    # The 8-link cable (towcable_env.chain): the same kernel, the chain's equations link by link in SIMD lanes.
    ("CableRendezvousEightLink-v0 vector x4096",
     lambda seconds: vector_env_rate(4096, seconds, "CableRendezvousEightLink-v0"), CALM_4096),
)


def result_rows(runs: list[dict]) -> list[dict]:
    """The CSV's rows from ``runs`` (each case name -> steps/s, one dict a run): per case its median, against its
    peer's median (:data:`CASES`), then, with more than one run, the slowest and the fastest run."""
    from bench_results import row

    median = {name: statistics.median(run[name] for run in runs) for name, _, _ in CASES}
    rows = [row(name, "steps/s", median[name], "steps/s", peer, median[peer]) for name, _, peer in CASES]
    if len(runs) > 1:
        for name, _, _ in CASES:
            rates = [run[name] for run in runs]
            rows += [row(name, "steps/s, slowest run", min(rates), "steps/s"),
                     row(name, "steps/s, fastest run", max(rates), "steps/s")]
    return rows


def main() -> None:
    from bench_results import machine, timing_arguments

    args = timing_arguments(__doc__.splitlines()[0], 3.0, runs=True)
    print(f"machine: {machine()}, OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}, uniform random actions")
    runs = [{name: measure(args.seconds) for name, measure, _ in tqdm(CASES, desc=f"run {k + 1} of {args.runs}",
                                                                     leave=False)} for k in range(args.runs)]
    rows = result_rows(runs)
    median = {entry["case"]: entry for entry in rows if entry["measure"] == "steps/s"}
    print(f"{'environment':40s} {'steps/s':>12s} {'x peer':>8s}  {'runs (slowest - fastest)':>26s}")
    for name, _, peer in CASES:
        rates = [run[name] for run in runs]
        print(f"{name + (' (peer)' if name == peer else ''):40s} {median[name]['value']:12,.0f} "
              f"{median[name]['ratio_to_peer']:8.2f}  {min(rates):12,.0f} - {max(rates):11,.0f}")
    print("bars: single >= 0.33 x Pendulum-v1; vector x4096 >= 1,000,000 steps/s; turbulent >= 0.70 x calm; "
          "8 links x4096 >= 300,000 steps/s")
    if args.csv:
        from bench_results import write_benchmark_csv

        write_benchmark_csv(args.csv, rows, f"seconds={args.seconds:g}, runs={args.runs} (median), one core, "
                                            f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}, "
                                            "uniform random actions")


if __name__ == "__main__":
    main()
