"""``towcable``: the project's command line (thin: the work is in the packages).

    towcable demo                 one episode of CableRendezvous-v0 flown by the LQR tracker
    towcable solve                the pseudospectral optimum (the paper's problem, our model)
    towcable track                the optimum through the paper's two gusts, open loop and LQR
    towcable train                PPO or SAC (stable-baselines3) from a zoo-style hyperparameter file
    towcable compare              every policy on one seeded scenario set: tables, CSV, paired statistics, plots
    towcable delivery             the soft touchdown's price: the optimum against the touchdown-speed limit
    towcable robustness           Monte-Carlo study of every policy from calm air to severe turbulence
    towcable fidelity             the reality gap: every policy designed on two links flown on a cable of N links
    towcable warmup               compile the environment's kernels into the cache now (container images, workers)
    towcable docs                 the documentation site (docs/, Sphinx): environment pages, animations, HTML
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def _solve(args) -> "RendezvousSolution":  # noqa: F821
    from baselines.pseudospectral import solve_rendezvous

    soft = args.touchdown == "soft"
    return solve_rendezvous(node_counts=tuple(args.nodes), constraints=args.constraints,
                            final_time_guesses=tuple(args.guesses), processes=args.processes, progress=True,
                            touchdown=args.touchdown,
                            max_touchdown_speed=_limit(args) if soft else args.max_touchdown_speed)


def _limit(args) -> float:
    """``--max-touchdown-speed``, CableDelivery-v0's 5 m/s when not given."""
    from towcable_env.delivery_env import DELIVERY_SPEED_LIMIT

    return DELIVERY_SPEED_LIMIT if args.max_touchdown_speed is None else args.max_touchdown_speed


def _load_or_solve(args):
    from baselines.solution import RendezvousSolution

    if args.solution and Path(args.solution).exists():
        print(f"loading {args.solution}")
        return RendezvousSolution.load(args.solution)
    return _solve(args)


def demo(args) -> int:
    import gymnasium as gym
    import numpy as np

    from baselines.lqr import LQRPolicy
    from baselines.pseudospectral import solve_rendezvous
    from towcable_env import ENV_ID  # importing towcable_env registers the ids

    print(f"solving the rendezvous optimum (final-time guess {args.guess:g} s, N = {args.nodes}) ...")
    solution = solve_rendezvous(node_counts=tuple(args.nodes), final_time_guesses=(args.guess,), progress=False)
    print(f"optimum: rendezvous at t_f = {solution.final_time:.2f} s, cost J = {solution.cost:.4f}")
    policy = LQRPolicy(solution)
    env = gym.make(ENV_ID, render_mode="rgb_array")
    observation, info = env.reset(seed=args.seed, options={"gusts": args.gusts})
    print(f"flying {ENV_ID} with the LQR tracker, gusts: {args.gusts}")
    total_reward, frame_at = 0.0, None
    while True:
        action, _ = policy.predict(observation)
        observation, reward, terminated, truncated, info = env.step(action)
        total_reward += reward
        if info["time"] >= args.frame_time and frame_at is None:
            frame_at, frame = info["time"], env.render()
        if terminated or truncated:
            break
    if frame_at is None:
        frame_at, frame = info["time"], env.render()
    env.close()
    ending = info["termination_reason"] or "time limit"
    print(f"episode ended at t = {info['time']:.1f} s: {ending}; miss distance "
          f"{info.get('miss_distance', float('nan')):.2f} m; success: {info['is_success']}; "
          f"cost J = {info['cost_J']:.4f}; return = {total_reward:.2f}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.imsave(args.frame, np.asarray(frame))
    print(f"saved the frame at t = {frame_at:.1f} s to {args.frame}")
    return 0


def solve(args) -> int:
    import numpy as np

    from baselines.experiment import PAPER, nominal_flight, plot_paper_figures
    from towcable_env import model

    started = time.perf_counter()
    solution = _solve(args)
    wall = time.perf_counter() - started
    print("\nstarts (final-time guess -> outcome):")
    for start in solution.starts:
        outcome = (f"t_f = {start['final_time']:.3f} s, J = {start['cost']:.7f}" if start["success"]
                   else f"failed: {start['status']} at N={start['stage']}")
        print(f"  {start['final_time_guess']:5.1f} s: {outcome} ({start['wall_time']:.2f} s)")
    print("\nbest start, per stage:")
    print(f"  {'N':>4} {'status':24} {'iterations':>10} {'build s':>8} {'solve s':>8}")
    for stage in solution.stages:
        print(f"  {stage['node_count']:4d} {stage['status']:24} {stage['iterations']:10d} "
              f"{stage['build_time']:8.2f} {stage['solve_time']:8.2f}")
    check = solution.verify()
    lowest = solution.states[:, 1].min() - model.GROUND_HEIGHT
    print(f"\n{'':28}{'ours':>14}{'paper':>14}")
    print(f"{'final time t_f (s)':28}{solution.final_time:14.3f}{PAPER['final_time']:14.2f}")
    print(f"{'cost J':28}{solution.cost:14.7f}{PAPER['cost']:14.7f}")
    print(f"{'  time + effort':28}{solution.cost_time:7.4f} + {solution.cost_effort:.4f}")
    print(f"{'re-integration error (%)':28}{check['max_error_percent']:14.4f}{PAPER['verification_error_percent']:14.2f}")
    print(f"{'re-integrated tip miss (m)':28}{check['tip_miss']:14.2e}")
    touchdown_speed = np.linalg.norm(model.tip_velocity(solution.states[-1], solution.params))
    print(f"{'tip speed at touchdown (m/s)':28}{touchdown_speed:14.2f}  ({solution.touchdown})")
    print(f"{'lowest aircraft altitude (m)':28}{lowest:14.1f}")
    print(f"{'wall time (s)':28}{wall:14.2f}{PAPER['solve_seconds']:14.2f}")
    solution.save(args.output)
    print(f"\nwrote {args.output}")
    for path in plot_paper_figures([nominal_flight(solution)], args.figures):
        print(f"wrote {path}")
    if solution.touchdown == "fly-through":  # the paper's problem (a delivery is another: docs/results' own tables)
        from baselines.experiment import COMPARISON_FILE, solve_comparison, write_comparison

        path = write_comparison(Path(args.results_dir) / COMPARISON_FILE, solution.constraints,
                                solve_comparison(solution, wall, check))
        print(f"wrote {path} (the {solution.constraints} column)")
    return 0


def track(args) -> int:
    from baselines.experiment import PAPER, PAPER_AIRCRAFT_LAG, fly, nominal_flight, plot_paper_figures
    from baselines.lqr import LQRPolicy
    from baselines.policies import OpenLoopPolicy
    from towcable_env import DELIVERY_ENV_ID, ENV_ID

    solution = _load_or_solve(args)
    if solution.touchdown != args.touchdown:
        raise SystemExit(f"{args.solution} is a {solution.touchdown!r} optimum; pass --touchdown {solution.touchdown} "
                         "or another --solution")
    print(f"optimum: t_f = {solution.final_time:.3f} s, J = {solution.cost:.7f} ({solution.constraints}, "
          f"{solution.touchdown})")
    soft = solution.touchdown == "soft"
    limited = soft and _limit(args) < float("inf")  # with the rates free and no limit the task is the rendezvous
    env_id = DELIVERY_ENV_ID if limited else ENV_ID
    # The paper's instant push, so that its reproduction stays the paper's (docs/model.md).
    env_kwargs = {"aircraft_lag": PAPER_AIRCRAFT_LAG, **({"max_touchdown_speed": _limit(args)} if limited else {})}
    # The paper's tracker by default; a delivery's needs the terminal tip terms (it fails without them).
    from baselines.delivery import TUNED_TIP_WEIGHTS

    tip_weight = (args.terminal_tip_weight if args.terminal_tip_weight is not None
                  else (TUNED_TIP_WEIGHTS[0] if soft else 0.0))
    velocity_weight = (args.terminal_tip_velocity_weight if args.terminal_tip_velocity_weight is not None
                       else (TUNED_TIP_WEIGHTS[1] if soft else 0.0))
    tracker = LQRPolicy(solution, mode=args.mode, terminal_tip_weight=tip_weight,
                        terminal_tip_velocity_weight=velocity_weight)
    flights = [nominal_flight(solution)]
    for label, policy in (("open loop", OpenLoopPolicy(solution)), ("LQR", tracker)):
        flights.append(fly(policy, label, gusts="paper", env_id=env_id, env_kwargs=env_kwargs))
    print(f"\nthe paper's two gusts, {env_id} ({args.mode} LQR, Q = 10 I, R = I, terminal tip weights "
          f"{tip_weight:g} (position), {velocity_weight:g} (velocity)):")
    print(f"  {'':14}{'miss (m)':>10}{'paper (m)':>11}{'speed (m/s)':>13}{'touchdown (s)':>15}{'cost J':>9}  end")
    for flight, paper in zip(flights[1:], (PAPER["open_loop_miss"], PAPER["lqr_miss"])):
        info = flight.info
        print(f"  {flight.label:14}{flight.miss_distance:10.2f}{paper:11.2f}"
              f"{info.get('touchdown_speed', float('nan')):13.2f}{info['time']:15.1f}"
              f"{info['cost_J']:9.4f}  {info['termination_reason'] or 'time limit'}"
              f"{'' if info['is_success'] else ' (no success)'}")
    for path in plot_paper_figures(flights, args.figures, target=solution.target):
        print(f"wrote {path}")
    if solution.touchdown == "fly-through" and env_id == ENV_ID:  # the paper's experiment: its table's gust rows
        from baselines.experiment import COMPARISON_FILE, track_comparison, write_comparison

        measured = {flight.label: flight for flight in flights[1:]}
        if tip_weight or velocity_weight:  # not the paper's tracker: its row stays as it was
            measured.pop("LQR")
        path = write_comparison(Path(args.results_dir) / COMPARISON_FILE, solution.constraints,
                                track_comparison(measured, args.mode))
        print(f"wrote {path} (the {solution.constraints} column's gust rows)")
    if args.random_gusts:
        _random_gust_trackers(args)
    return 0


def _random_gust_trackers(args) -> None:
    from baselines.experiment import TRACKER_FILE, random_gust_trackers, write_trackers

    seeds = range(args.seed, args.seed + args.random_gusts)
    print(f"\nthe trackers on {len(seeds)} random-gust episodes of CableRendezvous-v0 (seeds {seeds.start}.."
          f"{seeds.stop - 1}, the env's defaults):")
    print(f"  {'tracker':32}{'margin (m)':>11}{'success':>9}{'median miss':>13}{'p95 miss':>10}{'touchdown (s)':>15}")

    def report(row):
        print(f"  {row['tracker']:32}{row['safety_margin_m']:11g}{row['success_rate']:9.0%}"
              f"{row['miss_median_m']:11.3g} m{row['miss_p95_m']:8.3g} m{row['touchdown_mean_s']:15.2f}", flush=True)

    rows = random_gust_trackers(seeds, report=report)
    path = write_trackers(Path(args.results_dir) / TRACKER_FILE, rows)
    print(f"wrote {path}")


def delivery(args) -> int:
    from baselines.delivery import TRADEOFF_LIMITS, touchdown_tradeoff, write_tradeoff

    limits = TRADEOFF_LIMITS if args.limits is None else tuple(args.limits)
    bad = [limit for limit in limits if not limit > 0]  # NaN fails this too
    if bad:
        raise SystemExit(f"--limits must be speeds > 0 m/s (or inf), got {bad}")
    rows, solutions = touchdown_tradeoff(limits, processes=args.processes)
    print(f"  {'touchdown':12}{'limit (m/s)':>12}{'J':>10}{'t_f (s)':>9}{'speed (m/s)':>13}{'max l (m)':>11}"
          f"{'climb (m)':>11}{'error %':>9}")
    for row in rows:
        limit = "" if row["limit_m_s"] == "" else f"{row['limit_m_s']:g}"
        print(f"  {row['touchdown']:12}{limit:>12}{row['cost_J']:10.4f}{row['final_time_s']:9.2f}"
              f"{row['touchdown_speed_m_s']:13.2f}{row['max_cable_m']:11.0f}{row['max_climb_m']:11.0f}"
              f"{row['reintegration_error_percent']:9.4f}")
    for path in write_tradeoff(rows, solutions, args.output_dir):
        print(f"wrote {path}")
    if args.episodes:
        _delivery_baselines(args)
    return 0


def _delivery_baselines(args) -> None:
    from baselines.delivery import FIRST_SEED, delivery_baselines, delivery_policies, rows_csv, summarize
    from baselines.optimum_cache import nominal_optimum
    from towcable_env import DELIVERY_ENV_ID
    from towcable_env.delivery_env import DELIVERY_SPEED_LIMIT
    from towcable_env.files import write_text_atomically

    # the delivery's optimum: kept, the ladder above (TRADEOFF_LIMITS) solved it
    soft = nominal_optimum(touchdown="soft", max_touchdown_speed=DELIVERY_SPEED_LIMIT)
    seeds = range(FIRST_SEED, FIRST_SEED + args.episodes)
    print(f"\nthe baselines about the {DELIVERY_SPEED_LIMIT:g} m/s optimum in {DELIVERY_ENV_ID}: the paper's gusts, "
          f"then random gusts on "
          f"seeds {seeds.start}..{seeds.stop - 1}")
    rows = delivery_baselines(delivery_policies(soft, nmpc=not args.no_nmpc), seeds)
    summary = summarize(rows)
    print(f"  {'policy':22}{'success':>9}{'95 % CI':>15}{'p95 miss':>10}{'p95 speed':>11}{'J (succ.)':>11}"
          f"{'s/episode':>11}   paper's gusts")
    for entry in summary:
        print(f"  {entry['policy']:22}{entry['success_rate']:9.0%}{entry['success_low']:8.0%}-{entry['success_high']:<6.0%}"
              f"{entry['p95_miss_m']:10.2f}{entry['p95_speed_m_s']:11.2f}{entry['mean_J_successes']:11.4f}"
              f"{entry['wall_s_per_episode']:11.1f}   {entry['paper_miss_m']:.2f} m, {entry['paper_speed_m_s']:.2f} m/s"
              f"{'' if entry['paper_success'] else ' (' + entry['paper_end'] + ', no success)'}")
    directory = Path(args.output_dir)
    write_text_atomically(directory / "delivery_episodes.csv", rows_csv(rows, list(rows[0])))
    write_text_atomically(directory / "delivery_baselines.csv", rows_csv(summary, list(summary[0])))
    print(f"wrote {directory / 'delivery_episodes.csv'}\nwrote {directory / 'delivery_baselines.csv'}")


def robustness(args) -> int:
    from agents.robustness import main as robustness_main

    return robustness_main(args)


def fidelity(args) -> int:
    from agents.fidelity import main as fidelity_main

    return fidelity_main(args)


def task(args) -> int:
    from agents.tasks import TASKS, main as task_main

    if args.env_id is not None and args.env_id not in TASKS:
        args.parser_error(f"argument ENV_ID: {args.env_id!r} is not a task; the tasks: {', '.join(TASKS)}")
    if args.no_baselines and not args.model:
        args.parser_error("argument --no-baselines: flies only the --model files; give at least one")
    return task_main(args)


def train(args) -> int:
    from agents.train import main as train_main

    return train_main(args)


SEED_RANGE_FORM = ("START:STOP, two integers 0 <= START <= STOP (Python slice: START included, STOP excluded), "
                   "e.g. 1000:1100")


def seed_range(text: str) -> range:
    """``--seeds START:STOP`` as ``range(START, STOP)``; argparse reports anything else with the allowed form."""
    start, colon, stop = text.partition(":")
    try:
        first, last = int(start), int(stop)
    except ValueError:
        first = last = None
    if not colon or first is None or not 0 <= first <= last:
        raise argparse.ArgumentTypeError(f"invalid seed range {text!r}: expected {SEED_RANGE_FORM}")
    return range(first, last)


def nonnegative_int(text: str) -> int:
    """An integer >= 0 (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"invalid value {text!r}: expected an integer >= 0")
    return value


def warmup(args) -> int:
    """Compile (or load from the cache) every kernel by stepping a one-row vector env."""
    import numpy as np

    from towcable_env import jit
    from towcable_env.vector_env import CableRendezvousVectorEnv

    usable = jit.cache_is_usable()
    started = time.perf_counter()
    envs = CableRendezvousVectorEnv(num_envs=1)
    envs.reset(seed=0)
    envs.step(np.zeros((1, 3), dtype=np.float32))
    envs.close()
    seconds = time.perf_counter() - started
    where = f"cached in {jit.CACHE_DIRECTORY}" if usable else f"not cached: {jit.CACHE_DIRECTORY} cannot be written"
    print(f"kernels ready in {seconds:.1f} s, {where}")
    return 0


def positive_int(text: str) -> int:
    """An integer >= 1 (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"invalid value {text!r}: expected an integer >= 1")
    return value


def cable_links(text: str) -> int:
    """A cable's number of links, as the env allows them (argparse type; the env's own check)."""
    from towcable_env.chain import check_env_links

    try:
        return check_env_links(int(text))
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"invalid value {text!r}: {error}") from None


def _study_policy_arguments(parser: argparse.ArgumentParser, output_dir: str) -> None:
    """A study's choice of policies, its output directory and its progress bar (robustness, fidelity)."""
    parser.add_argument("--no-nmpc", action="store_true", help="leave NMPC out (about 2 s an episode)")
    parser.add_argument("--no-shipped", action="store_true", help="leave out agents/trained/ppo.zip, sac.zip")
    parser.add_argument("--model", nargs="*", default=[], help="more SB3 model files (.zip)")
    parser.add_argument("--output-dir", default=output_dir,
                        help="CSV, Markdown, PNG and the finished jobs (default: %(default)s)")
    parser.add_argument("--no-progress-bar", action="store_true")


def docs(args) -> int:
    from towcable.docs import main as docs_main

    return docs_main(args)


def compare(args) -> int:
    if args.seeds is not None and (args.episodes is not None or args.seed is not None):
        args.parser_error(f"--seeds {args.seeds.start}:{args.seeds.stop} replaces --episodes/--seed; "
                          "give one or the other")
    from agents.compare import main as compare_main

    return compare_main(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="towcable", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)

    demo_parser = commands.add_parser("demo", help="one episode flown by the LQR tracker; prints it, saves a frame")
    demo_parser.add_argument("--gusts", choices=("paper", "none"), default="paper")
    demo_parser.add_argument("--seed", type=int, default=0)
    demo_parser.add_argument("--frame", default="demo_frame.png", help="PNG of a rendered frame (default: %(default)s)")
    demo_parser.add_argument("--frame-time", type=float, default=20.0, help="when to take it, s (default: %(default)s)")
    demo_parser.add_argument("--nodes", type=int, nargs="+", default=[30, 50, 70, 90], help="mesh continuation")
    demo_parser.add_argument("--guess", type=float, default=35.0, help="final-time guess, s (default: %(default)s)")
    demo_parser.set_defaults(run=demo)

    def solver_options(sub):
        sub.add_argument("--constraints", choices=("operational", "paper"), default="operational",
                         help="docs/model.md's operational problem, or the paper's bare one (default: %(default)s)")
        sub.add_argument("--nodes", type=int, nargs="+", default=[30, 50, 70, 90], help="mesh continuation")
        sub.add_argument("--guesses", type=float, nargs="+", default=[25, 30, 35, 40, 45],
                         help="final-time guesses, s")
        sub.add_argument("--processes", type=int, default=None, help="worker processes for the starts")
        sub.add_argument("--figures", default="figures", help="directory for the PNG figures (default: %(default)s)")
        sub.add_argument("--touchdown", choices=("fly-through", "soft"), default="fly-through",
                         help="the paper's ending (rates zero), or a delivery: the tip's ground speed bounded "
                              "(default: %(default)s)")
        sub.add_argument("--max-touchdown-speed", type=float, default=None, metavar="V",
                         help="with --touchdown soft: the limit, m/s ('inf': the rates free; default 5)")
        sub.add_argument("--results-dir", default="outputs/paper",
                         help="CSV tables: paper_comparison.csv, ours beside the paper's figures, one column per "
                              "--constraints (docs/results for the site; default: %(default)s)")

    solve_parser = commands.add_parser("solve", help="the LGL pseudospectral optimum, with the paper's figures")
    solver_options(solve_parser)
    solve_parser.add_argument("--output", default="solution.npz", help="solution file (default: %(default)s)")
    solve_parser.set_defaults(run=solve)

    track_parser = commands.add_parser("track", help="the paper's two gusts, open loop and with the LQR tracker")
    solver_options(track_parser)
    track_parser.add_argument("--solution", default="solution.npz",
                              help="solution file from `towcable solve` (solved afresh if absent)")
    track_parser.add_argument("--mode", choices=("finite-horizon", "frozen-time"), default="finite-horizon")
    track_parser.add_argument("--terminal-tip-weight", type=float, default=None,
                              help="LQR terminal weight on the tip position (default 0, the paper's; 1e6 for soft)")
    track_parser.add_argument("--terminal-tip-velocity-weight", type=float, default=None,
                              help="LQR terminal weight on the tip velocity (default 0; 1e4 for soft)")
    track_parser.add_argument("--random-gusts", type=nonnegative_int, default=0, metavar="EPISODES",
                              help="also fly the trackers of baselines.experiment.TRACKER_VARIANTS (margins 1-60 m, "
                                   "terminal tip weights 0-1e6) on this many random-gust episodes: "
                                   "tracker_random_gusts.csv (default: %(default)s)")
    track_parser.add_argument("--seed", type=nonnegative_int, default=1000,
                              help="first seed of the random-gust episodes (default: %(default)s)")
    track_parser.set_defaults(run=track)

    train_parser = commands.add_parser("train", help="train PPO, SAC or TQC (plain; --residual: on the LQR tracker)")
    train_parser.add_argument("--algo", choices=("ppo", "sac", "tqc", "ppo_lstm"), required=True,
                              help="PPO, SAC, or sb3-contrib's TQC or RecurrentPPO (ppo_lstm, rl-baselines3-zoo's name)")
    train_parser.add_argument("--seed", type=int, default=0)
    train_parser.add_argument("--n-timesteps", type=int, default=None, help="overrides the YAML's n_timesteps")
    train_source = train_parser.add_mutually_exclusive_group()
    train_source.add_argument("--hyperparams", default=None,
                              help="rl-baselines3-zoo YAML with a towcable: section (default: "
                                   "agents/hyperparams/<algo>.yml, a plain policy)")
    train_source.add_argument("--residual", action="store_true",
                              help="a residual on the LQR tracker: agents/hyperparams/<algo>_residual.yml")
    train_parser.add_argument("--log-dir", default="runs", help="runs go to <log-dir>/<algo>_seed<S> (default: %(default)s)")
    train_parser.add_argument("--eval-freq", type=int, default=None, help="env steps between evaluations")
    train_parser.add_argument("--n-eval-episodes", type=int, default=None)
    train_parser.add_argument("--final-eval-episodes", type=int, default=200,
                              help="episodes of the final evaluation, on the task's test seeds (agents.tasks: "
                                   "2000.. for the any-start task), else seeds 1000.. (default: %(default)s)")
    train_parser.add_argument("--max-minutes", type=float, default=None, help="stop training this many minutes after the run starts (demonstrations included)")
    train_parser.add_argument("--no-progress-bar", action="store_true")
    train_parser.set_defaults(run=train)

    compare_parser = commands.add_parser("compare", help="every policy on one seeded scenario set, paired statistics")
    compare_parser.add_argument("--seeds", type=seed_range, default=None, metavar="START:STOP",
                                help="random-gust episode seeds, range(START, STOP) (default: 1000:1100)")
    compare_parser.add_argument("--episodes", type=nonnegative_int, default=None,
                                help="shorthand: --seeds SEED:SEED+EPISODES (default 100 episodes)")
    compare_parser.add_argument("--seed", type=nonnegative_int, default=None, help="first seed of them (default 1000)")
    compare_parser.add_argument("--reference", default=None, metavar="LABEL",
                                help="paired comparison of every policy against this one (its label or a unique part "
                                     "of it, e.g. LQR or margin); default: every pair")
    compare_parser.add_argument("--model", nargs="*", default=[], help="more SB3 model files (.zip) to compare")
    compare_parser.add_argument("--start-seeds", type=seed_range, default=None, metavar="START:STOP",
                                help="seeds of the second set, random targets and starts with random gusts "
                                     "(default: 2000:2050; 0:0 for none)")
    compare_parser.add_argument("--no-regret", action="store_true",
                                help="skip the clairvoyant optimum J* of every random episode (and regret J - J*)")
    compare_parser.add_argument("--no-nmpc", action="store_true", help="leave out the NMPC baseline (about 3 s an episode)")
    compare_parser.add_argument("--processes", type=positive_int, default=None,
                                help="worker processes for the clairvoyant optima (default: the CPU count)")
    compare_parser.add_argument("--no-shipped", action="store_true", help="leave out agents/trained/ppo.zip, sac.zip")
    compare_parser.add_argument("--output-dir", default="outputs/compare", help="CSV, Markdown and PNG (default: %(default)s)")
    compare_parser.add_argument("--no-progress-bar", action="store_true")
    compare_parser.set_defaults(run=compare, parser_error=compare_parser.error)

    task_parser = commands.add_parser("task", help="the task suite: the baselines (and any model) on a task's test "
                                                   "seeds, paired against its teacher")
    task_which = task_parser.add_mutually_exclusive_group(required=True)
    task_which.add_argument("env_id", nargs="?", default=None, metavar="ENV_ID",
                            help="the task's env id (agents.tasks.TASKS: the rendezvous, any start, robust)")
    task_which.add_argument("--all", action="store_true", help="every task, and <output-dir>/tasks.csv")
    task_parser.add_argument("--episodes", type=positive_int, default=None,
                             help="the first this many of the task's 200 test seeds (default: all)")
    task_parser.add_argument("--model", nargs="*", default=[], help="SB3 model files (.zip) to fly beside them")
    task_parser.add_argument("--no-nmpc", action="store_true", help="leave out NMPC (and the adaptive NMPC)")
    task_parser.add_argument("--no-baselines", action="store_true",
                             help="fly only the --model files (an ablation: pair them with --reference)")
    task_parser.add_argument("--reference", default=None, metavar="LABEL",
                             help="pair every policy with this one (its label or a unique part of it; a model's "
                                  "label is its file's stem, or where stems repeat the tail of its path that tells them apart); "
                                  "default: the task's teacher")
    task_parser.add_argument("--output-dir", default="outputs/tasks", help="per task, a directory (default: %(default)s)")
    task_parser.add_argument("--no-progress-bar", action="store_true")
    task_parser.set_defaults(run=task, parser_error=task_parser.error)

    delivery_parser = commands.add_parser("delivery", help="the soft touchdown's price: optima against the speed "
                                                           "limit, CSV and figure")
    delivery_parser.add_argument("--limits", type=float, nargs="+", default=None, metavar="V",
                                 help="touchdown-speed limits, m/s ('inf' allowed; default: 5 10 15 20 30 50 inf)")
    delivery_parser.add_argument("--processes", type=positive_int, default=None,
                                 help="worker processes for each optimum's starts")
    delivery_parser.add_argument("--output-dir", default="outputs/delivery", help="CSV and PNG (default: %(default)s)")
    delivery_parser.add_argument("--episodes", type=nonnegative_int, default=0,
                                 help="also fly the baselines about the 5 m/s optimum in CableDelivery-v0 on this many "
                                      "random-gust seeds from 1000, and the paper's gusts (default: %(default)s)")
    delivery_parser.add_argument("--no-nmpc", action="store_true", help="leave soft NMPC out of the baselines")
    delivery_parser.set_defaults(run=delivery)

    robustness_parser = commands.add_parser(
        "robustness", help="Monte-Carlo study: every policy from calm air to severe Dryden turbulence, physics "
                           "randomization off and on")
    robustness_parser.add_argument("--episodes", type=positive_int, default=200, help="per cell (default: %(default)s)")
    robustness_parser.add_argument("--seed", type=nonnegative_int, default=3000,
                                   help="first seed (default: %(default)s; no training or selection used these)")
    robustness_parser.add_argument("--levels", nargs="+", choices=("none", "light", "moderate", "severe"),
                                   default=["none", "light", "moderate", "severe"])
    robustness_parser.add_argument("--physics", nargs="+", choices=("off", "on"), default=["off", "on"],
                                   help="physics randomization off, on or both (default: both)")
    where = robustness_parser.add_mutually_exclusive_group()
    where.add_argument("--processes", type=positive_int, default=None,
                       help="worker processes (default: the CPU count)")
    where.add_argument("--ray", default=None, metavar="ADDRESS",
                       help="run the jobs on a Ray cluster instead, one task of one CPU each: ray.init(address=...), "
                            "'auto' a running cluster, 'local' a new one here, HOST:PORT or ray://HOST:PORT "
                            "(needs the rllib extra: pip install -e '.[rllib]')")
    robustness_parser.add_argument("--reference", default=None, metavar="LABEL",
                                   help="pair every policy with this one (a label or a unique part of one) per cell: "
                                        "exact McNemar p and paired differences of miss and J (default: NMPC; "
                                        "with --no-nmpc the first policy, the open loop)")
    robustness_parser.add_argument("--rows", nargs="+", default=[], metavar="NAME",
                                   help="optional rows after the default policies, by name (agents.robustness."
                                        "OPTIONAL_ROWS: clairvoyant, clairvoyant-env, oracle, adaptive-hard, adaptive-penalty, ...)")
    robustness_parser.add_argument("--ceiling", default=None, metavar="LABEL",
                                   help="the row whose success is the ceiling of the gap_closed column, (success - "
                                        "reference) / (ceiling - reference), a label or a unique part of one "
                                        "(default: the clairvoyant replay when flown, else no ceiling)")
    _study_policy_arguments(robustness_parser, "outputs/robustness")
    robustness_parser.add_argument("--cells-dir", default=None, metavar="DIR",
                                   help="where the finished jobs are kept and resumed from, under their keys "
                                        "(default: OUTPUT_DIR/cells)")
    robustness_parser.add_argument("--kept-only", action="store_true",
                                   help="fly nothing: summarize the (policy, cell) pairs whose jobs are all kept, "
                                        "naming those left out (a long study read while it runs)")
    robustness_parser.set_defaults(run=robustness)

    fidelity_parser = commands.add_parser(
        "fidelity", help="the reality gap: every policy designed on two links flown on a cable of N links under "
                         "random gusts, paired against itself on two")
    fidelity_parser.add_argument("--links", nargs="+", type=cable_links, default=[2, 4, 8, 16], metavar="N",
                                 help="the cables flown, 2 to 32 links each (default: %(default)s)")
    fidelity_parser.add_argument("--episodes", type=positive_int, default=50, help="per N (default: %(default)s)")
    fidelity_parser.add_argument("--seed", type=nonnegative_int, default=6000,
                                 help="first seed (default: %(default)s; no training or selection used these)")
    fidelity_parser.add_argument("--rows", nargs="+", default=[], metavar="NAME",
                                 help="optional rows after the default policies (the robustness study's: "
                                      "adaptive-hard, adaptive-penalty, oracle, ...)")
    fidelity_parser.add_argument("--processes", type=positive_int, default=None,
                                 help="worker processes (default: the CPU count)")
    _study_policy_arguments(fidelity_parser, "outputs/fidelity")
    fidelity_parser.set_defaults(run=fidelity)

    warmup_parser = commands.add_parser("warmup", help="compile the environment's kernels into the cache now "
                                                       "(TOWCABLE_CACHE_DIR chooses where)")
    warmup_parser.set_defaults(run=warmup)

    docs_parser = commands.add_parser("docs", help="build the documentation site from docs/ (needs the docs extra: "
                                                   "pip install -e '.[docs]'), warnings as errors")
    docs_parser.add_argument("--output", default=None, metavar="DIR",
                             help="where the site goes (default: docs/_build/<builder>)")
    docs_parser.add_argument("--builder", default="html", help="Sphinx builder (default: %(default)s)")
    docs_parser.add_argument("--no-strict", action="store_true", help="warnings are not errors")
    docs_parser.add_argument("--animations-only", action="store_true",
                             help="only (re)make the environment pages' GIFs in docs/_generated/animations "
                                  "(made again where their key changed)")
    docs_parser.set_defaults(run=docs)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
