"""Every policy through one loop, on the same seeded scenario sets, with paired statistics and regret.

    towcable compare [--seeds 1000:1100] [--start-seeds 2000:2050] [--reference LABEL] [--model PATH ...]
                     [--no-regret] [--no-nmpc] [--processes N] [--output-dir outputs/compare]

Scenarios: the paper's two gusts (``reset`` option ``gusts="paper"``), no gusts
(``"none"``), one random-gust episode (the default gusts) per seed of ``seeds``
(default ``range(1000, 1100)``, the episodes a single env reset with those seeds gives;
the CLI's ``--seeds START:STOP`` is ``range(START, STOP)``) and, with ``start_seeds``, one
episode with a random target and start per seed (:data:`RANDOM_START_KWARGS`). Policies:
the open-loop optimum, the LQR tracker, the LQR tracker on the optimum solved with a 30 m
safety margin and a terminal tip weight (the residual agents' base), each about the
episode's own optimum (:class:`baselines.scenario_policies.ScenarioPolicy`), NMPC
(``include_nmpc``), the shipped agents (``agents/trained/ppo.zip``, ``sac.zip``, if
present) and any model file given. All episodes of a scenario run in one native vector
env (:func:`agents.episodes.run_episodes`), every policy's ``predict`` called on the whole
batch of running episodes, with SB3's recurrent ``state`` and ``episode_start`` (one
controller per episode for the baselines that plan). The baselines fly
``CableRendezvous-v0``; each agent flies the env of its metadata (its ``env_id``, a
variant of the rendezvous, and its ``env_kwargs``: time limit, reward, ...), a model
trained on another env (``CableDelivery-v0``) is a ``ValueError`` before any episode;
the scenario's arguments (:data:`agents.episodes.SCENARIO_KWARGS`: gusts, turbulence,
physics, start and target) are the same for every policy. With ``regret``, the
clairvoyant optimum J* of every random episode (:mod:`baselines.clairvoyant`, in worker
processes, kept on disk) and each successful episode's regret ``J - J*``, J up to the
touchdown instant.

Per policy and scenario (``comparison.csv``, ``comparison.md``): success rate with its 95 %
Wilson interval, miss distance (mean, median, 95th percentile; at touchdown or the
episode's end), rendezvous time (mean touchdown time, over the episodes that touched
down), control effort (the integral of the squared normalized action, ``sum |a|^2 dt``,
s), the paper's cost J (``info["cost_J"]``) and wall time per decision (µs per
observation, from the batched ``predict`` calls).

Per episode (``episodes.csv``): seed, success, miss distance, touchdown, end time,
termination reason (``info["termination_reason"]``; ``"time limit"`` for a truncation
without one), cost J and effort.

Paired, on the same seeds (``paired.csv``, ``paired.md``; every scenario with at least two
episodes): each policy against ``reference`` (or, without one, every later policy against
every earlier one): both success rates, their difference, the discordant pairs and the
exact McNemar p-value, and the mean paired difference (policy minus reference) of cost J
and of miss distance with 95 % paired-t intervals (:mod:`agents.statistics`).

The tables are printed; ``tip_paths_paper.png`` and ``miss_distribution.png`` go to
the output directory too.
"""
from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

import towcable_env  # noqa: F401
from agents.env_ids import DEFAULT_ENV_ID
from agents.episodes import (EPISODE_COLUMNS, SCENARIO_KWARGS, SUMMARY_COLUMNS, EpisodeResults, episode_env,
                             run_episodes)
from agents.statistics import paired_columns
from baselines.experiment import decorate_side_view
from towcable_env import model as cable_model
from towcable_env.files import save_figure_atomically, write_rows_atomically, write_text_atomically

TRAINED_DIR = Path(__file__).resolve().parent / "trained"
# The residual agents' base tracker: the optimum solved 30 m above the pull-out floor,
# tracked with a terminal tip weight (baselines.lqr.LQRTracker).
MARGIN_LQR = 30.0
TIP_WEIGHT_LQR = 1e6
SHIPPED = (("PPO", "ppo.zip"), ("SAC", "sac.zip"))
DEFAULT_SEEDS = range(1000, 1100)
CLAIRVOYANT_COLUMNS = ("scenario", "seed", "cost_J_star", "final_time_s", "status")
PAIRED_COLUMNS = ("scenario", "policy", "reference", "pairs", "success_rate", "reference_success_rate",
                  "success_diff", "policy_only", "reference_only", "mcnemar_p",
                  "cost_J_diff_mean", "cost_J_diff_low", "cost_J_diff_high",
                  "miss_diff_mean_m", "miss_diff_low_m", "miss_diff_high_m", "miss_pairs")


def default_policies(models=(), include_shipped=True, include_margin_lqr=None,
                     include_nmpc=False) -> list[tuple[str, object]]:
    """(label, policy): open loop, LQR, the tuned LQR, NMPC (``include_nmpc``), the shipped agents present,
    then each model file.

    The baselines fly each episode's own optimum (:class:`baselines.scenario_policies.ScenarioPolicy`),
    so random targets and starts are flown too. A model file that is missing raises
    ``FileNotFoundError``, one that is not a model ``ValueError``. ``include_margin_lqr`` defaults
    to ``include_shipped``.
    """
    if include_margin_lqr is None:
        include_margin_lqr = include_shipped
    from baselines.scenario_policies import ScenarioPolicy

    from agents.loading import load_agent

    policies = [("open loop", ScenarioPolicy("open-loop")), ("LQR", ScenarioPolicy("lqr"))]
    if include_margin_lqr:
        policies.append((f"LQR ({MARGIN_LQR:g} m margin, tip weight {TIP_WEIGHT_LQR:g})",
                         ScenarioPolicy("lqr", safety_margin=MARGIN_LQR, terminal_tip_weight=TIP_WEIGHT_LQR)))
    if include_nmpc:
        from baselines.mpc import NMPCPolicy

        policies.append(("NMPC (N = 30, every 1 s)", NMPCPolicy()))
    if include_shipped:
        for label, name in SHIPPED:
            if (TRAINED_DIR / name).exists():
                policies.append((label, load_agent(TRAINED_DIR / name, label=label)))
    return policies + load_models(models)


def load_models(paths) -> list[tuple[str, object]]:
    """(label, agent) per model file, labelled by :func:`model_labels`."""
    from agents.loading import load_agent

    return [(label, load_agent(path)) for label, path in zip(model_labels(paths), paths)]


def model_labels(paths) -> list[str]:
    """A label per model file: its stem, or, where stems repeat, the shortest tail of its path that tells it
    apart (``seed0/best_model`` beside ``seed1/best_model``); ``ValueError`` for two files it cannot tell apart."""
    resolved = [Path(path).resolve() for path in paths]

    def tail(path: Path, depth: int) -> str:
        return "/".join((*path.parts[len(path.parts) - depth:-1], path.stem))

    labels = []
    for index, path in enumerate(resolved):
        others = resolved[:index] + resolved[index + 1:]
        depth = next((depth for depth in range(1, len(path.parts) + 1)
                      if all(tail(other, depth) != tail(path, depth) for other in others)), None)
        if depth is None:
            raise ValueError(f"model file {str(paths[index])!r} cannot be told apart from another by its path (the "
                             f"same file twice, or paths that differ only in the suffix): {[str(p) for p in paths]}")
        labels.append(tail(path, depth))
    return labels


def check_seeds(seeds) -> list[int]:
    """The random-gust episode seeds as a list of ints; each must be an integer >= 0, none repeated."""
    values = list(seeds)
    bad = [s for s in values if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0]
    if bad:
        raise ValueError(f"seeds must be integers >= 0, got {bad[0]!r}")
    if len(set(values)) != len(values):
        raise ValueError(f"seeds must not repeat, got {values!r}")
    return [int(s) for s in values]


def seeds_label(seeds) -> str:
    """``seeds 1000..1099`` for a run of consecutive seeds, else ``N seeds``."""
    if seeds and list(seeds) == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"seeds {seeds[0]}..{seeds[-1]}"
    return f"{len(seeds)} seeds"


def resolve_reference(labels, reference: str | None) -> str | None:
    """The policy label ``reference`` names: itself, else the one label containing it (case-insensitive)."""
    if reference is None or reference in labels:
        return reference
    matches = [label for label in labels if reference.lower() in label.lower()]
    if len(matches) != 1:
        found = "matches several" if matches else "matches none"
        raise ValueError(f"reference {reference!r} {found} of the policies {list(labels)!r}; "
                         "give a label or a part of exactly one")
    return matches[0]


#: The second scenario set: random targets and starts (the env's default ranges).
RANDOM_START_KWARGS = {"randomize_target": True, "randomize_initial_state": True}
DEFAULT_START_SEEDS = range(2000, 2050)


def attach_regret(results, processes: int | None = None, progress: bool = True) -> list[dict]:
    """Solve the clairvoyant optimum J* of every episode of ``results`` that has scenarios (once per
    scenario set and seed, in worker processes, kept on disk) and set each result's ``cost_J_star``.

    Returns one row per solved episode (``scenario``, ``seed``, ``cost_J_star``, ``final_time_s``, ``status``).
    """
    from baselines.clairvoyant import clairvoyant_costs

    rows = []
    for name in dict.fromkeys(r.scenario for r in results if r.scenarios is not None):
        group = [r for r in results if r.scenario == name]
        first = group[0]
        solved = clairvoyant_costs(first.scenarios, processes=processes, progress=progress)
        star = np.array([entry["cost"] for entry in solved])
        for result in group:
            if not np.array_equal(result.seeds, first.seeds):
                raise ValueError(f"{result.policy!r} ran other seeds on {name!r} than {first.policy!r}")
            result.cost_J_star = star
        rows += [{"scenario": name, "seed": int(seed), "cost_J_star": entry["cost"],
                  "final_time_s": entry["final_time"], "status": entry["status"]}
                 for seed, entry in zip(first.seeds, solved)]
    return rows


def compare(policies, episodes: int | None = None, seed: int | None = None, output_dir="outputs/compare",
            progress: bool = True, plots: bool = True, seeds=None, reference: str | None = None,
            start_seeds=None, regret: bool = False, processes: int | None = None) -> list[dict]:
    """Run ``policies`` [(label, policy)] on the scenario sets; write CSV/Markdown/plots; return the summary rows.

    The random-gust episodes are seeded ``seeds`` (default ``range(1000, 1100)``); ``episodes`` and
    ``seed`` are the older spelling, ``range(seed, seed + episodes)`` (defaults 100 and 1000), and
    cannot be combined with ``seeds``. ``start_seeds``: a second set, random gusts with random
    targets and starts (:data:`RANDOM_START_KWARGS`), one episode per seed (None: not run).
    ``reference``: the label (or a unique part of it) that the paired comparison sets every other
    policy against; ``None``: every pair of policies. ``regret``: solve every random episode's
    clairvoyant optimum J* (``processes`` workers, default the CPU count; kept on disk) and report
    ``J - J*``.
    """
    from tqdm.auto import tqdm

    if seeds is not None and (episodes is not None or seed is not None):
        raise ValueError("give either seeds or episodes/seed, not both")
    if seeds is None:
        first = 1000 if seed is None else seed
        seeds = range(first, first + (100 if episodes is None else episodes))
    seeds = check_seeds(seeds)
    start_seeds = check_seeds(start_seeds) if start_seeds is not None else []
    labels = [label for label, _ in policies]
    repeated = sorted({label for label in labels if labels.count(label) > 1})
    if repeated:
        raise ValueError(f"policy labels must be distinct (the paired comparison matches them), repeated: {repeated}")
    reference = resolve_reference(labels, reference)
    for _, policy in policies:  # each agent flies its own env, which must be the rendezvous: checked before any
        episode_env(policy, DEFAULT_ENV_ID)
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    # Every scenario argument set, the same for every policy (an agent's own values would give it other episodes).
    fixed, random_starts = dict(SCENARIO_KWARGS), {**SCENARIO_KWARGS, **RANDOM_START_KWARGS}
    scenarios = [("paper gusts", [0], {"gusts": "paper"}, fixed), ("no gusts", [0], {"gusts": "none"}, fixed)]
    if seeds:
        scenarios.append((f"random gusts ({seeds_label(seeds)})", seeds, None, fixed))
    if start_seeds:
        scenarios.append((f"random targets and starts ({seeds_label(start_seeds)})", start_seeds, None,
                          random_starts))
    total = len(policies) * sum(len(s) for _, s, _, _ in scenarios)
    bar = tqdm(total=total, desc="episodes", unit="ep", disable=not progress)
    results: list[EpisodeResults] = []
    try:
        for label, policy in policies:
            for name, scenario_seeds, options, env_kwargs in scenarios:
                if hasattr(policy, "reset"):
                    policy.reset()  # per-episode baselines: a fresh set of controllers per scenario set
                result = run_episodes(policy, scenario_seeds, options, env_kwargs=env_kwargs, label=label,
                                      scenario=name, record_tips=name == "paper gusts", progress=bar,
                                      env_id=DEFAULT_ENV_ID)
                if not name.startswith("random"):
                    result.scenarios = None  # regret on the random sets only
                results.append(result)
                if hasattr(policy, "solve_statistics"):
                    print(f"{label} on {name}: {policy.solve_statistics()}")
    finally:
        bar.close()
    if regret:
        write_csv(attach_regret(results, processes, progress), output_dir / "clairvoyant.csv", CLAIRVOYANT_COLUMNS)
    rows = [r.summary() for r in results]
    write_csv(rows, output_dir / "comparison.csv", SUMMARY_COLUMNS)
    write_csv([row for r in results for row in r.episode_rows()], output_dir / "episodes.csv", EPISODE_COLUMNS)
    paired = paired_comparisons(results, reference)
    write_csv(paired, output_dir / "paired.csv", PAIRED_COLUMNS)
    table = markdown_table(rows)
    paired_table = paired_markdown_table(paired)
    write_text_atomically(output_dir / "comparison.md", table + "\n")
    write_text_atomically(output_dir / "paired.md", paired_table + "\n")
    print(table)
    print("\npaired on the same seeds (policy minus reference; 95 % intervals, exact McNemar p):\n")
    print(paired_table)
    if regret:
        for r in results:
            finite = r.regret[np.isfinite(r.regret)]
            if finite.size:
                print(f"{r.policy} on {r.scenario}: smallest regret {finite.min():+.5f} "
                      f"({int((finite < -1e-3).sum())} episodes below -1e-3)")
    if plots:
        plot_tip_paths([r for r in results if r.scenario == "paper gusts"], output_dir / "tip_paths_paper.png")
        plot_miss_distribution([r for r in results if r.scenario.startswith("random gusts")],
                               output_dir / "miss_distribution.png")
        if regret:
            plot_regret_distribution([r for r in results if r.scenario.startswith("random")],
                                     output_dir / "regret_distribution.png")
    return rows


def paired_row(result: EpisodeResults, reference: EpisodeResults) -> dict:
    """``result`` against ``reference`` on the same seeds of one scenario (``PAIRED_COLUMNS``)."""
    if result.scenario != reference.scenario or not np.array_equal(result.seeds, reference.seeds):
        raise ValueError(f"paired comparison needs the same scenario and seeds: {result.policy!r} on "
                         f"{result.scenario!r} against {reference.policy!r} on {reference.scenario!r}")
    return {"scenario": result.scenario, "policy": result.policy, "reference": reference.policy,
            "success_rate": float(result.success.mean()), "reference_success_rate": float(reference.success.mean()),
            **paired_columns(result.success, reference.success, result.miss, reference.miss, result.cost_J,
                             reference.cost_J)}


def paired_comparisons(results, reference: str | None = None) -> list[dict]:
    """Paired rows for every scenario with at least two episodes.

    Each policy against the policy labelled ``reference``, or, with ``None``, every later policy
    against every earlier one (in the order of ``results``).
    """
    rows = []
    scenarios = list(dict.fromkeys(r.scenario for r in results))
    for scenario in scenarios:
        group = [r for r in results if r.scenario == scenario]
        if min(r.success.size for r in group) < 2:
            continue
        if reference is None:
            pairs = [(later, earlier) for earlier, later in itertools.combinations(group, 2)]
        else:
            base = [r for r in group if r.policy == reference]
            if not base:
                raise ValueError(f"reference {reference!r} is none of the policies {[r.policy for r in group]!r}")
            pairs = [(r, base[0]) for r in group if r is not base[0]]
        rows.extend(paired_row(result, base_result) for result, base_result in pairs)
    return rows


def write_csv(rows, path, columns=SUMMARY_COLUMNS) -> None:
    write_rows_atomically(path, rows, columns, float_format=str)


def _percent_interval(low: float, high: float) -> str:
    return f"[{100 * low:.0f}, {100 * high:.0f}]"


def markdown_table(rows) -> str:
    header = ("policy", "scenario", "episodes", "success [95 % CI]", "miss mean (m)", "median (m)", "p95 (m)",
              "rendezvous time (s)", "effort (s)", "cost J", "regret J - J* mean", "p95", "µs/decision")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        lines.append("| " + " | ".join([
            r["policy"], r["scenario"], str(r["episodes"]),
            f"{100 * r['success_rate']:.0f} % {_percent_interval(r['success_ci_low'], r['success_ci_high'])}",
            f"{r['miss_mean_m']:.2f}", f"{r['miss_median_m']:.2f}", f"{r['miss_p95_m']:.2f}",
            f"{r['rendezvous_time_mean_s']:.2f}", f"{r['effort_mean_s']:.2f}", f"{r['cost_J_mean']:.3f}",
            _regret_text(r["regret_mean"], r["regret_episodes"], r["episodes"]), _regret_text(r["regret_p95"]),
            f"{r['decision_us']:.1f}"]) + " |")
    return "\n".join(lines)


def _regret_text(value: float, count: int | None = None, episodes: int | None = None) -> str:
    if not np.isfinite(value):
        return "-"
    text = f"{value:.4f}"
    return text + (f" ({count} of {episodes})" if count is not None and count != episodes else "")


def paired_markdown_table(rows) -> str:
    header = ("scenario", "policy", "reference", "pairs", "success (policy / reference)", "difference",
              "discordant (policy only / reference only)", "McNemar p", "Δ cost J [95 % CI]",
              "Δ miss (m) [95 % CI]")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        lines.append("| " + " | ".join([
            r["scenario"], r["policy"], r["reference"], str(r["pairs"]),
            f"{100 * r['success_rate']:.0f} % / {100 * r['reference_success_rate']:.0f} %",
            f"{100 * r['success_diff']:+.0f} pp", f"{r['policy_only']} / {r['reference_only']}",
            f"{r['mcnemar_p']:.3g}",
            f"{r['cost_J_diff_mean']:+.4f} [{r['cost_J_diff_low']:+.4f}, {r['cost_J_diff_high']:+.4f}]",
            f"{r['miss_diff_mean_m']:+.2f} [{r['miss_diff_low_m']:+.2f}, {r['miss_diff_high_m']:+.2f}]"]) + " |")
    return "\n".join(lines)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_tip_paths(results, path) -> None:
    plt = _pyplot()
    figure, axis = plt.subplots(figsize=(8, 4.5))
    for result in results:
        tips = result.tips[0]
        axis.plot(tips[:, 0], tips[:, 1], label=f"{result.policy} (miss {result.miss[0]:.1f} m)")
    decorate_side_view(axis, cable_model.TARGET_POSITION, "Tip paths, the paper's two gusts")
    figure.tight_layout()
    save_figure_atomically(figure, path)


def plot_miss_distribution(results, path) -> None:
    plt = _pyplot()
    figure, axis = plt.subplots(figsize=(7, 4.5))
    for result in results:
        miss = np.sort(np.where(np.isfinite(result.miss), result.miss, 1e4))
        axis.step(np.maximum(miss, 1e-2), np.arange(1, miss.size + 1) / miss.size, where="post",
                  label=f"{result.policy} ({100 * result.success.mean():.0f} % success)")
    axis.axvline(5.0, color="grey", ls="--", lw=1, label="capture radius 5 m")
    axis.set_xscale("log")
    axis.set_xlabel("miss distance (m)")
    axis.set_ylabel("fraction of episodes")
    axis.set_title(results[0].scenario if results else "miss distance")
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8)
    figure.tight_layout()
    save_figure_atomically(figure, path)


def plot_regret_distribution(results, path) -> None:
    """One panel per random scenario set: the distribution of ``J - J*`` per policy (successful episodes)."""
    plt = _pyplot()
    names = list(dict.fromkeys(r.scenario for r in results))
    if not names:
        return
    figure, axes = plt.subplots(1, len(names), figsize=(7 * len(names), 4.5), squeeze=False)
    for axis, name in zip(axes[0], names):
        for result in (r for r in results if r.scenario == name):
            regret = np.sort(result.regret[np.isfinite(result.regret)])
            if regret.size:
                axis.step(np.maximum(regret, 1e-5), np.arange(1, regret.size + 1) / result.success.size,
                          where="post", label=f"{result.policy} (mean {regret.mean():.4f})")
        axis.set_xscale("log")
        axis.set_xlabel("regret J - J* (clairvoyant optimum; 1e-5 and below at the left edge)")
        axis.set_ylabel("fraction of episodes")
        axis.set_title(name)
        axis.grid(alpha=0.3)
        axis.legend(fontsize=8)
    figure.tight_layout()
    save_figure_atomically(figure, path)


def main(args) -> int:
    """``towcable compare``: ``args.seeds`` (a range) or ``args.episodes``/``args.seed``, ``args.reference``,
    ``args.start_seeds``, ``args.no_regret``, ``args.no_nmpc``."""
    policies = default_policies(args.model or (), include_shipped=not args.no_shipped,
                                include_nmpc=not getattr(args, "no_nmpc", False))
    seeds = getattr(args, "seeds", None)
    regret = not getattr(args, "no_regret", False)
    start_seeds = getattr(args, "start_seeds", None)
    start_seeds = DEFAULT_START_SEEDS if start_seeds is None else start_seeds
    compare(policies, episodes=getattr(args, "episodes", None), seed=getattr(args, "seed", None),
            seeds=seeds, reference=getattr(args, "reference", None), output_dir=args.output_dir,
            progress=not args.no_progress_bar, start_seeds=start_seeds, regret=regret,
            processes=getattr(args, "processes", None))
    written = "comparison.csv, comparison.md, episodes.csv, paired.csv, paired.md, tip_paths_paper.png, " \
              "miss_distribution.png" + (", clairvoyant.csv, regret_distribution.png" if regret else "")
    print(f"\nwrote to {Path(args.output_dir)}: {written}")
    return 0
