"""A Monte-Carlo robustness study: every policy on the same seeded episodes, from calm air to severe turbulence.

    towcable robustness [--episodes 200] [--seed 3000] [--levels none light moderate severe]
                        [--physics off on] [--reference LABEL] [--ceiling LABEL] [--rows NAME ...]
                        [--processes N | --ray ADDRESS] [--no-nmpc] [--model PATH ...]
                        [--no-shipped] [--output-dir outputs/robustness] [--cells-dir DIR] [--kept-only]

A *cell* is a turbulence level (``none``, or Dryden's ``light``, ``moderate``, ``severe``:
:mod:`towcable_env.turbulence`) and physics randomization off or on (``randomize_physics``:
payload mass, drag and air density drawn per episode; the baselines still plan with the
nominal parameters, so this is model error), always with the default random gusts. Each
cell flies ``episodes`` seeded episodes (seeds ``seed, seed + 1, ...``; by default 3000..3199,
used by no training, evaluation or selection) for every policy of
:func:`agents.compare.default_policies` (open loop, both LQR trackers, NMPC, the shipped
agents, any model file), all episodes of a cell in one native vector env
(:func:`agents.episodes.run_episodes`). The baselines fly ``CableRendezvous-v0``; each agent
flies the env of its metadata (its env id, a variant of the rendezvous, and its env keyword
arguments), a model trained on another env (``CableDelivery-v0``) is a ``ValueError`` before
any episode. The cell's arguments go over the agent's (:func:`cell_kwargs`: the turbulence,
the physics and the rest of :data:`agents.episodes.SCENARIO_KWARGS`), so every policy flies
the same episodes. Labels must be distinct (two ``--model`` files with the same stem are a
``ValueError``).

*Optional rows* (``--rows NAME ...``, ``extra_policies=``) come after those: each name of
:data:`OPTIONAL_ROWS` is a factory that returns ``(label, policy)``, called in every process
that flies the row (its module imported there, lazily), such as the clairvoyant replay, the
ceiling of every policy. A privileged policy (``privileged = True``,
:class:`baselines.episodic.EpisodicPolicy`) is told each episode's scenario by the runner. A
row's name goes into its jobs' keys, and the selection into the key of each process's
policies, so a kept file is reused only for the row that flew it. A policy's ``repr`` is its
settings in the key: one that holds a memory address (``object.__repr__``) is a
``ValueError``, since no run could ever reuse its files.

The (policy, cell) jobs of at most 25 episodes run in worker processes (spawned, one BLAS
and one torch thread each) with a progress bar over the episodes, or, with ``--ray ADDRESS``
(``ray_address=``), as one Ray task each (one CPU, its worker started the same way) on the
cluster ``ray.init(address=ADDRESS)`` reaches: ``auto`` a running cluster, ``local`` a new
one on this machine, ``HOST:PORT`` or ``ray://HOST:PORT`` a remote head (Ray's own meanings;
an already initialized Ray is used as it is). Ray is not a dependency: it is the ``rllib``
extra (``pip install -e '.[rllib]'``, in an environment of its own: Ray pins its own
Gymnasium), imported only then. A cluster's nodes need the same towcable, code and
``--model`` paths: each job checks its key against the study's (:func:`run_job`), so a node
with other code or another model file fails its jobs rather than fly other episodes. Both
ways keep the same files and rows. Every finished job is
kept in ``<output-dir>/cells/`` (or ``--cells-dir DIR``, ``cells_dir=``: a directory shared by several runs, such
as the study's own kept jobs committed under ``docs/results/robustness_cells/``) as ``<label>__<cell>__<first>-<stop>__<key>.csv``, where
``<key>`` is 16 hex digits of the SHA-256 of the job's key (:func:`job_key`, kept beside it as
the ``.json`` of the same name): the label, the cell, the seeds, the env id and keyword
arguments flown, the policy's settings (an agent: its model file's SHA-256; a baseline: its
class and ``repr``), towcable's version, the SHA-256 of the sources that determine an
episode (:func:`agents.study_keys.source_sha256`: ``towcable_env/``, the episode runner, the policy's own module,
for an agent also its loading (:data:`agents.study_keys.AGENT_SOURCE_MODULES`), and every project module those
import, closed over the imports, and the shipped optima: a change to another baseline's module,
or to how agents are loaded, keeps a baseline's rows) and the versions of Python and of the numerical
packages. A run reuses a kept file only under the same key, so a retrained model, a changed
env argument or changed code flies its jobs again (and the file it replaces is removed); an
interrupted study resumes where it stopped, and ``--kept-only`` (:func:`kept_rows`) summarizes what it has kept
so far, flying nothing: each (policy, cell) whose jobs are all kept, the others named and left out whole. A job that raises does not stop the others: the
finished ones are kept, and the study then raises ``RuntimeError`` naming every failed job's
label, cell and seeds.

Outputs: ``robustness.csv`` (per policy and cell: success rate with its 95 % Wilson interval,
miss and touchdown-speed median and 95th percentile, mean cost J, touchdowns; and, paired
by seed against the reference policy, ``--reference`` or by default NMPC's label (without
NMPC: the first policy, the open loop), the exact McNemar p-value of the successes with the
discordant counts and the mean paired differences, policy minus reference, of miss and of
cost J with their 95 % paired-t intervals, :mod:`agents.statistics`; and ``gap_closed``, the
fraction of the gap from the reference to the ceiling that the policy closes,
:func:`gap_closed`, the ceiling ``--ceiling LABEL`` or by default the clairvoyant replay's
row when flown (:data:`CEILING_ROWS`: the environment's own ending, :mod:`baselines.env_ending`, before the
paper's), else none and the column empty; against the ceiling too, its J as a bound: of
the episodes both landed, how many cost less than the ceiling's J minus 1e-3 and the least
difference, J to the touchdown instant), ``robustness.md`` (the success table, the gap and
bound tables when there is a ceiling, then the paired table), ``episodes.csv`` (one row per
episode, ``cost_J`` the env's and ``cost_J_touchdown`` to the crossing) and
``robustness.png`` (success rate against the turbulence level, one curve per policy, one
panel per physics setting).
"""
from __future__ import annotations

import concurrent.futures
import csv
import dataclasses
import functools
import math
import multiprocessing
import os
import re
from pathlib import Path

import numpy as np

from agents.env_ids import DEFAULT_ENV_ID
from agents.episodes import SCENARIO_KWARGS, episode_env, run_episodes
from agents.statistics import finite_percentile, paired_columns, wilson_interval
from agents.study_keys import key_digest, key_json, key_versions, policy_settings, policy_source_modules, source_sha256
from towcable_env.chain import check_env_links
from towcable_env.files import save_figure_atomically, write_rows_atomically, write_text_atomically

__all__ = ["kept_rows", "LEVELS", "PHYSICS", "DEFAULT_EPISODES", "DEFAULT_SEED", "EPISODE_COLUMNS", "PAIRED_COLUMNS",
           "CEILING_COLUMNS", "BOUND_TOLERANCE", "SUMMARY_COLUMNS", "OPTIONAL_ROWS", "CEILING_ROWS", "RAY_MISSING", "policy_row", "check_rows", "cell_name",
           "cell_kwargs", "policy_labels", "job_key", "replaced_cell_report",
           "study_reference", "study_ceiling", "run_job", "robustness_study", "gap_closed", "summarize",
           "markdown_table", "gap_markdown_table", "bound_markdown_table", "paired_markdown_table", "plot_success", "main"]

LEVELS = ("none", "light", "moderate", "severe")
PHYSICS = ("off", "on")
DEFAULT_EPISODES = 200
DEFAULT_SEED = 3000
CHUNK = 25  # episodes per job (and per kept file)
#: The version of a kept cell's key (:func:`job_key`): raised when what the key holds changes.
CELLS_FORMAT = 2  # 2: cost_J_touchdown, J to the crossing instant (agents.episodes), in every kept row
#: ``cost_J``: the env's J, charged for the whole last step; ``cost_J_touchdown``: J to the instant the tip crossed the
#: ground (NaN without a touchdown), like with like between policies and against an optimum that ends there.
EPISODE_COLUMNS = ("policy", "turbulence", "physics", "seed", "success", "miss_m", "touchdown", "touchdown_speed_m_s",
                   "end_time_s", "termination_reason", "cost_J", "cost_J_touchdown")
#: Paired against the reference on the same seeds (policy minus reference); empty in the reference's own rows.
PAIRED_COLUMNS = ("reference", "pairs", "success_diff", "policy_only", "reference_only", "mcnemar_p",
                  "miss_diff_mean_m", "miss_diff_low_m", "miss_diff_high_m", "cost_J_diff_mean", "cost_J_diff_low",
                  "cost_J_diff_high")
#: Against the ceiling row (the clairvoyant replay) in the same cell: the fraction of the success gap closed, and the
#: bound on J: of the episodes both landed, how many cost less than the ceiling's J minus :data:`BOUND_TOLERANCE`
#: (J to the touchdown instant, each as the env measured it) and the least difference (policy minus ceiling); empty
#: without a ceiling.
CEILING_COLUMNS = ("ceiling", "gap_closed", "bound_pairs", "below_ceiling_J", "ceiling_J_margin_min")
BOUND_TOLERANCE = 1e-3
SUMMARY_COLUMNS = ("policy", "turbulence", "physics", "episodes", "successes", "success_rate", "success_ci_low",
                   "success_ci_high", "miss_median_m", "miss_p95_m", "touchdown_speed_median_m_s",
                   "touchdown_speed_p95_m_s", "cost_J_mean", "touchdowns", *PAIRED_COLUMNS, *CEILING_COLUMNS)


def cell_name(level: str, physics: str, cable_links: int = 2) -> str:
    """``<level>_physics-<on|off>``, and ``_links-<N>`` on a cable of ``N != 2`` links."""
    return f"{level}_physics-{physics}" + ("" if cable_links == 2 else f"_links-{cable_links}")


def cell_kwargs(level: str, physics: str, cable_links: int = 2) -> dict:
    """The env arguments of a cell, over every policy's own: every scenario argument
    (:data:`agents.episodes.SCENARIO_KWARGS`), the turbulence level and the physics randomization, and
    ``cable_links`` where it is not the env's default two (so that a two-link cell's key is what it was)."""
    if level not in LEVELS:
        raise ValueError(f"turbulence level must be one of {LEVELS}, got {level!r}")
    if physics not in PHYSICS:
        raise ValueError(f"physics must be one of {PHYSICS}, got {physics!r}")
    kwargs = {**SCENARIO_KWARGS, "turbulence": None if level == "none" else level, "randomize_physics": physics == "on"}
    if check_env_links(cable_links) != 2:
        kwargs["cable_links"] = int(cable_links)
    return kwargs


def _slug(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "-", label).strip("-").lower()


def policy_row(label: str, target: str, **kwargs) -> tuple[str, object]:
    """``(label, policy)``, the policy ``target`` (``"module:Class"``, imported now) built with ``kwargs``: the
    factory of most :data:`OPTIONAL_ROWS` (``functools.partial(policy_row, label, target, **kwargs)``)."""
    import importlib

    module, _, name = target.partition(":")
    try:
        factory = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as error:
        raise ImportError(f"the study's row {label!r} needs {target} (module:class), which cannot be imported: "
                          f"{error}") from error
    return label, factory(**kwargs)


#: The study's optional rows by name (``--rows NAME ...``): each a factory returning ``(label, policy)``, called in
#: every process that flies the row (a module-level callable or a ``functools.partial`` of one: the worker
#: processes and Ray's import it by name). Flown after the default policies, in the order selected.
OPTIONAL_ROWS: dict = {
    "clairvoyant": functools.partial(policy_row, "clairvoyant replay", "baselines.clairvoyant:ClairvoyantPolicy"),
    # The environment's own ending (rates free): the paper's terminal rates cost about 0.11 of J that the
    # environment does not ask for, so only this optimum bounds every landing's J (issue 17).
    "clairvoyant-env": functools.partial(policy_row, "clairvoyant replay (env's ending)",
                                         "baselines.env_ending:EnvEndingClairvoyantPolicy"),
    "oracle": functools.partial(policy_row, "oracle NMPC", "baselines.adaptive_mpc:OracleNMPCPolicy"),
    # The oracle with the penalty ending: the adaptive NMPC's penalty ending landed more than the hard-ending oracle
    # in severe air (issue 17), so the ceiling of a controller that senses the present perfectly needs both endings.
    "oracle-penalty": functools.partial(policy_row, "oracle NMPC (terminal penalty)",
                                        "baselines.adaptive_mpc:OracleNMPCPolicy", terminal="penalty"),
    "adaptive-hard": functools.partial(policy_row, "adaptive NMPC (hard terminal)",
                                       "baselines.adaptive_mpc:AdaptiveNMPCPolicy", terminal="hard"),
    "adaptive-penalty": functools.partial(policy_row, "adaptive NMPC (terminal penalty)",
                                          "baselines.adaptive_mpc:AdaptiveNMPCPolicy", terminal="penalty"),
    # The back-off measured against the plain NMPC's fixed 1 m margin (issue 17).
    "adaptive-1m": functools.partial(policy_row, "adaptive NMPC (hard terminal, 1 m margin)",
                                     "baselines.adaptive_mpc:AdaptiveNMPCPolicy", terminal="hard", back_off=0.0),
    # Designed on the cable flown (issue 19): the default start's optimum on N links, on the full observation.
    "chain-open-loop": functools.partial(policy_row, "open loop (N-link optimum)",
                                         "baselines.chain_policies:ChainOptimumPolicy", kind="open-loop"),
    "chain-lqr": functools.partial(policy_row, "LQR (N-link optimum)", "baselines.chain_policies:ChainOptimumPolicy",
                                   kind="lqr"),
    # The two-link study's tuned tracker (agents.compare's 30 m margin and tip weight), designed on N links.
    "chain-lqr-tuned": functools.partial(policy_row, "LQR (N-link optimum, 30 m margin, tip weight 1e+06)",
                                         "baselines.chain_policies:ChainOptimumPolicy", kind="lqr",
                                         safety_margin=30.0, terminal_tip_weight=1e6),
    "chain-nmpc": functools.partial(policy_row, "NMPC (N-link model, N = 30, every 1 s)",
                                    "baselines.chain_mpc:ChainNMPCPolicy"),
}
#: The optional rows whose label is the default ceiling (:func:`study_ceiling`), the first of them flown: the
#: optimum of the environment's own ending, else the paper's.
CEILING_ROWS = ("clairvoyant-env", "clairvoyant")


def check_rows(rows) -> tuple[str, ...]:
    """The optional rows' names as a tuple; ``ValueError`` for a name not in :data:`OPTIONAL_ROWS` or repeated."""
    if isinstance(rows, str):
        rows = (rows,)
    rows = tuple(rows)
    unknown = [name for name in rows if name not in OPTIONAL_ROWS]
    if unknown:
        raise ValueError(f"optional rows must be among {sorted(OPTIONAL_ROWS)}, got {unknown[0]!r}")
    repeated = sorted({name for name in rows if rows.count(name) > 1})
    if repeated:
        raise ValueError(f"optional rows must not repeat, got {repeated} more than once")
    return rows


_POLICIES: dict = {}


def _model_stamps(models: tuple, include_shipped: bool) -> tuple:
    """Each model file's path, modification time and size: a file rewritten since is loaded again."""
    from agents.compare import SHIPPED, TRAINED_DIR

    paths = [Path(m) for m in models] + ([TRAINED_DIR / name for _, name in SHIPPED] if include_shipped else [])
    return tuple((str(p), p.stat().st_mtime_ns, p.stat().st_size) if p.is_file() else (str(p),) for p in paths)


def _built(models: tuple, include_shipped: bool, include_nmpc: bool, rows: tuple = ()) -> tuple[dict, dict]:
    """This process's policies by label and the optional row's name by label, built once per set of model files
    and rows (trackers, nominal optima and agents are loaded on first use; a model file rewritten since is loaded
    again).

    ``ValueError`` if two share a label, or a kept file's name (its label's slug), or a row's factory does not
    return ``(label, policy)``.
    """
    rows = check_rows(rows)
    key = (models, include_shipped, include_nmpc, rows, _model_stamps(models, include_shipped))
    if key not in _POLICIES:
        from agents.compare import default_policies

        policies = default_policies(models, include_shipped=include_shipped, include_nmpc=include_nmpc)
        row_names = {}
        for name in rows:
            built = OPTIONAL_ROWS[name]()
            if not (isinstance(built, tuple) and len(built) == 2 and isinstance(built[0], str)
                    and hasattr(built[1], "predict")):
                raise ValueError(f"optional row {name!r}'s factory must return (label, policy with predict), got "
                                 f"{built!r}")
            policies.append(built)
            row_names[built[0]] = name
        labels = [label for label, _ in policies]
        repeated = sorted({label for label in labels if labels.count(label) > 1})
        if repeated:
            raise ValueError(f"policy labels must be distinct, repeated: {repeated} (a --model file's label is its "
                             f"stem, or the shortest tail of its path that tells two stems apart: models "
                             f"{list(models)}; rename one)")
        slugs = [_slug(label) for label in labels]
        shared = sorted({label for label, slug in zip(labels, slugs) if slugs.count(slug) > 1})
        if shared:
            raise ValueError(f"policy labels {shared} share the kept files' name {_slug(shared[0])!r}; rename a "
                             "--model file")
        _POLICIES[key] = (dict(policies), row_names)
    return _POLICIES[key]


def _policies(models: tuple, include_shipped: bool, include_nmpc: bool, rows: tuple = ()) -> dict:
    """This process's policies by label (:func:`_built`)."""
    return _built(models, include_shipped, include_nmpc, rows)[0]


def policy_labels(models=(), include_shipped: bool = True, include_nmpc: bool = True,
                  extra_policies=()) -> list[str]:
    """The labels of the policies a study flies, in order (building them: agents are loaded)."""
    return list(_policies(tuple(str(m) for m in models), include_shipped, include_nmpc, check_rows(extra_policies)))


def study_reference(reference: str | None = None, models=(), include_shipped: bool = True,
                    include_nmpc: bool = True, extra_policies=()) -> str:
    """The label the study pairs every policy against: ``reference`` (a label or a unique part of one,
    :func:`agents.compare.resolve_reference`), else NMPC's, else (NMPC left out) the first policy's."""
    from agents.compare import resolve_reference

    policies = _policies(tuple(str(m) for m in models), include_shipped, include_nmpc, check_rows(extra_policies))
    labels = list(policies)
    if reference is not None:
        return resolve_reference(labels, reference)
    from baselines.mpc import NMPCPolicy

    nmpc = [label for label, policy in policies.items() if type(policy) is NMPCPolicy]  # nominal, not a subclass
    return nmpc[0] if nmpc else labels[0]


def study_ceiling(ceiling: str | None = None, models=(), include_shipped: bool = True, include_nmpc: bool = True,
                  extra_policies=()) -> str | None:
    """The label of the study's ceiling (:func:`gap_closed`): ``ceiling`` (a label or a unique part of one), else
    the label of the first :data:`CEILING_ROWS` row among ``extra_policies``, else ``None`` (no ceiling)."""
    from agents.compare import resolve_reference

    rows = check_rows(extra_policies)
    policies, row_names = _built(tuple(str(m) for m in models), include_shipped, include_nmpc, rows)
    if ceiling is not None:
        return resolve_reference(list(policies), ceiling)
    labels = {name: label for label, name in row_names.items()}
    return next((labels[name] for name in CEILING_ROWS if name in labels), None)


def job_key(label: str, policy, level: str, physics: str, seeds, row: str | None = None, cable_links: int = 2) -> dict:
    """Everything that determines a job's rows (see the module's docstring), with ``row``, the name of the
    optional row (:data:`OPTIONAL_ROWS`) that built the policy, if one did; ``ValueError`` if ``policy`` is an
    agent of another env than the rendezvous. ``cable_links`` goes into the env's keyword arguments (N != 2)."""
    env_id, env_kwargs = episode_env(policy, DEFAULT_ENV_ID, cell_kwargs(level, physics, cable_links))
    key = {"format": CELLS_FORMAT, "label": label, "turbulence": level, "physics": physics,
           "seeds": [int(s) for s in seeds], "env_id": env_id, "env_kwargs": env_kwargs,
           "policy": policy_settings(policy), "versions": key_versions(),
           "sources_sha256": source_sha256(policy_source_modules(policy))}
    if row is not None:  # absent for the default policies, whose kept files keep their keys
        key["row"] = row
    return key


@dataclasses.dataclass(frozen=True)
class _Job:
    label: str
    level: str
    physics: str
    seeds: range
    key: dict
    cells_dir: Path
    cable_links: int = 2

    @property
    def cell(self) -> str:
        return cell_name(self.level, self.physics, self.cable_links)

    @property
    def stem(self) -> str:
        """The kept files' name before the key: label, cell, seeds."""
        return f"{_slug(self.label)}__{self.cell}__{self.seeds.start}-{self.seeds.stop}"

    @property
    def path(self) -> Path:
        return self.cells_dir / f"{self.stem}__{key_digest(self.key)}.csv"

    def __str__(self) -> str:
        return f"{self.label!r} on {self.cell}, seeds {self.seeds.start}..{self.seeds.stop - 1}"


def run_job(label: str, level: str, physics: str, seeds, models=(), include_shipped=True,
            include_nmpc=True, digest: str | None = None, extra_policies=(), cable_links: int = 2) -> list[dict]:
    """One policy on one cell (on a cable of ``cable_links`` links): a row per episode (``EPISODE_COLUMNS``).

    ``digest``: the study's :func:`~agents.study_keys.key_digest` of this job; ``ValueError`` if this process's
    policy gives another (its model file or the code changed since the study keyed it).
    """
    policies, row_names = _built(tuple(models), include_shipped, include_nmpc, check_rows(extra_policies))
    policy = policies[label]
    if digest is not None and key_digest(job_key(label, policy, level, physics, seeds,
                                                 row_names.get(label), cable_links)) != digest:
        raise ValueError(f"{label!r} on {cell_name(level, physics, cable_links)}: the policy this process loaded is "
                         "not the one the study keyed (its model file, its settings or the code changed during the study)")
    if hasattr(policy, "reset"):
        policy.reset()  # per-episode baselines: forget the controllers of the jobs before
    result = run_episodes(policy, list(seeds), env_kwargs=cell_kwargs(level, physics, cable_links), label=label,
                          scenario=cell_name(level, physics, cable_links), env_id=DEFAULT_ENV_ID)
    return [{"policy": label, "turbulence": level, "physics": physics, "seed": int(result.seeds[i]),
             "success": bool(result.success[i]), "miss_m": float(result.miss[i]),
             "touchdown": bool(result.touchdown[i]), "touchdown_speed_m_s": float(result.touchdown_speed[i]),
             "end_time_s": float(result.end_time[i]), "termination_reason": result.reasons[i],
             "cost_J": float(result.cost_J[i]), "cost_J_touchdown": float(result.cost_J_touchdown[i])}
            for i in range(result.success.size)]


def _worker_start() -> None:
    """A study worker's start: the solver workers' (one BLAS thread), and one torch thread for the agents."""
    import torch

    from baselines.worker_processes import worker_initializer

    worker_initializer()
    torch.set_num_threads(1)


_RAY_WORKER_STARTED = False


def _ray_run_job(*arguments) -> list[dict]:
    """:func:`run_job` as a Ray task: the worker started as :func:`_worker_start` on its first task."""
    global _RAY_WORKER_STARTED
    if not _RAY_WORKER_STARTED:
        _worker_start()
        _RAY_WORKER_STARTED = True
    return run_job(*arguments)


#: What ``--ray`` says where Ray is not installed.
RAY_MISSING = ("--ray (ray_address=) needs Ray, which is not installed in this environment: install towcable's "
               "rllib extra, pip install -e '.[rllib]' (in an environment of its own: Ray pins its own Gymnasium)")


def _import_ray():
    try:
        import ray
    except ImportError as error:
        raise ImportError(RAY_MISSING) from error
    return ray


def _run_on_ray(ray, address: str, jobs, arguments, keep, failures) -> None:
    """Every job as a Ray task of one CPU on the cluster at ``address`` (an initialized Ray as it is), each kept
    as it finishes; a job's error, unwrapped from Ray's, goes to ``failures``."""
    started = not ray.is_initialized()
    if started:
        ray.init(address=address)
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_ray_run_job)
        # The slowest jobs (NMPC) first, so that they do not finish last alone.
        ordered = sorted(jobs, key=lambda job: "NMPC" not in job.label)
        pending = {task.remote(*arguments(job)): job for job in ordered}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for reference in done:
                job = pending.pop(reference)
                try:
                    job_rows = ray.get(reference)
                except Exception as error:  # reported with its job after the others, as the job raised it
                    cause = getattr(error, "cause", None)
                    failures.append((job, cause if isinstance(cause, Exception) else error))
                    continue
                keep(job, job_rows)
    finally:
        if started:
            ray.shutdown()


def _read_cell(path: Path) -> list[dict]:
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    for row in rows:
        row["seed"] = int(row["seed"])
        for key in ("success", "touchdown"):
            row[key] = row[key] == "True"
        for key in ("miss_m", "touchdown_speed_m_s", "end_time_s", "cost_J", "cost_J_touchdown"):
            row[key] = float(row[key])
    return rows


def replaced_cell_report(job, replaced: list[dict], flown: list[dict]) -> str:
    """One line on a job flown again under a new key: how its rows compare, seed by seed, with those of the cell
    it replaces (the same policy, cell and seeds under another key), every column of :data:`EPISODE_COLUMNS`
    exactly. A code change that moved no episode reads "25 of 25 episodes as before"; one that did names each
    seed moved and what moved (the first five); NaN (no touchdown) in both is as before."""
    before = {row["seed"]: row for row in replaced}

    def same(a, b) -> bool:  # an episode without touchdown has NaN speed and J in both, as before
        return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))

    moved = []
    for row in flown:
        old = before.get(row["seed"])
        columns = [name for name in EPISODE_COLUMNS if old is None or not same(old.get(name), row[name])]
        if columns:
            moved.append((row, old, columns))
    text = f"{job} flown again under a new key: {len(flown) - len(moved)} of {len(flown)} episodes as before"
    if not moved:
        return text

    def shown(value):
        return f"{value:.8g}" if isinstance(value, float) else str(value)

    described = [f"seed {row['seed']} " + ("(not in it)" if old is None else "(" + ", ".join(
        f"{name} {shown(old[name])} -> {shown(row[name])}" for name in columns) + ")")
        for row, old, columns in moved[:5]]
    more = f" and {len(moved) - 5} more" if len(moved) > 5 else ""
    return f"{text}; moved: {'; '.join(described)}{more}"


def _cells_dir(output_dir, cells_dir) -> Path:
    """Where a study keeps its finished jobs: ``cells_dir``, by default ``output_dir/cells``."""
    return Path(output_dir) / "cells" if cells_dir is None else Path(cells_dir)


def _study_order(policies):
    """A study's order of rows (``key(row)``) and of ``(label, turbulence, physics)`` cells (``cell_key``): the
    policies' order, then the turbulence level, the physics (and a row's seed)."""
    order = {label: k for k, label in enumerate(policies)}

    def cell_key(label, level, setting):
        return order.get(label, len(order)), LEVELS.index(level), PHYSICS.index(setting)

    def key(row):
        return (*cell_key(row["policy"], row["turbulence"], row["physics"]), row["seed"])

    return key, cell_key


def _check_study(levels, physics, episodes, seed, extra_policies, cable_links) -> tuple[str, ...]:
    """``ValueError`` for a bad study argument; the optional rows' names (:func:`check_rows`)."""
    if isinstance(episodes, bool) or int(episodes) != episodes or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    for level in levels:
        for setting in physics:
            cell_kwargs(level, setting, cable_links)
    return check_rows(extra_policies)


def _study_jobs(levels, physics, episodes, seed, models, include_shipped, include_nmpc, extra_policies, cable_links,
                cells_dir):
    """``(policies, rows selected, jobs not kept, rows kept)`` of a study (:func:`robustness_study`'s arguments
    checked, ``cells_dir`` made)."""
    rows_selected = _check_study(levels, physics, episodes, seed, extra_policies, cable_links)
    models = tuple(str(m) for m in models)
    seeds = range(int(seed), int(seed) + int(episodes))
    policies, row_names = _built(models, include_shipped, include_nmpc, rows_selected)
    cells_dir = Path(cells_dir)
    cells_dir.mkdir(parents=True, exist_ok=True)
    # Jobs of at most CHUNK episodes, so that the workers share the slow policies evenly.
    chunks = [range(start, min(start + CHUNK, seeds.stop)) for start in range(seeds.start, seeds.stop, CHUNK)]
    jobs, rows = [], []
    for label, policy in policies.items():  # every key first: an agent of another env raises before any episode
        for level in levels:
            for setting in physics:
                for chunk in chunks:
                    key = job_key(label, policy, level, setting, chunk, row_names.get(label), cable_links)
                    job = _Job(label, level, setting, chunk, key, cells_dir, int(cable_links))
                    if job.path.exists():
                        rows += _read_cell(job.path)
                    else:
                        jobs.append(job)
    return policies, rows_selected, jobs, rows


def kept_rows(levels=LEVELS, physics=PHYSICS, episodes: int = DEFAULT_EPISODES, seed: int = DEFAULT_SEED,
              models=(), include_shipped: bool = True, include_nmpc: bool = True, extra_policies=(),
              cable_links: int = 2, output_dir="outputs/robustness", cells_dir=None) -> tuple[list[dict], list[tuple]]:
    """What a study (:func:`robustness_study`'s arguments) has kept in ``cells_dir`` (default ``output_dir/cells``),
    flying nothing: the rows of
    every (policy, cell) whose jobs are all kept, and the ``(label, turbulence, physics)`` of those with a job
    missing, left out whole (never summarized from part of their seeds), so that a long study's finished cells
    can be read while it runs or between its runs."""
    policies, _, jobs, rows = _study_jobs(levels, physics, episodes, seed, models, include_shipped, include_nmpc,
                                          extra_policies, cable_links, _cells_dir(output_dir, cells_dir))
    missing = {(job.label, job.level, job.physics) for job in jobs}
    key, cell_key = _study_order(policies)
    kept = sorted((r for r in rows if (r["policy"], r["turbulence"], r["physics"]) not in missing), key=key)
    return kept, sorted(missing, key=lambda cell: cell_key(*cell))


def robustness_study(levels=LEVELS, physics=PHYSICS, episodes: int = DEFAULT_EPISODES, seed: int = DEFAULT_SEED,
                     models=(), include_shipped: bool = True, include_nmpc: bool = True,
                     processes: int | None = None, output_dir="outputs/robustness",
                     progress: bool = True, ray_address: str | None = None, extra_policies=(),
                     cable_links: int = 2, cells_dir=None) -> list[dict]:
    """Fly every (policy, cell) not yet kept in ``cells_dir`` (default ``output_dir/cells``) under its key; return
    every episode's row.

    ``cable_links``: the cable every episode flies (:func:`cell_kwargs`; the policies are what they are, designed
    on two links: :mod:`agents.fidelity`).

    ``extra_policies``: names of :data:`OPTIONAL_ROWS`, flown after the default policies. ``ray_address``: run
    the jobs on that Ray cluster (``"local"``, ``"auto"``, an address: ``ray.init``'s) instead of ``processes``
    local workers (giving both is a ``ValueError``; ``ImportError`` before any episode where Ray is not
    installed). ``RuntimeError`` after the other jobs if any job raised (each failed job named; the finished
    kept).
    """
    from tqdm.auto import tqdm

    _check_study(levels, physics, episodes, seed, extra_policies, cable_links)
    ray = None
    if ray_address is not None:
        if not isinstance(ray_address, str) or not ray_address.strip():
            raise ValueError(f"ray_address must be a Ray address ('local', 'auto', HOST:PORT or ray://HOST:PORT), "
                             f"got {ray_address!r}")
        if processes is not None:
            raise ValueError(f"give processes ({processes!r}) or ray_address ({ray_address!r}), not both: on Ray "
                             "each job is a task of one CPU on the cluster")
        ray = _import_ray()
    models = tuple(str(m) for m in models)
    cells_dir = _cells_dir(output_dir, cells_dir)
    policies, rows_selected, jobs, rows = _study_jobs(levels, physics, episodes, seed, models, include_shipped,
                                                      include_nmpc, extra_policies, cable_links, cells_dir)
    processes = (os.cpu_count() or 1) if processes is None else int(processes)
    bar = tqdm(total=sum(len(job.seeds) for job in jobs), desc="robustness episodes", unit="ep",
               disable=not progress)
    failures = []

    def keep(job, job_rows):
        # The key beside, then the rows (floats by repr: the resumed run reads them exactly); the CSV marks it done.
        write_text_atomically(job.path.with_suffix(".json"), key_json(job.key) + "\n")
        write_rows_atomically(job.path, job_rows, EPISODE_COLUMNS)
        for stale in [*cells_dir.glob(f"{job.stem}__*.*"), cells_dir / f"{job.stem}.csv"]:
            if stale.suffix in (".csv", ".json") and stale.stem != job.path.stem:
                if stale.suffix == ".csv" and stale.exists():  # say what the new key moved before it goes
                    try:
                        bar.write(replaced_cell_report(job, _read_cell(stale), job_rows))
                    except (OSError, ValueError, KeyError) as error:
                        bar.write(f"{job} flown again under a new key; the cell it replaces ({stale.name}) "
                                  f"could not be read: {error!r}")
                stale.unlink(missing_ok=True)  # the same label, cell and seeds under another key
        rows.extend(job_rows)
        bar.update(len(job.seeds))

    def arguments(job):
        return (job.label, job.level, job.physics, job.seeds, models, include_shipped, include_nmpc,
                key_digest(job.key), rows_selected, job.cable_links)

    try:
        if ray is not None:
            if jobs:
                _run_on_ray(ray, ray_address, jobs, arguments, keep, failures)
        elif processes <= 1 or len(jobs) <= 1:
            for job in jobs:
                try:
                    job_rows = run_job(*arguments(job))
                except Exception as error:  # reported with its job after the others
                    failures.append((job, error))
                    continue
                keep(job, job_rows)
        else:
            context = multiprocessing.get_context("spawn")
            with concurrent.futures.ProcessPoolExecutor(max_workers=processes, mp_context=context,
                                                        initializer=_worker_start) as pool:
                # The slowest jobs (NMPC) first, so that they do not finish last alone.
                ordered = sorted(jobs, key=lambda job: "NMPC" not in job.label)
                futures = {pool.submit(run_job, *arguments(job)): job for job in ordered}
                for future in concurrent.futures.as_completed(futures):
                    try:
                        job_rows = future.result()
                    except Exception as error:  # reported with its job after the others
                        failures.append((futures[future], error))
                        continue
                    keep(futures[future], job_rows)
    finally:
        bar.close()
    if failures:
        listed = "\n".join(f"  {job}: {type(error).__name__}: {error}" for job, error in failures)
        raise RuntimeError(f"{len(failures)} of {len(jobs)} jobs failed; the {len(jobs) - len(failures)} finished "
                           f"are kept in {cells_dir}, and a re-run flies only the missing ones:\n{listed}") \
            from failures[0][1]
    rows.sort(key=_study_order(policies)[0])
    return rows


def _paired(group, base, label, reference, cell) -> dict:
    """``group`` (one policy's rows of a cell) against ``base`` (the reference's), paired by seed."""
    seeds, base_seeds = [r["seed"] for r in group], [r["seed"] for r in base]
    if sorted(seeds) != sorted(base_seeds) or len(set(seeds)) != len(seeds):
        only, only_base = sorted(set(seeds) - set(base_seeds)), sorted(set(base_seeds) - set(seeds))
        raise ValueError(f"{label!r} and the reference {reference!r} flew other seeds in {cell_name(*cell)} "
                         f"(only {label!r}: {only}, only the reference: {only_base}, repeated: "
                         f"{len(seeds) != len(set(seeds))}); pairing needs the same seeds once each")
    mine = sorted(group, key=lambda r: r["seed"])
    theirs = sorted(base, key=lambda r: r["seed"])
    columns = paired_columns([r["success"] for r in mine], [r["success"] for r in theirs],
                             [r["miss_m"] for r in mine], [r["miss_m"] for r in theirs],
                             [r["cost_J"] for r in mine], [r["cost_J"] for r in theirs])
    return {"reference": reference, **{name: columns[name] for name in PAIRED_COLUMNS if name != "reference"}}


def gap_closed(success: float, reference: float, ceiling: float) -> float:
    """The fraction of the gap from the reference's success rate to the ceiling's that ``success`` closes,
    ``(success - reference) / (ceiling - reference)``: 0 at the reference, 1 at the ceiling, negative below the
    reference; NaN where the ceiling lands no more than the reference (no gap to close: in calm air without
    model error NMPC landed 200 of 200 and the env-ending replay 198, and a ratio over that -1 point would
    read 65 for the open loop)."""
    gap = ceiling - reference
    return (success - reference) / gap if gap > 0 else math.nan


def summarize(rows, reference: str | None = None, ceiling: str | None = None) -> list[dict]:
    """Per policy and cell (``SUMMARY_COLUMNS``); with ``reference`` (a policy's label), each policy paired by seed
    against it in every cell (``PAIRED_COLUMNS``; ``ValueError`` if the seeds differ or it flew none there),
    else those columns empty; with ``ceiling`` too (a policy's label), each policy's :func:`gap_closed` of the
    success rate in every cell (``CEILING_COLUMNS``; ``ValueError`` if the ceiling flew none there), else those
    columns empty."""
    groups: dict = {}
    for row in rows:
        groups.setdefault((row["policy"], row["turbulence"], row["physics"]), []).append(row)
    labels = list(dict.fromkeys(g[0] for g in groups))
    if reference is not None and reference not in labels:
        raise ValueError(f"reference {reference!r} is none of the policies {labels}")
    if ceiling is not None:
        if ceiling not in labels:
            raise ValueError(f"ceiling {ceiling!r} is none of the policies {labels}")
        if reference is None:
            raise ValueError(f"the ceiling {ceiling!r} needs a reference: the gap closed is measured from it")
    rates = {group: sum(r["success"] for r in members) / len(members) for group, members in groups.items()}
    summary = []
    for (label, level, setting), group in groups.items():
        successes = sum(r["success"] for r in group)
        low, high = wilson_interval(successes, len(group))
        speeds = [r["touchdown_speed_m_s"] for r in group]
        entry = {
            "policy": label, "turbulence": level, "physics": setting, "episodes": len(group),
            "successes": successes, "success_rate": successes / len(group), "success_ci_low": low,
            "success_ci_high": high, "miss_median_m": finite_percentile([r["miss_m"] for r in group], 50),
            "miss_p95_m": finite_percentile([r["miss_m"] for r in group], 95),
            "touchdown_speed_median_m_s": finite_percentile(speeds, 50),
            "touchdown_speed_p95_m_s": finite_percentile(speeds, 95),
            "cost_J_mean": float(np.mean([r["cost_J"] for r in group])),
            "touchdowns": sum(r["touchdown"] for r in group),
            **dict.fromkeys(PAIRED_COLUMNS), **dict.fromkeys(CEILING_COLUMNS),
        }
        if reference is not None:
            entry["reference"] = reference
            if label != reference:
                base = groups.get((reference, level, setting))
                if base is None:
                    raise ValueError(f"the reference {reference!r} flew no episode in {cell_name(level, setting)}, "
                                     f"where {label!r} flew {len(group)}")
                entry.update(_paired(group, base, label, reference, (level, setting)))
            if ceiling is not None:
                if (ceiling, level, setting) not in rates:
                    raise ValueError(f"the ceiling {ceiling!r} flew no episode in {cell_name(level, setting)}, "
                                     f"where {label!r} flew {len(group)}")
                entry["ceiling"] = ceiling
                entry["gap_closed"] = gap_closed(entry["success_rate"], rates[(reference, level, setting)],
                                                 rates[(ceiling, level, setting)])
                if label != ceiling:
                    entry.update(_bound(group, groups[(ceiling, level, setting)]))
        summary.append(entry)
    return summary


def _bound(group, ceiling_group) -> dict:
    """The J bound of the ceiling over ``group`` (:data:`CEILING_COLUMNS`' last three), on the seeds both landed."""
    star = {r["seed"]: r["cost_J_touchdown"] for r in ceiling_group if r["success"]}
    margins = [r["cost_J_touchdown"] - star[r["seed"]] for r in group if r["success"] and r["seed"] in star]
    return {"bound_pairs": len(margins), "below_ceiling_J": sum(m < -BOUND_TOLERANCE for m in margins),
            "ceiling_J_margin_min": min(margins) if margins else float("nan")}


def bound_markdown_table(summary) -> str:
    """Per policy and cell: the episodes (of those both landed) that cost less than the ceiling's J minus
    :data:`BOUND_TOLERANCE`, and the least J difference (policy minus ceiling); empty without a ceiling."""
    def text(entry):
        if entry.get("bound_pairs") is None:
            return ""
        margin = entry["ceiling_J_margin_min"]
        return f"{entry['below_ceiling_J']} of {entry['bound_pairs']}" + ("" if math.isnan(margin) else
                                                                           f", min {margin:+.4f}")
    return _cell_table(summary, text)


def _cell_table(summary, text) -> str:
    """A markdown table of ``text(entry)`` per policy (rows) and cell (columns); empty where a policy has none."""
    cells = list(dict.fromkeys((s["turbulence"], s["physics"]) for s in summary))
    labels = list(dict.fromkeys(s["policy"] for s in summary))
    lookup = {(s["policy"], s["turbulence"], s["physics"]): s for s in summary}
    header = "| policy | " + " | ".join(f"{level}, physics {setting}" for level, setting in cells) + " |"
    lines = [header, "|---" * (len(cells) + 1) + "|"]
    for label in labels:
        entries = ["" if lookup.get((label, *cell)) is None else text(lookup[(label, *cell)]) for cell in cells]
        lines.append(f"| {label} | " + " | ".join(entries) + " |")
    return "\n".join(lines) + "\n"


def markdown_table(summary) -> str:
    """Success (95 % interval) per policy, a column per cell."""
    return _cell_table(summary, lambda s: f"{100 * s['success_rate']:.1f} % "
                                          f"[{100 * s['success_ci_low']:.0f}, {100 * s['success_ci_high']:.0f}]")


def _gap_text(entry) -> str:
    value = entry["gap_closed"]
    if value is None:
        return ""
    return "no gap" if math.isnan(value) else f"{value:+.2f}"


def gap_markdown_table(summary) -> str:
    """The fraction of the gap from the reference to the ceiling closed (:func:`gap_closed`) per policy, a column
    per cell (``no gap`` where the ceiling's success equals the reference's); empty cells without a ceiling."""
    return _cell_table(summary, _gap_text)


def paired_markdown_table(summary) -> str:
    """Each policy against the reference per cell: successes, their difference, the discordant pairs, the exact
    McNemar p, the paired differences of miss and J (policy minus reference, 95 % intervals) and the fraction of
    the gap to the ceiling closed (empty without a ceiling)."""
    header = ("policy", "cell", "reference", "pairs", "success (policy / reference)", "difference",
              "discordant (policy only / reference only)", "McNemar p", "Δ miss (m) [95 % CI]", "Δ cost J [95 % CI]",
              "gap closed")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lookup = {(s["policy"], s["turbulence"], s["physics"]): s for s in summary}
    for s in summary:
        if s["reference"] is None or s["policy"] == s["reference"]:
            continue
        base = lookup[(s["reference"], s["turbulence"], s["physics"])]
        lines.append("| " + " | ".join([
            s["policy"], f"{s['turbulence']}, physics {s['physics']}", s["reference"], str(s["pairs"]),
            f"{100 * s['success_rate']:.1f} % / {100 * base['success_rate']:.1f} %",
            f"{100 * s['success_diff']:+.1f} pp", f"{s['policy_only']} / {s['reference_only']}",
            f"{s['mcnemar_p']:.2g}",
            f"{s['miss_diff_mean_m']:+.2f} [{s['miss_diff_low_m']:+.2f}, {s['miss_diff_high_m']:+.2f}]",
            f"{s['cost_J_diff_mean']:+.4f} [{s['cost_J_diff_low']:+.4f}, {s['cost_J_diff_high']:+.4f}]",
            _gap_text(s)]) + " |")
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
    return save_figure_atomically(figure, path)


def main(args) -> int:
    import time

    started = time.perf_counter()
    include_shipped, include_nmpc = not args.no_shipped, not args.no_nmpc
    extra = check_rows(getattr(args, "rows", None) or ())
    # Resolved before any episode, so that a bad --reference or --ceiling costs nothing.
    reference = study_reference(getattr(args, "reference", None), args.model, include_shipped, include_nmpc, extra)
    if getattr(args, "reference", None) is None and not include_nmpc:
        print(f"paired statistics against {reference!r}, the first policy (NMPC left out; --reference LABEL "
              "picks another)")
    ceiling = study_ceiling(getattr(args, "ceiling", None), args.model, include_shipped, include_nmpc, extra)
    if getattr(args, "kept_only", False):
        cells_dir = _cells_dir(args.output_dir, getattr(args, "cells_dir", None))
        rows, missing = kept_rows(args.levels, args.physics, args.episodes, args.seed, args.model, include_shipped,
                                  include_nmpc, extra, cells_dir=cells_dir)
        # A cell is summarized only where the reference (and the ceiling) were flown whole too.
        flown = {(r["policy"], r["turbulence"], r["physics"]) for r in rows}
        needed = [label for label in (reference, ceiling) if label is not None]
        partial = sorted({(r["turbulence"], r["physics"]) for r in rows
                          if any((label, r["turbulence"], r["physics"]) not in flown for label in needed)})
        rows = [r for r in rows if (r["turbulence"], r["physics"]) not in partial]
        print(f"--kept-only: {len(rows)} episodes kept in {cells_dir}; left out, a job not kept: "
              + (", ".join(f"{label!r} on {cell_name(level, setting)}" for label, level, setting in missing) or "none")
              + ("; cells without the reference's or the ceiling's: "
                 + ", ".join(cell_name(*cell) for cell in partial) if partial else ""))
        if not rows:
            raise ValueError(f"--kept-only: no cell of {cells_dir} is kept whole for the reference {reference!r} "
                             "and a policy: nothing to summarize")
    else:
        rows = robustness_study(args.levels, args.physics, args.episodes, args.seed, args.model,
                                include_shipped=include_shipped, include_nmpc=include_nmpc,
                                processes=args.processes, output_dir=args.output_dir,
                                progress=not args.no_progress_bar, ray_address=getattr(args, "ray", None),
                                extra_policies=extra, cells_dir=getattr(args, "cells_dir", None))
    summary = summarize(rows, reference, ceiling)
    directory = Path(args.output_dir)
    write_rows_atomically(directory / "episodes.csv", rows, EPISODE_COLUMNS)
    write_rows_atomically(directory / "robustness.csv", summary, SUMMARY_COLUMNS)
    table = markdown_table(summary)
    if ceiling is not None:
        table += (f"\nFraction of the gap in success from {reference} to the ceiling, {ceiling}, closed (0 at the "
                  f"reference, 1 at the ceiling):\n\n" + gap_markdown_table(summary))
        table += (f"\nThe ceiling's J as a bound: of the episodes a policy and {ceiling} both landed, those that cost "
                  f"less than its J - {BOUND_TOLERANCE:g} (J to the touchdown instant), and the least difference:\n\n"
                  + bound_markdown_table(summary))
    paired = (f"Paired against {reference} on the same seeds (policy minus reference; 95 % intervals, exact "
              f"McNemar p):\n\n" + paired_markdown_table(summary))
    write_text_atomically(directory / "robustness.md", table + "\n" + paired)
    figure = plot_success(summary, directory / "robustness.png")
    print(table)
    print(paired)
    for s in summary:
        print(f"  {s['policy']:40s} {s['turbulence']:9s} physics {s['physics']:3s}  miss p95 {s['miss_p95_m']:8.2f} m"
              f"  touchdown speed p95 {s['touchdown_speed_p95_m_s']:6.1f} m/s  J {s['cost_J_mean']:.4f}")
    print(f"wrote {directory / 'robustness.csv'}, robustness.md, episodes.csv, {figure.name} "
          f"({time.perf_counter() - started:.0f} s)")
    return 0
