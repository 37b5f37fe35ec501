"""A Monte-Carlo robustness study: every policy on the same seeded episodes, from calm air to severe turbulence.

    towcable robustness [--episodes 200] [--seed 3000] [--levels none light moderate severe]
                        [--physics off on] [--processes N] [--no-nmpc] [--model PATH ...] [--no-shipped]
                        [--output-dir outputs/robustness]

A *cell* is a turbulence level (``none``, or Dryden's ``light``, ``moderate``, ``severe``:
:mod:`towcable_env.turbulence`) and physics randomization off or on (``randomize_physics``:
payload mass, drag and air density drawn per episode; the baselines still plan with the
nominal parameters, so this is model error), always with the default random gusts. Each
cell flies ``episodes`` seeded episodes (seeds ``seed, seed + 1, ...``; by default 3000..3199,
used by no training, evaluation or selection) for every policy of
:func:`agents.compare.default_policies` (open loop, both LQR trackers, NMPC, the shipped
agents, any model file), all episodes of a cell in one native vector env
(:func:`agents.compare.run_episodes`).

The (policy, cell) jobs run in worker processes (spawned, one BLAS and one torch thread
each) with a progress bar over the episodes. Every finished job is kept as a CSV in
``<output-dir>/cells/``, so an interrupted study resumes where it stopped; delete that
directory to fly them again.

Outputs: ``robustness.csv`` and ``robustness.md`` (per policy and cell: success rate with
its 95 % Wilson interval, miss and touchdown-speed median and 95th percentile, mean cost
J, touchdowns), ``episodes.csv`` (one row per episode) and ``robustness.png`` (success
rate against the turbulence level, one curve per policy, one panel per physics setting).
"""
from __future__ import annotations

import concurrent.futures
import csv
import math
import multiprocessing
import os
import re
from pathlib import Path

import numpy as np

from agents.statistics import wilson_interval
from towcable_env.files import write_rows_atomically, write_text_atomically

__all__ = ["LEVELS", "PHYSICS", "DEFAULT_EPISODES", "DEFAULT_SEED", "cell_name", "policy_labels", "run_job",
           "robustness_study", "summarize", "markdown_table", "plot_success", "main"]

LEVELS = ("none", "light", "moderate", "severe")
PHYSICS = ("off", "on")
DEFAULT_EPISODES = 200
DEFAULT_SEED = 3000
CHUNK = 25  # episodes per job (and per kept file)
EPISODE_COLUMNS = ("policy", "turbulence", "physics", "seed", "success", "miss_m", "touchdown", "touchdown_speed_m_s",
                   "end_time_s", "termination_reason", "cost_J")
SUMMARY_COLUMNS = ("policy", "turbulence", "physics", "episodes", "successes", "success_rate", "success_ci_low",
                   "success_ci_high", "miss_median_m", "miss_p95_m", "touchdown_speed_median_m_s",
                   "touchdown_speed_p95_m_s", "cost_J_mean", "touchdowns")


def cell_name(level: str, physics: str) -> str:
    return f"{level}_physics-{physics}"


def _env_kwargs(level: str, physics: str) -> dict:
    if level not in LEVELS:
        raise ValueError(f"turbulence level must be one of {LEVELS}, got {level!r}")
    if physics not in PHYSICS:
        raise ValueError(f"physics must be one of {PHYSICS}, got {physics!r}")
    return {"turbulence": None if level == "none" else level, "randomize_physics": physics == "on"}


def _slug(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "-", label).strip("-").lower()


_POLICIES: dict = {}


def _policies(models: tuple, include_shipped: bool, include_nmpc: bool) -> dict:
    """This process's policies, built once (trackers, nominal optima and agents are loaded on first use)."""
    key = (models, include_shipped, include_nmpc)
    if key not in _POLICIES:
        from agents.compare import default_policies

        _POLICIES[key] = dict(default_policies(models, include_shipped=include_shipped, include_nmpc=include_nmpc))
    return _POLICIES[key]


def policy_labels(models=(), include_shipped: bool = True, include_nmpc: bool = True) -> list[str]:
    """The labels of the policies a study flies, in order (building them: agents are loaded)."""
    return list(_policies(tuple(models), include_shipped, include_nmpc))


def run_job(label: str, level: str, physics: str, seeds, models=(), include_shipped=True,
            include_nmpc=True) -> list[dict]:
    """One policy on one cell: a row per episode (``EPISODE_COLUMNS``)."""
    from agents.compare import run_episodes

    policy = _policies(tuple(models), include_shipped, include_nmpc)[label]
    result = run_episodes(policy, list(seeds), env_kwargs=_env_kwargs(level, physics), label=label,
                          scenario=cell_name(level, physics))
    return [{"policy": label, "turbulence": level, "physics": physics, "seed": int(result.seeds[i]),
             "success": bool(result.success[i]), "miss_m": float(result.miss[i]),
             "touchdown": bool(result.touchdown[i]), "touchdown_speed_m_s": float(result.touchdown_speed[i]),
             "end_time_s": float(result.end_time[i]), "termination_reason": result.reasons[i],
             "cost_J": float(result.cost_J[i])} for i in range(result.success.size)]


def _worker_start() -> None:
    """A study worker's start: the solver workers' (one BLAS thread), and one torch thread for the agents."""
    import torch

    from baselines.pseudospectral import worker_initializer

    worker_initializer()
    torch.set_num_threads(1)


def _read_cell(path: Path) -> list[dict]:
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    for row in rows:
        row["seed"] = int(row["seed"])
        for key in ("success", "touchdown"):
            row[key] = row[key] == "True"
        for key in ("miss_m", "touchdown_speed_m_s", "end_time_s", "cost_J"):
            row[key] = float(row[key])
    return rows


def robustness_study(levels=LEVELS, physics=PHYSICS, episodes: int = DEFAULT_EPISODES, seed: int = DEFAULT_SEED,
                     models=(), include_shipped: bool = True, include_nmpc: bool = True,
                     processes: int | None = None, output_dir="outputs/robustness",
                     progress: bool = True) -> list[dict]:
    """Fly every (policy, cell) not yet kept in ``output_dir/cells``; return every episode's row."""
    from tqdm.auto import tqdm

    if isinstance(episodes, bool) or int(episodes) != episodes or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    for level in levels:
        for setting in physics:
            _env_kwargs(level, setting)
    models = tuple(str(m) for m in models)
    seeds = range(int(seed), int(seed) + int(episodes))
    labels = policy_labels(models, include_shipped, include_nmpc)
    cells_dir = Path(output_dir) / "cells"
    cells_dir.mkdir(parents=True, exist_ok=True)
    # Jobs of at most CHUNK episodes, so that the workers share the slow policies evenly.
    chunks = [range(start, min(start + CHUNK, seeds.stop)) for start in range(seeds.start, seeds.stop, CHUNK)]
    jobs, rows = [], []
    for label in labels:
        for level in levels:
            for setting in physics:
                for chunk in chunks:
                    path = cells_dir / f"{_slug(label)}__{cell_name(level, setting)}__{chunk.start}-{chunk.stop}.csv"
                    if path.exists():
                        rows += _read_cell(path)
                    else:
                        jobs.append((label, level, setting, chunk, path))
    processes = (os.cpu_count() or 1) if processes is None else int(processes)
    bar = tqdm(total=sum(len(job[3]) for job in jobs), desc="robustness episodes", unit="ep", disable=not progress)

    def keep(job, job_rows):
        write_rows_atomically(job[4], job_rows, EPISODE_COLUMNS)  # floats by repr: the resumed run reads them exactly
        rows.extend(job_rows)
        bar.update(len(job[3]))

    try:
        if processes <= 1 or len(jobs) <= 1:
            for job in jobs:
                keep(job, run_job(*job[:4], models, include_shipped, include_nmpc))
        else:
            context = multiprocessing.get_context("spawn")
            with concurrent.futures.ProcessPoolExecutor(max_workers=processes, mp_context=context,
                                                        initializer=_worker_start) as pool:
                # The slowest jobs (NMPC) first, so that they do not finish last alone.
                ordered = sorted(jobs, key=lambda job: "NMPC" not in job[0])
                futures = {pool.submit(run_job, *job[:4], models, include_shipped, include_nmpc): job
                           for job in ordered}
                for future in concurrent.futures.as_completed(futures):
                    keep(futures[future], future.result())
    finally:
        bar.close()
    order = {label: k for k, label in enumerate(labels)}
    rows.sort(key=lambda r: (order.get(r["policy"], len(order)), LEVELS.index(r["turbulence"]),
                             PHYSICS.index(r["physics"]), r["seed"]))
    return rows


def _percentile(values, q) -> float:
    values = np.asarray([v for v in values if math.isfinite(v)])
    return float(np.percentile(values, q)) if values.size else math.nan


def summarize(rows) -> list[dict]:
    """Per policy and cell (``SUMMARY_COLUMNS``)."""
    groups: dict = {}
    for row in rows:
        groups.setdefault((row["policy"], row["turbulence"], row["physics"]), []).append(row)
    summary = []
    for (label, level, setting), group in groups.items():
        successes = sum(r["success"] for r in group)
        low, high = wilson_interval(successes, len(group))
        speeds = [r["touchdown_speed_m_s"] for r in group]
        summary.append({
            "policy": label, "turbulence": level, "physics": setting, "episodes": len(group),
            "successes": successes, "success_rate": successes / len(group), "success_ci_low": low,
            "success_ci_high": high, "miss_median_m": _percentile([r["miss_m"] for r in group], 50),
            "miss_p95_m": _percentile([r["miss_m"] for r in group], 95),
            "touchdown_speed_median_m_s": _percentile(speeds, 50), "touchdown_speed_p95_m_s": _percentile(speeds, 95),
            "cost_J_mean": float(np.mean([r["cost_J"] for r in group])),
            "touchdowns": sum(r["touchdown"] for r in group),
        })
    return summary


def markdown_table(summary) -> str:
    """Success (95 % interval) per policy, a column per cell."""
    cells = list(dict.fromkeys((s["turbulence"], s["physics"]) for s in summary))
    labels = list(dict.fromkeys(s["policy"] for s in summary))
    lookup = {(s["policy"], s["turbulence"], s["physics"]): s for s in summary}
    header = "| policy | " + " | ".join(f"{level}, physics {setting}" for level, setting in cells) + " |"
    lines = [header, "|---" * (len(cells) + 1) + "|"]
    for label in labels:
        entries = []
        for cell in cells:
            s = lookup.get((label, *cell))
            entries.append("" if s is None else f"{100 * s['success_rate']:.1f} % "
                           f"[{100 * s['success_ci_low']:.0f}, {100 * s['success_ci_high']:.0f}]")
        lines.append(f"| {label} | " + " | ".join(entries) + " |")
    return "\n".join(lines) + "\n"


def plot_success(summary, path) -> Path:
    """Success rate against the turbulence level, one curve per policy, a panel per physics setting."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    settings = [p for p in PHYSICS if any(s["physics"] == p for s in summary)]
    labels = list(dict.fromkeys(s["policy"] for s in summary))
    figure, axes = plt.subplots(1, len(settings), figsize=(6.5 * len(settings), 4.8), sharey=True, squeeze=False)
    for ax, setting in zip(axes[0], settings):
        for k, label in enumerate(labels):
            points = [s for s in summary if s["policy"] == label and s["physics"] == setting]
            points.sort(key=lambda s: LEVELS.index(s["turbulence"]))
            x = np.array([LEVELS.index(s["turbulence"]) for s in points]) + 0.03 * (k - len(labels) / 2)
            y = np.array([s["success_rate"] for s in points])
            error = np.array([[s["success_rate"] - s["success_ci_low"] for s in points],
                              [s["success_ci_high"] - s["success_rate"] for s in points]])
            ax.errorbar(x, 100 * y, yerr=100 * error, marker="o", capsize=3, label=label)
        ax.set_xticks(range(len(LEVELS)), LEVELS)
        ax.set_xlabel("Dryden turbulence (plus the random gusts)")
        ax.set_title(f"physics randomization {setting}")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("success rate (%), 95 % Wilson interval")
    axes[0, 0].legend(fontsize=8, loc="upper right")
    figure.tight_layout()
    path = Path(path)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def main(args) -> int:
    import time

    started = time.perf_counter()
    rows = robustness_study(args.levels, args.physics, args.episodes, args.seed, args.model,
                            include_shipped=not args.no_shipped, include_nmpc=not args.no_nmpc,
                            processes=args.processes, output_dir=args.output_dir,
                            progress=not args.no_progress_bar)
    summary = summarize(rows)
    directory = Path(args.output_dir)
    write_rows_atomically(directory / "episodes.csv", rows, EPISODE_COLUMNS)
    write_rows_atomically(directory / "robustness.csv", summary, SUMMARY_COLUMNS)
    table = markdown_table(summary)
    write_text_atomically(directory / "robustness.md", table)
    figure = plot_success(summary, directory / "robustness.png")
    print(table)
    for s in summary:
        print(f"  {s['policy']:40s} {s['turbulence']:9s} physics {s['physics']:3s}  miss p95 {s['miss_p95_m']:8.2f} m"
              f"  touchdown speed p95 {s['touchdown_speed_p95_m_s']:6.1f} m/s  J {s['cost_J_mean']:.4f}")
    print(f"wrote {directory / 'robustness.csv'}, robustness.md, episodes.csv, {figure.name} "
          f"({time.perf_counter() - started:.0f} s)")
    return 0
