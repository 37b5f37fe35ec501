"""The reality gap: every policy designed on two links, flown on a cable of N links.

    towcable fidelity [--links 2 4 8 16] [--episodes 50] [--seed 6000] [--rows NAME ...]
                      [--processes N] [--no-nmpc] [--no-shipped] [--model PATH ...]
                      [--output-dir outputs/fidelity]

Every policy here, planned or learned, is designed on the two-link cable of
``docs/model.md``; a 1000 m cable bends along its length. This study flies each of them,
as it is, on the N-link cable (``cable_links=N``, :mod:`towcable_env.chain`: the upper link
reeled, the lower 500 m in ``N - 1`` equal rigid links) under the default random gusts, on
the same seeded episodes for every N (seeds ``seed, seed + 1, ...``; by default 6000..6049,
used by no training, evaluation or selection). The policies are those of the robustness
study (:func:`agents.compare.default_policies`: open loop, both LQR trackers, NMPC, the
shipped agents, any model file, and the optional rows ``--rows``, e.g. the adaptive NMPC),
and the jobs are its jobs (:func:`agents.robustness.robustness_study` with ``cable_links``):
worker processes, a progress bar, and every finished job kept in ``<output-dir>/cells/``
under a key that holds the cable's links, so an interrupted study resumes and changed code
flies again.

Every policy observes the 17 entries of ``CableRendezvous-v0`` whatever N
(:mod:`towcable_env.observation`): for N >= 3 entries 2-3 and 7-8 are the upper link and
the *chord* from its lower end to the tip. A policy that reads them as the two-link
model's lower link (NMPC and the trackers rebuild the two-link state from them,
:func:`towcable_env.observation.state_from_observation`) places the tip 500 m along the
chord, where the bent cable's tip is not; that is part of the gap this study measures, and
:func:`tip_reading_rows` measures it: how far that reading of the tip is from the env's
``info["tip_position"]``, flown open loop on each cable.

Outputs: ``fidelity.csv`` (per policy and N: success rate with its 95 % Wilson interval,
miss median and 95th percentile, mean cost J, touchdowns; and, paired by seed against the
same policy on two links, the exact McNemar p-value with the discordant counts and the mean
paired differences of miss and J with 95 % paired-t intervals, :mod:`agents.statistics`),
``fidelity.md`` (the success table, then the paired table), ``episodes.csv`` (one row per
episode, with its ``cable_links``), ``tip_reading.csv`` (:func:`tip_reading_rows` on the first
seed) and ``fidelity.png`` (success rate and median miss
against N, one curve per policy).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from agents.robustness import EPISODE_COLUMNS as STUDY_EPISODE_COLUMNS
from agents.robustness import robustness_study
from agents.statistics import finite_percentile, paired_columns, wilson_interval
from towcable_env.chain import check_env_links
from towcable_env.files import save_figure_atomically, write_rows_atomically, write_text_atomically
from towcable_env.scenario import EnvConfig

__all__ = ["DEFAULT_LINKS", "DEFAULT_EPISODES", "DEFAULT_SEED", "REFERENCE_LINKS", "EPISODE_COLUMNS",
           "SUMMARY_COLUMNS", "READING_COLUMNS", "fidelity_study", "tip_reading_rows", "summarize", "markdown_table",
           "paired_markdown_table", "plot_fidelity", "main", "COUNTERPARTS", "COUNTERPART_COLUMNS", "counterpart_rows",
           "counterpart_markdown_table"]

DEFAULT_LINKS = (2, 4, 8, 16)
DEFAULT_EPISODES = 50
DEFAULT_SEED = 6000
#: Each policy is paired against itself on the cable it was designed on.
REFERENCE_LINKS = 2
EPISODE_COLUMNS = ("policy", "cable_links", *STUDY_EPISODE_COLUMNS[1:])
PAIRED_COLUMNS = ("reference_links", "pairs", "success_diff", "policy_only", "reference_only", "mcnemar_p",
                  "miss_diff_mean_m", "miss_diff_low_m", "miss_diff_high_m", "cost_J_diff_mean", "cost_J_diff_low",
                  "cost_J_diff_high")
#: :func:`tip_reading_rows`: the tip a two-link reading of the observation gives, minus the env's tip (m).
READING_COLUMNS = ("cable_links", "seed", "steps", "reading_error_max_m", "reading_error_end_m",
                   "reading_error_end_x_m", "reading_error_end_y_m")
SUMMARY_COLUMNS = ("policy", "cable_links", "episodes", "successes", "success_rate", "success_ci_low",
                   "success_ci_high", "miss_median_m", "miss_p95_m", "cost_J_mean", "touchdowns", *PAIRED_COLUMNS)


def check_links(links) -> tuple[int, ...]:
    """``links`` as a tuple of distinct cable link counts, each one the env allows (2 to 32)."""
    values = tuple(links)
    if not values:
        raise ValueError("links must name at least one cable link count, got none")
    checked = tuple(check_env_links(n) for n in values)
    if len(set(checked)) != len(checked):
        raise ValueError(f"links must not repeat, got {list(values)}")
    return checked


def fidelity_study(links=DEFAULT_LINKS, episodes: int = DEFAULT_EPISODES, seed: int = DEFAULT_SEED, models=(),
                   include_shipped: bool = True, include_nmpc: bool = True, processes: int | None = None,
                   output_dir="outputs/fidelity", progress: bool = True, extra_policies=()) -> list[dict]:
    """Every policy on the same seeded random-gust episodes of a cable of each of ``links``; every episode's row
    (:data:`EPISODE_COLUMNS`), kept under ``output_dir/cells`` as the robustness study keeps its own."""
    links = check_links(links)
    rows = []
    for n in links:
        study_rows = robustness_study(("none",), ("off",), episodes, seed, models, include_shipped=include_shipped,
                                      include_nmpc=include_nmpc, processes=processes, output_dir=output_dir,
                                      progress=progress, extra_policies=extra_policies, cable_links=n)
        rows += [{"policy": r["policy"], "cable_links": n, **{c: r[c] for c in STUDY_EPISODE_COLUMNS[1:]}}
                 for r in study_rows]
    return rows


def tip_reading_rows(links=DEFAULT_LINKS, seed: int = DEFAULT_SEED) -> list[dict]:
    """How far a two-link policy's reading of the tip is from the tip, per cable of ``links``: one random-gust
    episode (``seed``) flown open loop (the optimum's controls), at every decision the tip of the two-link state
    :func:`towcable_env.observation.state_from_observation` rebuilds from the observation against the env's
    ``info["tip_position"]``: the largest distance and, at the episode's last decision, the distance and its
    ``x``, ``y`` parts (reading minus tip). Zero on two links, where the observation is the state."""
    import gymnasium as gym

    from baselines.scenario_policies import ScenarioPolicy
    from towcable_env import model
    from towcable_env.observation import state_from_observation

    rows, policy = [], ScenarioPolicy("open-loop")  # one controller per episode (episode_start)
    for n in check_links(links):
        env = gym.make("CableRendezvous-v0", cable_links=n, gusts="random")
        observation, info = env.reset(seed=int(seed))
        errors, state, start, done = [], None, True, False
        while not done:
            error = model.tip_position(state_from_observation(observation)[0]) - info["tip_position"]
            errors.append(error)
            action, state = policy.predict(observation[None], state=state, episode_start=np.array([start]))
            start = False
            observation, _, terminated, truncated, info = env.step(np.asarray(action).reshape(-1))
            done = terminated or truncated
        env.close()
        distances = np.hypot(*np.array(errors).T)
        rows.append({"cable_links": n, "seed": int(seed), "steps": len(errors),
                     "reading_error_max_m": float(distances.max()), "reading_error_end_m": float(distances[-1]),
                     "reading_error_end_x_m": float(errors[-1][0]), "reading_error_end_y_m": float(errors[-1][1])})
    return rows


def _groups(rows) -> dict:
    """The rows by (policy, N)."""
    groups: dict = {}
    for row in rows:
        groups.setdefault((row["policy"], int(row["cable_links"])), []).append(row)
    return groups


def _paired_by_seed(group, base, mismatch: str) -> dict:
    """``group`` against ``base`` on the same seeds (:func:`agents.statistics.paired_columns`); ``ValueError``
    saying ``mismatch`` if their seeds differ."""
    group, base = sorted(group, key=lambda r: r["seed"]), sorted(base, key=lambda r: r["seed"])
    if [r["seed"] for r in base] != [r["seed"] for r in group]:
        raise ValueError(f"{mismatch}: pairing needs the same seeds")
    return paired_columns([r["success"] for r in group], [r["success"] for r in base],
                          [r["miss_m"] for r in group], [r["miss_m"] for r in base],
                          [r["cost_J"] for r in group], [r["cost_J"] for r in base])


def summarize(rows, reference_links: int = REFERENCE_LINKS) -> list[dict]:
    """Per policy and N (:data:`SUMMARY_COLUMNS`), each paired by seed against the same policy on
    ``reference_links`` links where it flew there (else the paired columns empty; ``ValueError`` if the seeds
    differ)."""
    groups = _groups(rows)
    summary = []
    for (label, n), group in groups.items():
        group = sorted(group, key=lambda r: r["seed"])
        successes = sum(bool(r["success"]) for r in group)
        low, high = wilson_interval(successes, len(group))
        entry = {"policy": label, "cable_links": n, "episodes": len(group), "successes": successes,
                 "success_rate": successes / len(group), "success_ci_low": low, "success_ci_high": high,
                 "miss_median_m": finite_percentile([r["miss_m"] for r in group], 50),
                 "miss_p95_m": finite_percentile([r["miss_m"] for r in group], 95),
                 "cost_J_mean": float(np.mean([r["cost_J"] for r in group])),
                 "touchdowns": sum(bool(r["touchdown"]) for r in group),
                 **{column: None for column in PAIRED_COLUMNS}}
        base = groups.get((label, reference_links))
        if base is not None and n != reference_links:
            columns = _paired_by_seed(group, base, f"{label!r} flew other seeds on {n} links than on {reference_links}")
            entry.update({"reference_links": reference_links,
                          **{c: columns[c] for c in PAIRED_COLUMNS if c != "reference_links"}})
        summary.append(entry)
    return summary


#: The rows re-planned on the cable flown, each against the policy of the same design on two links (its
#: counterpart), paired on every N both flew (:func:`counterpart_rows`).
COUNTERPARTS = {"open loop (N-link optimum)": "open loop", "LQR (N-link optimum)": "LQR",
                "LQR (N-link optimum, 30 m margin, tip weight 1e+06)": "LQR (30 m margin, tip weight 1e+06)",
                "NMPC (N-link model, N = 30, every 1 s)": "NMPC (N = 30, every 1 s)"}
#: :func:`counterpart_rows`' columns.
COUNTERPART_COLUMNS = ("policy", "counterpart", "cable_links", "success_rate", "counterpart_success_rate",
                       *(c for c in PAIRED_COLUMNS if c != "reference_links"))


def counterpart_rows(rows, counterparts=None) -> list[dict]:
    """Each re-planned policy against its two-link counterpart (``counterparts``, default :data:`COUNTERPARTS`:
    label -> label) on the same N and seeds, for every N both flew: the exact McNemar test and the paired
    differences of miss and J (policy minus counterpart; ``ValueError`` if the seeds differ)."""
    counterparts = COUNTERPARTS if counterparts is None else dict(counterparts)
    groups = _groups(rows)
    paired = []
    for label, other in counterparts.items():
        for n in sorted({n for (policy, n) in groups if policy == label}):
            base = groups.get((other, n))
            if base is None:
                continue
            mine = groups[(label, n)]
            columns = _paired_by_seed(mine, base, f"{label!r} and {other!r} flew other seeds on {n} links")
            paired.append({"policy": label, "counterpart": other, "cable_links": n,
                           "success_rate": sum(bool(r["success"]) for r in mine) / len(mine),
                           "counterpart_success_rate": sum(bool(r["success"]) for r in base) / len(base),
                           **{c: columns[c] for c in COUNTERPART_COLUMNS[5:]}})
    return paired


def counterpart_markdown_table(paired) -> str:
    """:func:`counterpart_rows` as Markdown: success of both, McNemar, miss and J differences."""
    lines = ["| policy | against | N | success (policy / against) | only policy / only against | McNemar p | "
             "miss diff (m) [95 %] | J diff [95 %] |", "|---|---|---|---|---|---|---|---|"]
    for s in paired:
        lines.append("| " + " | ".join([
            s["policy"], s["counterpart"], str(s["cable_links"]),
            f"{100 * s['success_rate']:.0f} % / {100 * s['counterpart_success_rate']:.0f} %",
            f"{s['policy_only']} / {s['reference_only']}", f"{s['mcnemar_p']:.2g}",
            f"{s['miss_diff_mean_m']:+.2f} [{s['miss_diff_low_m']:+.2f}, {s['miss_diff_high_m']:+.2f}]",
            f"{s['cost_J_diff_mean']:+.4f} [{s['cost_J_diff_low']:+.4f}, {s['cost_J_diff_high']:+.4f}]"]) + " |")
    return "\n".join(lines) + "\n"


def markdown_table(summary) -> str:
    """Success rate (95 % interval) and median miss, a row per policy, a column per N."""
    links = sorted({s["cable_links"] for s in summary})
    lookup = {(s["policy"], s["cable_links"]): s for s in summary}
    lines = ["| policy | " + " | ".join(f"N = {n}" for n in links) + " |", "|---|" + "---|" * len(links)]
    for label in dict.fromkeys(s["policy"] for s in summary):
        cells = []
        for n in links:
            s = lookup.get((label, n))
            cells.append("" if s is None else
                         f"{100 * s['success_rate']:.0f} % [{100 * s['success_ci_low']:.0f}, "
                         f"{100 * s['success_ci_high']:.0f}], miss {s['miss_median_m']:.1f} m")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def paired_markdown_table(summary) -> str:
    """Each policy on N links against itself on two: success, McNemar, miss and J differences."""
    lines = ["| policy | N | pairs | success diff | only N / only 2 | McNemar p | miss diff (m) [95 %] | "
             "J diff [95 %] |", "|---|---|---|---|---|---|---|---|"]
    for s in summary:
        if s["reference_links"] is None:
            continue
        lines.append("| " + " | ".join([
            s["policy"], str(s["cable_links"]), str(s["pairs"]), f"{100 * s['success_diff']:+.0f} pp",
            f"{s['policy_only']} / {s['reference_only']}", f"{s['mcnemar_p']:.2g}",
            f"{s['miss_diff_mean_m']:+.2f} [{s['miss_diff_low_m']:+.2f}, {s['miss_diff_high_m']:+.2f}]",
            f"{s['cost_J_diff_mean']:+.4f} [{s['cost_J_diff_low']:+.4f}, {s['cost_J_diff_high']:+.4f}]"]) + " |")
    return "\n".join(lines) + "\n"


def plot_fidelity(summary, path) -> Path:
    """Success rate (with its interval) and median miss against N, one curve per policy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (left, right) = plt.subplots(1, 2, figsize=(12, 4.6))
    labels = list(dict.fromkeys(s["policy"] for s in summary))
    for k, label in enumerate(labels):
        points = sorted((s for s in summary if s["policy"] == label), key=lambda s: s["cable_links"])
        n = np.array([s["cable_links"] for s in points], dtype=float) * 1.02 ** (k - len(labels) / 2)
        rate = np.array([s["success_rate"] for s in points])
        error = np.array([[s["success_rate"] - s["success_ci_low"] for s in points],
                          [s["success_ci_high"] - s["success_rate"] for s in points]])
        left.errorbar(n, 100 * rate, yerr=100 * error, marker="o", capsize=3, label=label)
        right.plot(n, [max(s["miss_median_m"], 1e-3) for s in points], marker="o", label=label)
    links = sorted({s["cable_links"] for s in summary})
    for ax in (left, right):
        ax.set_xscale("log", base=2)
        ax.set_xticks(links, [str(n) for n in links])
        ax.minorticks_off()
        ax.set_xlabel("cable links N (flown; every policy designed on N = 2)")
        ax.grid(alpha=0.3)
    left.set_ylabel("success (%), 95 % Wilson interval")
    left.set_ylim(-5, 105)
    right.set_yscale("log")
    right.set_ylabel("median miss (m)")
    right.axhline(EnvConfig().capture_radius, color="0.5", linestyle=":", linewidth=1, label="success radius")
    left.legend(fontsize=8)
    figure.tight_layout()
    return save_figure_atomically(figure, path)


def main(args) -> int:
    import time

    started = time.perf_counter()
    rows = fidelity_study(args.links, args.episodes, args.seed, args.model, include_shipped=not args.no_shipped,
                          include_nmpc=not args.no_nmpc, processes=args.processes, output_dir=args.output_dir,
                          progress=not args.no_progress_bar, extra_policies=args.rows)
    summary = summarize(rows)
    directory = Path(args.output_dir)
    write_rows_atomically(directory / "episodes.csv", rows, EPISODE_COLUMNS)
    write_rows_atomically(directory / "fidelity.csv", summary, SUMMARY_COLUMNS)
    table = markdown_table(summary)
    paired = ("Each policy on N links paired with itself on two, on the same seeds (N minus 2; 95 % intervals, exact "
              "McNemar p):\n\n" + paired_markdown_table(summary))
    versus = counterpart_rows(rows)
    if versus:  # the re-planned rows against the two-link designs they replace, on the same cable
        write_rows_atomically(directory / "counterparts.csv", versus, COUNTERPART_COLUMNS)
        paired += ("\nEach policy re-planned on the cable flown against its two-link design, on the same N and seeds "
                   "(policy minus the two-link design; 95 % intervals, exact McNemar p):\n\n"
                   + counterpart_markdown_table(versus))
    write_text_atomically(directory / "fidelity.md", table + "\n" + paired)
    figure = plot_fidelity(summary, directory / "fidelity.png")
    reading = tip_reading_rows(args.links, args.seed)
    write_rows_atomically(directory / "tip_reading.csv", reading, READING_COLUMNS)
    print(table)
    print(paired)
    for r in reading:
        print(f"  N = {r['cable_links']:2d}: a two-link reading of the tip, flown open loop (seed {r['seed']}), is "
              f"up to "
              f"{r['reading_error_max_m']:.1f} m off the tip, {r['reading_error_end_m']:.1f} m at the last decision "
              f"(height {r['reading_error_end_y_m']:+.1f} m)")
    print(f"wrote {directory / 'fidelity.csv'}, fidelity.md, episodes.csv, tip_reading.csv, {figure.name} "
          f"({time.perf_counter() - started:.0f} s)")
    return 0
