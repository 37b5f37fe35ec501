"""The task suite: three rendezvous tasks from easy to hard, each with its test seeds and its baselines' figures.

Usage::

    towcable task CableRendezvousAnyStart-v0 [--episodes 200] [--model PATH ...] [--no-nmpc] [--output-dir DIR]
    towcable task --all        # every task, and DIR/tasks.csv: the table of every task's difficulty
    towcable task CableRendezvousRobust-v0 --no-baselines --model A.zip B.zip --reference A   # agents, paired

========================================  ===========  ==================================================
id                                        test seeds   what each episode draws
========================================  ===========  ==================================================
``CableRendezvous-v0``                    1000-1199    the random gusts (the paper's start and target)
``CableRendezvousAnyStart-v0``            2000-2199    also the target and the start
``CableRendezvousRobust-v0``              4000-4199    also the physics, and calm, light or moderate air
========================================  ===========  ==================================================

A task is its registered env (the ids' keyword arguments, :mod:`towcable_env`) and its test
seeds: no training, demonstration or selection of this project uses them, and a new
algorithm's agent flown on them (``--model``) is set, pair by pair, against the task's
teacher, the best baseline there: NMPC, and under a wrong model and rough air the adaptive
NMPC (:mod:`baselines.adaptive_mpc`, terminal penalty); ``--reference`` pairs them with another
policy instead, and ``--no-baselines`` flies the models alone (an ablation against a shipped
agent). A model is labelled by its file's stem, or, where two stems are the same, by the
shortest tail of its path that tells them apart (``seed0/best_model``). The baselines: the open-loop optimum,
the LQR tracker and the tuned tracker, each about the episode's own optimum, NMPC and (the
robust task) the adaptive NMPC. Every policy flies the task's scenario arguments
(:data:`agents.episodes.SCENARIO_KWARGS`); an agent keeps its own other arguments (time
limit, reward, control period), as in ``towcable compare``.

Outputs per task, in ``<output-dir>/<id>/``: ``comparison.csv`` and ``.md`` (success with its
Wilson interval, miss, cost J, µs per decision), ``episodes.csv`` (with the air each robust
episode drew) and ``paired.csv`` and ``.md`` (exact McNemar and paired intervals against the
teacher); with every task, ``<output-dir>/tasks.csv`` (one row per task and policy), the table
the environments' pages show.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

from towcable_env import ANY_START_ENV_ID, ENV_ID, ROBUST_ENV_ID
from towcable_env.files import write_text_atomically
from agents.compare import (PAIRED_COLUMNS, load_models, markdown_table, paired_comparisons, paired_markdown_table,
                            resolve_reference, write_csv)
from agents.env_ids import env_spec_kwargs
from agents.episodes import EPISODE_COLUMNS, SCENARIO_KWARGS, SUMMARY_COLUMNS, run_episodes

__all__ = ["Task", "TASKS", "TASK_COLUMNS", "NMPC_LABEL", "ADAPTIVE_LABEL", "task", "task_kwargs", "task_baselines",
           "run_task", "main"]

NMPC_LABEL = "NMPC (N = 30, every 1 s)"
ADAPTIVE_LABEL = "adaptive NMPC (terminal penalty)"


@dataclasses.dataclass(frozen=True)
class Task:
    """A registered env id, its test seeds, what it draws and the label of its teacher (the paired reference)."""

    env_id: str
    test_seeds: range
    draws: str
    teacher: str = NMPC_LABEL


TASKS: dict[str, Task] = {task.env_id: task for task in (
    Task(ENV_ID, range(1000, 1200), "the random gusts (the paper's start and target)"),
    Task(ANY_START_ENV_ID, range(2000, 2200), "also the target and the start"),
    Task(ROBUST_ENV_ID, range(4000, 4200), "also the physics, and calm, light or moderate air", ADAPTIVE_LABEL),
)}
#: The columns of ``tasks.csv``: the task, then :data:`agents.episodes.SUMMARY_COLUMNS` (its ``scenario`` is the
#: task's test seeds), then the paired columns against the teacher.
TASK_COLUMNS = ("task", *SUMMARY_COLUMNS, "teacher", "mcnemar_p", "success_diff", "cost_J_diff_mean",
                "cost_J_diff_low", "cost_J_diff_high")


def task(env_id: str) -> Task:
    """The :class:`Task` of ``env_id``; ``ValueError`` naming the tasks for any other id."""
    if env_id not in TASKS:
        raise ValueError(f"{env_id!r} is not a task of the suite; the tasks: {', '.join(TASKS)}")
    return TASKS[env_id]


def task_kwargs(env_id: str) -> dict:
    """The scenario arguments of ``env_id``'s task: :data:`~agents.episodes.SCENARIO_KWARGS` with the id's
    registered values over them (what every policy flies on the task)."""
    registered = env_spec_kwargs(task(env_id).env_id)
    return {**SCENARIO_KWARGS, **{key: value for key, value in registered.items() if key in SCENARIO_KWARGS}}


def task_baselines(env_id: str, include_nmpc: bool = True) -> list[tuple[str, object]]:
    """(label, policy) of the task's baselines: open loop, LQR, the tuned LQR (each about the episode's own
    optimum), NMPC (``include_nmpc``) and, where it is the teacher, the adaptive NMPC."""
    from agents.compare import default_policies

    policies = default_policies(include_shipped=False, include_margin_lqr=True, include_nmpc=include_nmpc)
    if task(env_id).teacher == ADAPTIVE_LABEL:
        from baselines.adaptive_mpc import AdaptiveNMPCPolicy

        policies.append((ADAPTIVE_LABEL, AdaptiveNMPCPolicy(terminal="penalty")))
    return policies


def run_task(env_id: str, policies, episodes: int | None = None, output_dir="outputs/tasks",
             progress: bool = True, reference: str | None = None) -> list[dict]:
    """Fly ``policies`` [(label, policy)] on the first ``episodes`` (default all 200) test seeds of ``env_id``'s
    task; write its files to ``<output_dir>/<env_id>/``; return the rows of ``tasks.csv`` (:data:`TASK_COLUMNS`).

    Every policy is paired with ``reference`` (a label or a unique part of one), by default with the task's
    teacher when it flies (its column ``teacher`` names the reference either way).
    """
    from tqdm.auto import tqdm

    spec = task(env_id)
    seeds = list(spec.test_seeds)
    if episodes is not None:
        if not isinstance(episodes, int) or isinstance(episodes, bool) or not 1 <= episodes <= len(seeds):
            raise ValueError(f"episodes must be an integer from 1 to {len(seeds)} (the task's test seeds), "
                             f"got {episodes!r}")
        seeds = seeds[:episodes]
    labels = [label for label, _ in policies]
    if len(set(labels)) != len(labels):
        raise ValueError(f"policy labels must be distinct, got {labels}")
    reference = resolve_reference(labels, reference)  # a wrong reference fails before any episode
    kwargs, name = task_kwargs(env_id), f"{env_id} ({seeds[0]}-{seeds[-1]})"
    directory = Path(output_dir) / env_id
    directory.mkdir(parents=True, exist_ok=True)
    results = []
    bar = tqdm(total=len(policies) * len(seeds), desc=env_id, unit="ep", disable=not progress)
    try:
        for label, policy in policies:
            if hasattr(policy, "reset"):
                policy.reset()
            results.append(run_episodes(policy, seeds, env_kwargs=kwargs, label=label, scenario=name,
                                        progress=bar, env_id=env_id))
    finally:
        bar.close()
    rows = [r.summary() for r in results]
    episode_rows = []
    for result in results:
        for row, scenario in zip(result.episode_rows(), result.scenarios):
            level = scenario.turbulence_level
            episode_rows.append({**row, "turbulence": "none" if level is None else str(level)})
    write_csv(rows, directory / "comparison.csv", SUMMARY_COLUMNS)
    write_csv(episode_rows, directory / "episodes.csv", (*EPISODE_COLUMNS, "turbulence"))
    teacher = reference or (spec.teacher if spec.teacher in labels else None)
    paired = paired_comparisons(results, teacher) if teacher else []
    write_csv(paired, directory / "paired.csv", PAIRED_COLUMNS)
    write_text_atomically(directory / "comparison.md", markdown_table(rows) + "\n")
    write_text_atomically(directory / "paired.md", paired_markdown_table(paired) + "\n")
    against = {row["policy"]: row for row in paired}
    return [{"task": env_id, **row, "teacher": teacher or "",
             **{key: against.get(row["policy"], {}).get(key, "") for key in TASK_COLUMNS[len(SUMMARY_COLUMNS) + 2:]}}
            for row in rows]


def main(args) -> int:
    """``towcable task``: ``args.env_id`` or ``args.all``, ``args.episodes``, ``args.model``, ``args.no_nmpc``,
    ``args.no_baselines``, ``args.reference``, ``args.output_dir``, ``args.no_progress_bar``."""
    env_ids = list(TASKS) if args.all else [args.env_id]
    if args.no_baselines and not args.model:
        raise ValueError("--no-baselines flies only the --model files, and none was given")
    models = load_models(args.model or ())
    rows = []
    for env_id in env_ids:
        task(env_id)  # a wrong id fails before any episode
    for env_id in env_ids:
        baselines = [] if args.no_baselines else task_baselines(env_id, include_nmpc=not args.no_nmpc)
        task_rows = run_task(env_id, baselines + models, args.episodes, args.output_dir,
                             progress=not args.no_progress_bar, reference=args.reference)
        print(f"\n{env_id}:\n{markdown_table(task_rows)}")
        rows += task_rows
    if args.all:
        write_csv(rows, Path(args.output_dir) / "tasks.csv", TASK_COLUMNS)
        print(f"\nwrote {Path(args.output_dir) / 'tasks.csv'}")
    return 0
