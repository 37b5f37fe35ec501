"""Time the receding-horizon baselines, the estimator and the clairvoyant optimum beside the LQR tracker.

Run by hand:  python benchmarks/bench_mpc.py  [--episodes 3] [--resolves 40] [--csv PATH]

In one process, BLAS pinned to one thread (the machine is shared): one warm re-solve
of the remaining problem at N = 20, 30, 50 from states along a flown episode, warm
from the shifted previous plan (median and p95 of ``--resolves`` each); whole NMPC
episodes (N = 30, every 1 s) and their decision times; the estimator's update
(:class:`baselines.estimation.WindParameterEKF`) along a flown episode; the adaptive NMPC's
episodes and decision times (both terminal variants); a re-solve that spends its
whole iteration budget (processor s); the clairvoyant optimum of those
episodes (kept optima not reused: a fresh cache directory); and the LQR tracker's episodes
on the same seeds, the peer every figure is set against. ``--csv`` writes the rows
(``benchmarks/bench_results.py``): an episode's wall time against the tracker's (the
adaptive NMPC's against NMPC's), the re-solve and decision times, the estimator's update.
"""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import towcable_env  # noqa: E402,F401


def fly(policy, seed: int):
    """One random-gust episode; returns (wall s, info, states and times along it)."""
    env = gym.make("CableRendezvous-v0")
    observation, info = env.reset(seed=seed)
    states, times = [env.unwrapped.state], [0.0]
    decisions, actions = [], []
    started = time.perf_counter()
    while True:
        decided = time.perf_counter()
        action, _ = policy.predict(observation)
        decisions.append(time.perf_counter() - decided)
        actions.append(np.clip(action, -1.0, 1.0))
        observation, _, terminated, truncated, info = env.step(action)
        states.append(env.unwrapped.state)
        times.append(info["time"])
        if terminated or truncated:
            fly.decisions, fly.actions = decisions, np.array(actions)  # the last episode's decision times (s), actions
            return time.perf_counter() - started, info, np.array(states), np.array(times), env.unwrapped.scenario


def decision_line(decisions) -> str:
    decisions = np.asarray(decisions)
    return (f"decisions median {1e3 * np.median(decisions):.2f} ms, p95 {1e3 * np.percentile(decisions, 95):.1f} ms, "
            f"max {1e3 * decisions.max():.0f} ms")


def decision_rows(case: str, decisions) -> list[dict]:
    """The CSV's rows of a policy's decision times (s): median, p95 and the largest, in ms."""
    from bench_results import row

    decisions = 1e3 * np.asarray(decisions)
    return [row(case, "decision median", float(np.median(decisions)), "ms"),
            row(case, "decision p95", float(np.percentile(decisions, 95)), "ms"),
            row(case, "decision max", float(decisions.max()), "ms")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=3, help="random-gust episodes, seeds 1000.. (default 3)")
    parser.add_argument("--resolves", type=int, default=40, help="re-solves timed per node count (default 40)")
    parser.add_argument("--csv", default=None, metavar="PATH", help="also write the rows there (CSV)")
    args = parser.parse_args()
    for name in ("episodes", "resolves"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be an integer >= 1, got {getattr(args, name)}")
    from bench_results import machine, row
    os.environ["TOWCABLE_CACHE_DIR"] = tempfile.mkdtemp(prefix="bench-mpc-")  # every optimum solved here
    from baselines.clairvoyant import clairvoyant_optimum
    from baselines.mpc import NMPCPolicy
    from baselines.optimum_cache import nominal_optimum
    from baselines.rendezvous_problem import RendezvousProblem
    from baselines.scenario_policies import ScenarioPolicy

    print(f"{machine()}, one BLAS thread")
    started = time.perf_counter()
    nominal = nominal_optimum()
    seconds = time.perf_counter() - started
    print(f"nominal optimum (N = 30 -> 90, one start): {seconds:.2f} s")
    rows = [row("nominal optimum (N = 30 -> 90; one start)", "solve", seconds, "s")]

    seeds = range(1000, 1000 + args.episodes)
    lqr = ScenarioPolicy("lqr", safety_margin=30.0, terminal_tip_weight=1e6)
    fly(lqr, seeds[0])  # builds its tracker once
    lqr_times = [fly(lqr, seed)[0] for seed in seeds]
    lqr_episode = float(np.mean(lqr_times))
    print(f"tuned LQR tracker: {lqr_episode:.3f} s per episode (the peer)")
    peer = "tuned LQR tracker (30 m margin; terminal_tip_weight 1e6)"
    rows.append(row(peer, "episode", lqr_episode, "s", peer, lqr_episode))

    _, _, states, times, _ = fly(lqr, seeds[0])
    picks = np.linspace(0, np.searchsorted(times, times[-1] - 2.0), args.resolves).astype(int)
    print("warm re-solve of the remaining problem (from states along a flown episode, guess: the optimum shifted):")
    for node_count in (20, 30, 50):
        problem = RendezvousProblem(node_count, ipopt_options={"max_cpu_time": 5.0})
        problem.solve(states[picks[0]], initial_time=times[picks[0]], guess=nominal)  # builds the warm solver
        durations, iterations = [], []
        for i in picks:
            plan = problem.solve(states[i], initial_time=float(times[i]), guess=nominal)
            durations.append(plan.stages[0]["solve_time"])
            iterations.append(plan.stages[0]["iterations"])
        print(f"  N = {node_count}: median {np.median(durations):.3f} s, p95 {np.percentile(durations, 95):.3f} s, "
              f"median {np.median(iterations):.0f} iterations (build {problem.build_time:.2f} s)")
        case = f"warm re-solve of the remaining problem (N = {node_count})"
        rows += [row(case, "solve median", float(np.median(durations)), "s"),
                 row(case, "solve p95", float(np.percentile(durations, 95)), "s"),
                 row(case, "iterations median", float(np.median(iterations)), ""),
                 row(case, "build", problem.build_time, "s")]

    # A re-solve's budget is IPOPT iterations (baselines.solver_defaults): what the whole budget costs, in
    # processor seconds, against the 1 s between re-solves. A tolerance no solve reaches spends all of it.
    from baselines.nlp_solve import SolverError
    from baselines.solver_defaults import DEFAULT_RESOLVE_ITERATIONS, TIMEOUT_STATUS
    budget = RendezvousProblem(30, ipopt_options={"max_iter": DEFAULT_RESOLVE_ITERATIONS, "tol": 1e-20,
                                                  "acceptable_iter": 0})
    spent = []
    for i in picks[::max(len(picks) // 8, 1)]:
        started = time.process_time()
        try:
            budget.solve(states[i], initial_time=float(times[i]), guess=nominal)
        except SolverError as error:
            if error.status != TIMEOUT_STATUS:
                raise
            spent.append(time.process_time() - started)
        # else: it converged even so (from the optimum's own start the error is nil), and spent less
    if not spent:
        raise RuntimeError("every re-solve to tol 1e-20 converged: none spent its budget")
    print(f"a re-solve that spends its whole budget ({DEFAULT_RESOLVE_ITERATIONS} iterations, N = 30): median "
          f"{np.median(spent):.3f} s, max {max(spent):.3f} s of processor time over {len(spent)} states")
    case = f"re-solve spending its budget ({DEFAULT_RESOLVE_ITERATIONS} iterations; N = 30)"
    rows += [row(case, "median", float(np.median(spent)), "s"), row(case, "max", float(max(spent)), "s")]

    nmpc = NMPCPolicy()
    episodes, decisions = [], []
    for seed in seeds:
        episodes.append(fly(nmpc, seed))
        decisions += fly.decisions
        if len(episodes) == 1:
            first_actions = fly.actions
    nmpc_episode = float(np.mean([e[0] for e in episodes]))
    statistics = nmpc.solve_statistics()
    print(f"NMPC (N = 30, every 1 s): {nmpc_episode:.2f} s per episode, {nmpc_episode / lqr_episode:.0f}x the "
          f"tracker's; re-solves median {statistics['median_solve_s']:.3f} s, p95 {statistics['p95_solve_s']:.3f} s, "
          f"{statistics['failures']} failed; {decision_line(decisions)}; misses "
          f"{[round(e[1]['miss_distance'], 4) for e in episodes]} m")
    case = "NMPC (N = 30; every 1 s)"
    rows += [row(case, "episode", nmpc_episode, "s", peer, lqr_episode),
             row(case, "re-solve median", statistics["median_solve_s"], "s"),
             row(case, "re-solve p95", statistics["p95_solve_s"], "s"),
             row(case, "failed re-solves", statistics["failures"], ""), *decision_rows(case, decisions)]

    from baselines.adaptive_mpc import AdaptiveNMPCPolicy
    from baselines.estimation import WindParameterEKF
    from towcable_env.model import CONTROL_BOUNDS

    # The estimator along the first NMPC episode, fed the controls NMPC applied (a wrong control reads as wind).
    _, _, states, times, _ = episodes[0]
    estimator = WindParameterEKF()
    estimator.reset(states[0], times[0])
    controls = first_actions * CONTROL_BOUNDS
    for k in range(1, len(times)):
        estimator.update(states[k], times[k], np.clip(controls[k - 1], -CONTROL_BOUNDS, CONTROL_BOUNDS))
    updates = np.asarray(estimator.update_seconds)
    print(f"estimator (EKF, wind and scales): update median {1e6 * np.median(updates):.0f} us, "
          f"p95 {1e6 * np.percentile(updates, 95):.0f} us over {updates.size} updates")
    case = "estimator (EKF: wind and scales)"
    rows += [row(case, "update median", 1e6 * float(np.median(updates)), "us"),
             row(case, "update p95", 1e6 * float(np.percentile(updates, 95)), "us")]
    for terminal in ("hard", "penalty"):
        adaptive = AdaptiveNMPCPolicy(terminal=terminal)
        runs, decisions = [], []
        for seed in seeds:
            runs.append(fly(adaptive, seed))
            decisions += fly.decisions
        episode = float(np.mean([r[0] for r in runs]))
        statistics = adaptive.solve_statistics()
        print(f"adaptive NMPC ({terminal} ending, N = 30, every 1 s, LQR between): {episode:.2f} s per episode, "
              f"{episode / nmpc_episode:.2f}x NMPC's; re-solves median {statistics['median_solve_s']:.3f} s, "
              f"{statistics['failures']} failed; {decision_line(decisions)}")
        case = f"adaptive NMPC ({terminal} ending; N = 30; every 1 s; LQR between)"
        rows += [row(case, "episode", episode, "s", "NMPC (N = 30; every 1 s)", nmpc_episode),
                 row(case, "re-solve median", statistics["median_solve_s"], "s"),
                 row(case, "failed re-solves", statistics["failures"], ""), *decision_rows(case, decisions)]

    durations = []
    for episode in episodes:
        started = time.perf_counter()
        clairvoyant_optimum(episode[4])
        durations.append(time.perf_counter() - started)
    mean = float(np.mean(durations))
    print(f"clairvoyant optimum (N = 90, from the episode's nominal, kept): {mean:.2f} s per episode "
          f"(min {min(durations):.2f}, max {max(durations):.2f}), {mean / lqr_episode:.0f}x the tracker's episode")
    case = "clairvoyant optimum (N = 90; from the episode's nominal)"
    rows += [row(case, "solve mean", mean, "s", peer, lqr_episode), row(case, "solve min", min(durations), "s"),
             row(case, "solve max", max(durations), "s")]
    if args.csv:
        from bench_results import write_benchmark_csv

        write_benchmark_csv(args.csv, rows, f"episodes={args.episodes} (random gusts, seeds {seeds.start}.."
                                            f"{seeds.stop - 1}), resolves={args.resolves}, one BLAS thread, "
                                            "a fresh optimum cache")


if __name__ == "__main__":
    main()
