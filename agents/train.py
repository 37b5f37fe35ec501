"""Train PPO or SAC on CableRendezvous-v0 or CableDelivery-v0 from an rl-baselines3-zoo hyperparameter file.

    towcable train --algo ppo|sac [--residual] [--seed 0] [--n-timesteps N] [--hyperparams FILE] [--log-dir runs/]

The file (default ``agents/hyperparams/<algo>.yml``, a plain policy; ``--residual``:
``<algo>_residual.yml``, a residual on the LQR tracker) is the zoo's layout plus a
top-level ``towcable:`` section of ours (``eval_freq``, ``n_eval_episodes``,
``checkpoint_freq``) that the zoo ignores; :mod:`agents.zoo_config` validates it before
anything is built. The file's top-level key is the env id (the zoo's layout; one of
:data:`agents.env_ids.ENV_IDS`): training, the evaluations, the demonstrations, the final
figures on the test seeds, ``run.json`` and every saved model's metadata (``env_id``) use
it. Collection runs on :class:`agents.vec_env.SB3CableVecEnv` (the native
vector env, same-step autoreset), the residual (``env_wrapper:
agents.residual.ResidualActionWrapper``) applied on the batch.

A run directory ``<log-dir>/<algo>_seed<S>/`` gets ``model.zip`` and ``best_model.zip``
(best on the evaluation seeds 5000..; absent with ``eval_freq <= 0``), self-contained:
SB3's archive with our ``towcable.json`` (residual settings, run record, final
figures) and the VecNormalize statistics inside (:mod:`agents.loading`);
``checkpoints/<algo>_<steps>_steps.zip`` (the same format); ``run.json`` (the run
record); ``evaluations.csv`` (steps, wall time, success rate, mean return per evaluation; SB3's
``evaluations.npz`` too) and ``learning_curve.png``; TensorBoard logs in ``tb/``.
A run that fails leaves no empty run directory behind.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import numbers
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from towcable_env.files import write_text_atomically
from agents.curves import EVAL_SEED, plot_learning_curves
from agents.loading import ALGORITHMS, algorithm_class, load_agent, save_agent, update_metadata
from agents.zoo_config import (ENV_ID, HYPERPARAMS_DIR, RESIDUAL_WRAPPER, ConfigError, TrainConfig,  # noqa: F401
                               algorithm_kwargs, check_policy_kwargs, default_path, env_id_of, load_config,
                               read_yaml)

__all__ = ["EVAL_SEED", "TEST_SEED", "FINAL_MODELS", "test_seeds", "load_hyperparams", "build_env", "agent_env_id",
           "evaluate_agent", "final_evaluation", "plot_learning_curves", "train", "main",
           "load_agent"]  # load_agent: re-exported for agents.train.load_agent's old users

#: The final evaluation's test seeds start here (compare's 1000..1199), apart from the evaluation
#: during training (``EVAL_SEED`` = 5000..) and the demonstrations.
TEST_SEED = 1000
#: Demonstration episodes of run seed ``s`` start at ``DEMONSTRATION_SEED + DEMONSTRATION_SEED * s``: far from both.
DEMONSTRATION_SEED = 100_000


def load_hyperparams(path, env_id: str | None = None) -> dict:
    """The block of ``env_id`` (default: the file's env id, :func:`agents.zoo_config.env_id_of`) in a zoo-style
    YAML file, as written (a copy; not validated)."""
    data = read_yaml(path)
    if env_id is None:
        env_id = env_id_of(data, str(path))
    if not isinstance(data, dict) or not isinstance(data.get(env_id), dict):
        raise ValueError(f"{path} has no top-level key {env_id!r} (zoo layout: env id, then its hyperparameters)")
    return dict(data[env_id])


def build_env(config: TrainConfig, n_envs: int, seed: int):
    """The SB3 VecEnv of a run in its env id (``VecMonitor`` over :class:`~agents.vec_env.SB3CableVecEnv`,
    residual if set)."""
    from agents.residual import lqr_policy
    from agents.vec_env import make_sb3_vec_env

    residual = config.residual
    base = lqr_policy(residual.safety_margin, residual.terminal_tip_weight) if residual else None
    return make_sb3_vec_env(n_envs, config.env_kwargs, seed=seed, base_policy=base,
                            residual_scale=residual.scale if residual else 0.2, env_id=config.env_id,
                            history_length=config.history_length)


def test_seeds(env_id: str) -> range:
    """The seeds a run's final evaluation flies: a task's test seeds (:data:`agents.tasks.TASKS`), else
    ``TEST_SEED`` on (compare's 1000..1199)."""
    from agents.tasks import TASKS

    return TASKS[env_id].test_seeds if env_id in TASKS else range(TEST_SEED, TEST_SEED + 200)


# -- evaluation on raw observations -----------------------------------------------------------------------------
def agent_env_id(policy) -> str:
    """The env id a loaded agent was trained on: its metadata's ``env_id`` (models from before it: the rendezvous)."""
    from agents.env_ids import check_env_id

    metadata = getattr(policy, "metadata", None) or {}
    return check_env_id(metadata.get("env_id", ENV_ID), "the model's env_id")


def evaluate_agent(policy, episodes: int = 100, seed: int = TEST_SEED, env_kwargs: dict | None = None,
                   env_id: str | None = None) -> dict:
    """Success rate, miss and touchdown time of ``policy`` on ``episodes`` random-gust episodes (seeds seed+i)
    of ``env_id`` (default: the one the agent's metadata names, :func:`agent_env_id`), with the agent's own
    env keyword arguments and ``env_kwargs`` over them (:func:`agents.episodes.run_episodes`).

    Where any episode touched down, also the tip's ground speed at touchdown (m/s, over the
    touchdowns): ``touchdown_speed_mean``, ``touchdown_speed_median``, ``touchdown_speed_p95``.
    """
    return _evaluation(policy, episodes, seed, env_kwargs, env_id)[0]


def _evaluation(policy, episodes: int, seed: int, env_kwargs: dict | None, env_id: str | None, label="policy"):
    """:func:`evaluate_agent`'s figures and the episodes they summarize (an ``EpisodeResults``)."""
    from agents.episodes import run_episodes

    env_id = agent_env_id(policy) if env_id is None else env_id
    result = run_episodes(policy, seeds=list(range(seed, seed + episodes)), options=None, env_kwargs=env_kwargs,
                          env_id=env_id, label=label)
    figures = {"env_id": result.env_id, **{k: v for k, v in result.summary().items() if k != "policy"}}
    speeds = result.touchdown_speed[np.isfinite(result.touchdown_speed)] if result.touchdown_speed is not None \
        else np.array([])
    if speeds.size:
        figures.update({"touchdown_speed_mean": float(speeds.mean()),
                        "touchdown_speed_median": float(np.median(speeds)),
                        "touchdown_speed_p95": float(np.percentile(speeds, 95))})
    return figures, result


#: The models a run saves, in the order its final evaluation flies them (the pretrained one is the pairs' reference).
FINAL_MODELS = ("pretrained_model", "model", "best_model")


def final_evaluation(run_dir, episodes: int, env_id: str, env_kwargs: dict | None = None) -> dict:
    """A run's saved models (:data:`FINAL_MODELS`, those in ``run_dir``) flown on the first ``episodes`` test seeds
    of ``env_id`` (:func:`test_seeds`), each with its env keyword arguments and ``env_kwargs`` over them.

    Returns the run record's keys: ``final_eval_<model>``, :func:`evaluate_agent`'s figures, and, where the
    run was pretrained, ``final_eval_paired``: ``{model: row}``, the RL phase's models each against the
    pretrained one on the same seeds (:func:`agents.compare.paired_row`: exact McNemar, paired intervals of
    J and miss): what RL added to its own starting policy.
    """
    from agents.compare import paired_row

    run_dir, first = Path(run_dir), test_seeds(env_id).start
    figures, results = {}, {}
    for name in FINAL_MODELS:
        path = run_dir / f"{name}.zip"
        if path.exists():
            figures[name], results[name] = _evaluation(load_agent(path), episodes, first, env_kwargs, env_id,
                                                       label=name)
    record = {f"final_eval_{name}": value for name, value in figures.items()}
    if "pretrained_model" in results:
        record["final_eval_paired"] = {name: paired_row(result, results["pretrained_model"])
                                       for name, result in results.items() if name != "pretrained_model"}
    return record


# -- the run ---------------------------------------------------------------------------------------------------
def _command_line_overrides(config: TrainConfig, n_timesteps, eval_freq, n_eval_episodes) -> TrainConfig:
    """The command line's budget and evaluation settings over the file's, checked like the file's."""
    changes = {}
    for name, value, minimum in (("n_timesteps", n_timesteps, 1), ("eval_freq", eval_freq, None),
                                 ("n_eval_episodes", n_eval_episodes, 1)):
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or (minimum and value < minimum):
            raise ConfigError(f"{name} must be an integer{f' >= {minimum}' if minimum else ''}, got {value!r}")
        changes[name] = int(value)
    return config.replace(**changes)


@contextlib.contextmanager
def _run_directory(run_dir: Path):
    """Creates ``run_dir``; if the run fails, removes the directories it created that stayed empty."""
    existed = run_dir.exists()
    run_dir.mkdir(parents=True, exist_ok=True)
    try:
        yield run_dir
    except BaseException:
        if not existed:
            for folder, _, _ in sorted(os.walk(run_dir), key=lambda entry: -len(entry[0])):
                with contextlib.suppress(OSError):
                    os.rmdir(folder)  # only empty ones
        raise


def _callbacks(config: TrainConfig, run_dir: Path, eval_env, save, max_minutes, verbose, run_started: float):
    """Evaluation (best model saved by ``save``), checkpoints (the same format), the actor warm-up and the
    wall-clock limit (``max_minutes`` from ``run_started``, the run's start, demonstrations included);
    :mod:`agents.callbacks`."""
    from agents.callbacks import ActorWarmup, Checkpoints, SaveBest, SeededEvalCallback, WallClockLimit

    callbacks = []
    if eval_env is not None:
        callbacks.append(SeededEvalCallback(
            eval_env, seed=EVAL_SEED, csv_path=run_dir / "evaluations.csv", run_started=run_started,
            callback_on_new_best=SaveBest(save, run_dir / "best_model.zip"), n_eval_episodes=config.n_eval_episodes,
            eval_freq=max(config.eval_freq // config.n_envs, 1), log_path=str(run_dir), best_model_save_path=None,
            deterministic=True, verbose=verbose))
    if config.checkpoint_freq > 0:
        callbacks.append(Checkpoints(max(config.checkpoint_freq // config.n_envs, 1), save, run_dir / "checkpoints",
                                     config.algo))
    if config.actor_warmup_steps > 0:
        callbacks.append(ActorWarmup(config.actor_warmup_steps))
    if max_minutes is not None:
        callbacks.append(WallClockLimit(run_started, max_minutes))
    return callbacks


def train(algo: str, seed: int = 0, n_timesteps: int | None = None, hyperparams_path=None, log_dir="runs",
          progress_bar: bool = True, eval_freq: int | None = None, n_eval_episodes: int | None = None,
          final_eval_episodes: int = 200, tensorboard: bool = True, verbose: int = 1,
          max_minutes: float | None = None, overrides: dict | None = None, residual: bool = False,
          project_overrides: dict | None = None) -> dict:
    """Train ``algo`` ('ppo' or 'sac'); returns the run record (also written as ``run.json``).

    ``hyperparams_path`` defaults to ``agents/hyperparams/<algo>.yml`` (``<algo>_residual.yml``
    with ``residual``); ``overrides`` replace keys of its env block and ``project_overrides``
    keys of its ``towcable:`` section (e.g. a smaller
    ``n_steps`` in tests); ``n_timesteps``, ``eval_freq``, ``n_eval_episodes`` the file's.
    The file and these are validated before anything is built (``ValueError``).
    """
    algo = str(algo).lower()
    if algo not in ALGORITHMS:
        raise ConfigError(f"algo must be one of {list(ALGORITHMS)}, got {algo!r}")
    if hyperparams_path is not None and residual:
        raise ConfigError("give either a hyperparameter file or residual=True (which picks <algo>_residual.yml)")
    hyperparams_path = Path(hyperparams_path) if hyperparams_path else default_path(algo, residual)
    config = _command_line_overrides(load_config(hyperparams_path, algo, overrides, project_overrides), n_timesteps, eval_freq,
                                     n_eval_episodes)
    if max_minutes is not None and (isinstance(max_minutes, bool) or not isinstance(max_minutes, numbers.Real)
                                    or not math.isfinite(max_minutes) or max_minutes <= 0):
        raise ConfigError(f"max_minutes must be a real number > 0, got {max_minutes!r}")
    if isinstance(final_eval_episodes, bool) or not isinstance(final_eval_episodes, int) or final_eval_episodes < 0:
        raise ConfigError(f"final_eval_episodes must be an integer >= 0, got {final_eval_episodes!r}")

    import torch

    cls = algorithm_class(algo)
    if config.imitation_bootstrap:
        from agents.ibrl import IBRLSAC

        cls = IBRLSAC
    elif config.calql_weight:
        from agents.calql import CalQLSAC

        cls = CalQLSAC
    elif config.actor_bc_weight:
        from agents.actor_bc import BehaviourClonedSAC

        cls = BehaviourClonedSAC
    elif config.critic_layer_norm:
        from agents.rlpd import RLPDSAC

        cls = RLPDSAC
    if config.critic_layer_norm:  # IBRL's policy is an RLPDPolicy too
        config = config.replace(policy_kwargs={**(config.policy_kwargs or {}), "critic_layer_norm": True})
    check_policy_kwargs(cls, config)
    algo_kwargs = algorithm_kwargs(config)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    torch.set_num_threads(1)
    run_dir = run_directory(log_dir, algo, seed)
    with _run_directory(run_dir):
        return _run(config, cls, algo_kwargs, seed, run_dir, progress_bar=progress_bar,
                    final_eval_episodes=final_eval_episodes, tensorboard=tensorboard, verbose=verbose,
                    max_minutes=max_minutes)


def _run(config: TrainConfig, cls, algo_kwargs: dict, seed: int, run_dir: Path, progress_bar: bool,
         final_eval_episodes: int, tensorboard: bool, verbose: int, max_minutes) -> dict:
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    set_random_seed(seed)
    env = build_env(config, config.n_envs, seed)
    eval_env = build_env(config, min(config.n_eval_episodes, 50), EVAL_SEED) if config.eval_freq > 0 else None
    if config.normalize is not None:
        # as the zoo: the algorithm's gamma; evaluation on frozen statistics and raw rewards
        norm_kwargs = {**config.normalize, "gamma": algo_kwargs.get("gamma", config.normalize.get("gamma", 0.99))}
        env = VecNormalize(env, **norm_kwargs)
        if eval_env is not None:
            eval_env = VecNormalize(eval_env, **{**norm_kwargs, "training": False, "norm_reward": False})
    if config.demonstration_fraction:  # RLPD's symmetric sampling from the demonstrations' transitions
        from agents.calql import CalibratedReplayBuffer
        from agents.rlpd import DemonstrationReplayBuffer

        # Its n-step returns are the buffer's (SB3 sets them up only for its own buffer).
        buffer_kwargs = {"demonstration_fraction": config.demonstration_fraction,
                         "n_steps": algo_kwargs.get("n_steps", 1), "gamma": algo_kwargs.get("gamma", 0.99)}
        buffer_class = CalibratedReplayBuffer if config.calql_weight else DemonstrationReplayBuffer
        algo_kwargs = {**{k: v for k, v in algo_kwargs.items() if k != "n_steps"},
                       "replay_buffer_class": buffer_class, "replay_buffer_kwargs": buffer_kwargs}
    if config.calql_weight:  # Cal-QL's penalty: its weight and sampled actions are the algorithm's arguments
        algo_kwargs = {**algo_kwargs, "calql_weight": config.calql_weight, "calql_actions": config.calql_actions}
    if config.actor_bc_weight:  # TD3+BC's term on the actor: its weight is the algorithm's argument
        algo_kwargs = {**algo_kwargs, "actor_bc_weight": config.actor_bc_weight}
    model = cls(config.policy, env, seed=seed, verbose=verbose, device="cpu", policy_kwargs=config.policy_kwargs,
                tensorboard_log=str(run_dir / "tb") if tensorboard else None, **algo_kwargs)
    residual = config.residual
    record: dict[str, Any] = {
        "algo": config.algo, "seed": seed, "n_timesteps": config.n_timesteps, "n_envs": config.n_envs,
        "policy": config.policy, "residual": residual is not None,
        "residual_scale": residual.scale if residual else None,
        "lqr_safety_margin": residual.safety_margin if residual else None,
        "lqr_terminal_tip_weight": residual.terminal_tip_weight if residual else None,
        "observation_history": config.history_length,
        "normalize": config.normalize, "env_kwargs": config.env_kwargs, "hyperparams_file": str(config.path),
        "hyperparams": config.zoo_block, "towcable": config.project, "env_id": config.env_id, "eval_seed": EVAL_SEED,
        "eval_freq": config.eval_freq, "n_eval_episodes": config.n_eval_episodes, "max_minutes": max_minutes,
    }
    def save(path: Path, extra: dict):
        save_agent(model, path, {**record, **extra}, vec_normalize=env if config.normalize is not None else None)

    started = time.perf_counter()
    try:
        if config.demonstrations is not None:
            from agents.demonstrations import pretrain

            flown = [] if config.demonstration_fraction else None
            labelled = [] if config.actor_bc_weight else None
            rounds = pretrain(model, config.demonstrations, seed=DEMONSTRATION_SEED * (1 + seed),
                              env_kwargs=config.env_kwargs, progress=progress_bar,
                              log=print if verbose else (lambda *_: None), env_id=config.env_id,
                              history_length=config.history_length, transitions=flown, labelled=labelled)
            if flown:
                from agents.rlpd import prior_data

                model.replay_buffer.add_demonstrations(*prior_data(flown))
            if labelled:  # TD3+BC's term reads the states the clone was fitted on and the expert's actions there
                model.replay_buffer.add_expert_labels(*labelled[0])
            if config.imitation_bootstrap:  # IBRL: the pretrained actor, frozen, proposes from now on
                model.policy.freeze_imitation()
            record["demonstrations"] = {**dataclasses.asdict(config.demonstrations), "rounds": rounds,
                                        "first_seed": DEMONSTRATION_SEED * (1 + seed),
                                        "wall_time_s": time.perf_counter() - started}
            save(run_dir / "pretrained_model.zip", {"timesteps_at_save": 0})
        callbacks = _callbacks(config, run_dir, eval_env, save, max_minutes, verbose, started)
        model.learn(total_timesteps=config.n_timesteps, callback=CallbackList(callbacks),
                    progress_bar=progress_bar, tb_log_name=config.algo)
        wall = time.perf_counter() - started
        record.update({"wall_time_s": wall, "timesteps_done": int(model.num_timesteps),
                       "steps_per_s": model.num_timesteps / wall})
        save(run_dir / "model.zip", {})
        if final_eval_episodes > 0:
            test_seed = test_seeds(config.env_id).start
            record.update(final_evaluation(run_dir, final_eval_episodes, config.env_id, config.env_kwargs))
            for name in FINAL_MODELS:
                if f"final_eval_{name}" in record:
                    update_metadata(run_dir / f"{name}.zip", {"final_eval": {
                        "seeds": f"{test_seed}..{test_seed + final_eval_episodes - 1}",
                        **record[f"final_eval_{name}"]}})
        write_text_atomically(run_dir / "run.json", json.dumps(record, indent=2, default=str))
        plot_learning_curves([run_dir], run_dir / "learning_curve.png")
    finally:
        env.close()
        if eval_env is not None:
            eval_env.close()
    return record


def run_directory(log_dir, algo: str, seed: int) -> Path:
    """Where a run of ``algo`` with ``seed`` writes: ``<log_dir>/<algo>_seed<seed>``."""
    return Path(log_dir) / f"{str(algo).lower()}_seed{seed}"


def run_summary(record: dict, run_dir) -> "rich.console.Group":  # noqa: F821
    """A run's record as two short tables (the run; each final evaluation's success with its 95 % Wilson
    interval), for the terminal; ``run.json`` keeps the whole record."""
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    def row(table, *cells):
        table.add_row(*(Text(str(cell)) for cell in cells))  # plain text: a path or a dict is no markup

    run_dir = Path(run_dir)
    kind = (f"residual on the LQR tracker (scale {record['residual_scale']:g})" if record.get("residual")
            else "plain policy")
    done = record.get("timesteps_done", record["n_timesteps"])
    run = Table(title=f"towcable train: {record['algo'].upper()} on {record['env_id']}", show_header=False)
    run.add_column(style="bold")
    run.add_column()
    row(run, "run directory", str(run_dir))
    row(run, "environment", f"{record['env_id']} {record['env_kwargs'] or ''}".rstrip())
    row(run, "algorithm", f"{record['algo'].upper()}, {kind}, {record['n_envs']} envs")
    row(run, "seed", f"{record['seed']} (training evaluations on seeds {record['eval_seed']}..)")
    row(run, "env steps", f"{done:,} of {record['n_timesteps']:,}"
        + (f" in {record['wall_time_s'] / 60:.1f} min" if "wall_time_s" in record else ""))
    for name in ("model.zip", "best_model.zip", "pretrained_model.zip"):
        if (run_dir / name).exists():
            row(run, f"saved {name.removesuffix('.zip').replace('_', ' ')}", str(run_dir / name))
    row(run, "run record", str(run_dir / "run.json"))
    evaluations = [(name, record[f"final_eval_{name}"]) for name in FINAL_MODELS if f"final_eval_{name}" in record]
    if not evaluations:
        return Group(run, "no final evaluation (--final-eval-episodes 0)")
    pairs = record.get("final_eval_paired") or {}  # each RL model against the pretrained one, same seeds
    table = Table(title=f"final evaluation in {record['env_id']}")
    for column in ("model", "test seeds", "success", "95 % interval", "median miss (m)"):
        table.add_column(column, justify="left" if column == "model" else "right")
    if pairs:
        table.add_column("against pretrained: gained / lost (McNemar p)", justify="right")
    first = test_seeds(record["env_id"]).start
    for name, figures in evaluations:
        cells = [f"{name}.zip", f"{first}..{first + figures['episodes'] - 1}", f"{figures['success_rate']:.1%}",
                 f"[{figures['success_ci_low']:.1%}, {figures['success_ci_high']:.1%}]", f"{figures['miss_median_m']:.2f}"]
        if pairs:
            paired = pairs.get(name)  # none for the pretrained model itself
            cells.append(f"+{paired['policy_only']} / -{paired['reference_only']} ({paired['mcnemar_p']:.2g})"
                         if paired else "")
        row(table, *cells)
    return Group(run, table)


def main(args) -> int:
    """``towcable train``: a hyperparameter error is one line on stderr and exit status 2; the run ends with a
    short summary (:func:`run_summary`)."""
    if args.hyperparams is not None and not Path(args.hyperparams).is_file():
        print(f"towcable train: error: hyperparameter file not found: {args.hyperparams}", file=sys.stderr)
        return 2
    try:
        record = train(args.algo, seed=args.seed, n_timesteps=args.n_timesteps, hyperparams_path=args.hyperparams,
                       log_dir=args.log_dir, progress_bar=not args.no_progress_bar, eval_freq=args.eval_freq,
                       n_eval_episodes=args.n_eval_episodes, final_eval_episodes=args.final_eval_episodes,
                       max_minutes=args.max_minutes, residual=getattr(args, "residual", False))
    except ConfigError as error:
        print(f"towcable train: error: {error}", file=sys.stderr)
        return 2
    from rich.console import Console

    Console().print(run_summary(record, run_directory(args.log_dir, args.algo, args.seed)))
    return 0
