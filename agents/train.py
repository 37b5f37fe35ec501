"""Train PPO or SAC on CableRendezvous-v0 from an rl-baselines3-zoo style hyperparameter file.

    towcable train --algo ppo [--seed 0] [--n-timesteps N] [--hyperparams agents/hyperparams/ppo.yml] [--log-dir runs/]

The YAML's top-level key is the env id; below it the zoo's keys: ``n_envs``,
``n_timesteps``, ``policy``, ``normalize`` (bool or a ``dict(...)`` string of
``VecNormalize`` arguments), ``env_wrapper`` (``agents.residual.ResidualActionWrapper``
with its ``scale``, the residual on the LQR tracker), ``env_kwargs``,
``policy_kwargs`` (a string) and the algorithm's own arguments. Extra keys of ours:
``eval_freq`` (env steps between evaluations), ``n_eval_episodes``,
``checkpoint_freq``, ``terminal_miss_weight`` (reward per metre of miss at every
episode end, see :class:`agents.vec_env.SB3CableVecEnv`).

Collection runs on :class:`agents.vec_env.SB3CableVecEnv` (the native vector env,
same-step autoreset). A run directory ``<log-dir>/<algo>_seed<S>/`` gets:
``model.zip`` (SB3's format) and ``best_model.zip`` (best on the eval set), each
with ``<name>.json`` (algo, seed, budget, hyperparameters, wall time, eval figures)
and, with ``normalize``, ``<name>.vecnormalize.npz`` (the statistics as arrays, no
pickle); ``evaluations.npz`` and ``learning_curve.png``; ``checkpoints/``; TensorBoard
logs in ``tb/``.
"""
from __future__ import annotations

import ast
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

ENV_ID = "CableRendezvous-v0"
HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
RESIDUAL_WRAPPER = "agents.residual.ResidualActionWrapper"
#: The seeds of the evaluation during training (kept apart from compare's test seeds, 1000..1099).
EVAL_SEED = 5000
TEST_SEED = 1000
OUR_KEYS = ("eval_freq", "n_eval_episodes", "checkpoint_freq", "terminal_miss_weight")
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_wrapper", "env_kwargs", "policy_kwargs")


def algorithm_class(algo: str):
    from stable_baselines3 import PPO, SAC

    classes = {"ppo": PPO, "sac": SAC}
    if algo not in classes:
        raise ValueError(f"algo must be one of {sorted(classes)}, got {algo!r}")
    return classes[algo]


def _literal(text):
    """A ``dict(...)`` / literal string of the zoo's YAML as a Python value (no eval of arbitrary code)."""
    if not isinstance(text, str):
        return text
    tree = ast.parse(text, mode="eval").body

    def convert(node):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args:
            return {kw.arg: convert(kw.value) for kw in node.keywords}
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in ("ReLU", "Tanh"):
            import torch.nn as nn

            return getattr(nn, node.func.attr)
        if isinstance(node, ast.Attribute) and node.attr in ("ReLU", "Tanh"):
            import torch.nn as nn

            return getattr(nn, node.attr)
        if isinstance(node, ast.List):
            return [convert(e) for e in node.elts]
        if isinstance(node, ast.Tuple):
            return tuple(convert(e) for e in node.elts)
        if isinstance(node, ast.Dict):
            return {convert(k): convert(v) for k, v in zip(node.keys, node.values)}
        return ast.literal_eval(node)

    return convert(tree)


def load_hyperparams(path, env_id: str = ENV_ID) -> dict:
    """The block of ``env_id`` in a zoo-style YAML file (a copy)."""
    import yaml

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"hyperparameter file not found: {path}")
    with open(path) as handle:
        data = yaml.safe_load(handle)
    if not isinstance(data, dict) or env_id not in data:
        raise ValueError(f"{path} has no top-level key {env_id!r} (zoo layout: env id, then its hyperparameters)")
    return dict(data[env_id])


def residual_settings(env_wrapper) -> tuple[bool, float, tuple[float, float]]:
    """(residual?, scale, (safety margin, terminal tip weight)) from the zoo ``env_wrapper`` entry (a name, {name: kwargs} or a list)."""
    from agents.residual import DEFAULT_MARGIN

    if env_wrapper is None:
        return False, 0.0, DEFAULT_MARGIN
    entries = env_wrapper if isinstance(env_wrapper, list) else [env_wrapper]
    residual, scale, margin = False, 0.2, (DEFAULT_MARGIN, 0.0)
    for entry in entries:
        name, kwargs = (entry, {}) if isinstance(entry, str) else next(iter(entry.items()))
        if name != RESIDUAL_WRAPPER:
            raise ValueError(f"unsupported env_wrapper {name!r}; supported: {RESIDUAL_WRAPPER}")
        kwargs = kwargs or {}
        unknown = set(kwargs) - {"scale", "safety_margin", "terminal_tip_weight"}
        if unknown:
            raise ValueError(f"unknown {RESIDUAL_WRAPPER} arguments {sorted(unknown)}; "
                             "allowed: scale, safety_margin, terminal_tip_weight")
        residual = True
        scale = float(kwargs.get("scale", 0.2))
        # The base tracker: (optimum's safety margin in m, terminal tip weight).
        margin = (float(kwargs.get("safety_margin", DEFAULT_MARGIN)), float(kwargs.get("terminal_tip_weight", 0.0)))
    return residual, scale, margin


def build_env(hyperparams: dict, n_envs: int, seed: int, residual: bool, scale: float, margin: tuple):
    from agents.residual import lqr_policy
    from agents.vec_env import make_sb3_vec_env

    return make_sb3_vec_env(n_envs, hyperparams.get("env_kwargs") or {}, seed=seed,
                            base_policy=lqr_policy(*margin) if residual else None, residual_scale=scale,
                            terminal_miss_weight=float(hyperparams.get("terminal_miss_weight", 0.0)))


# -- VecNormalize statistics as data ----------------------------------------------------------------------------
def save_vecnormalize(vec_normalize, path) -> None:
    """``obs_rms``, ``ret_rms`` and the settings of a ``VecNormalize`` as arrays in ``.npz`` (no pickle)."""
    np.savez(
        path,
        obs_mean=vec_normalize.obs_rms.mean, obs_var=vec_normalize.obs_rms.var,
        obs_count=np.array(vec_normalize.obs_rms.count),
        ret_mean=np.array(vec_normalize.ret_rms.mean), ret_var=np.array(vec_normalize.ret_rms.var),
        ret_count=np.array(vec_normalize.ret_rms.count),
        clip_obs=np.array(vec_normalize.clip_obs), clip_reward=np.array(vec_normalize.clip_reward),
        gamma=np.array(vec_normalize.gamma), epsilon=np.array(vec_normalize.epsilon),
        norm_obs=np.array(vec_normalize.norm_obs), norm_reward=np.array(vec_normalize.norm_reward),
    )


def load_vecnormalize(path, venv):
    """A fresh ``VecNormalize`` over ``venv`` with the statistics in ``path``, ``training=False``, raw rewards."""
    from stable_baselines3.common.vec_env import VecNormalize

    with np.load(path, allow_pickle=False) as data:
        normalize = VecNormalize(venv, training=False, norm_obs=bool(data["norm_obs"]), norm_reward=False,
                                 clip_obs=float(data["clip_obs"]), clip_reward=float(data["clip_reward"]),
                                 gamma=float(data["gamma"]), epsilon=float(data["epsilon"]))
        normalize.obs_rms.mean, normalize.obs_rms.var = data["obs_mean"].copy(), data["obs_var"].copy()
        normalize.obs_rms.count = float(data["obs_count"])
        normalize.ret_rms.mean, normalize.ret_rms.var = float(data["ret_mean"]), float(data["ret_var"])
        normalize.ret_rms.count = float(data["ret_count"])
    return normalize


def obs_normalizer_from_file(path):
    """A function raw observations -> normalized ones, from a saved ``.vecnormalize.npz``."""
    with np.load(path, allow_pickle=False) as data:
        if not bool(data["norm_obs"]):
            return None
        mean, var = data["obs_mean"].copy(), data["obs_var"].copy()
        clip, eps = float(data["clip_obs"]), float(data["epsilon"])
    return lambda obs: np.clip((obs - mean) / np.sqrt(var + eps), -clip, clip).astype(np.float32)


# -- callbacks ---------------------------------------------------------------------------------------------------
def _eval_callback_class():
    from stable_baselines3.common.callbacks import EvalCallback

    class SeededEvalCallback(EvalCallback):
        """``EvalCallback`` that re-seeds its env before every evaluation: the same episodes each time."""

        def __init__(self, *args, eval_seed: int = EVAL_SEED, **kwargs):
            super().__init__(*args, **kwargs)
            self.eval_seed = eval_seed

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                self.eval_env.seed(self.eval_seed)
            return super()._on_step()

    return SeededEvalCallback


# -- evaluation on raw observations -----------------------------------------------------------------------------
def evaluate_agent(policy, episodes: int = 100, seed: int = TEST_SEED, env_kwargs: dict | None = None) -> dict:
    """Success rate, miss and touchdown time of ``policy`` on ``episodes`` random-gust episodes (seeds seed+i)."""
    from agents.compare import run_episodes

    result = run_episodes(policy, seeds=list(range(seed, seed + episodes)), options=None, env_kwargs=env_kwargs)
    return {k: v for k, v in result.summary().items() if k != "policy"}


def sidecar_paths(model_path) -> tuple[Path, Path]:
    """(config JSON, VecNormalize statistics) beside a model file ``X.zip``: ``X.json``, ``X.vecnormalize.npz``."""
    model_path = Path(model_path)
    stem = model_path.with_suffix("") if model_path.suffix == ".zip" else model_path
    return stem.with_name(stem.name + ".json"), stem.with_name(stem.name + ".vecnormalize.npz")


def load_agent(path, label: str | None = None):
    """A saved agent as a :class:`~agents.residual.ResidualAgentPolicy` acting on raw observations.

    Reads the model (SB3 ``.zip``) and, if present, its ``.json`` config (algorithm,
    residual scale) and ``.vecnormalize.npz``. ``FileNotFoundError`` if ``path`` does
    not exist, ``ValueError`` (naming it) if it is not an SB3 PPO/SAC model.
    """
    import zipfile

    from agents.residual import ResidualAgentPolicy, lqr_policy

    path = Path(path)
    if not path.exists() and path.with_suffix(".zip").exists():
        path = path.with_suffix(".zip")
    if not path.is_file():
        raise FileNotFoundError(f"model file not found: {path}")
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path} is not a stable-baselines3 model (.zip archive)")
    config_path, norm_path = sidecar_paths(path)
    config = json.loads(config_path.read_text()) if config_path.exists() else {}
    algos = [config["algo"]] if "algo" in config else ["ppo", "sac"]
    model, errors = None, []
    for algo in algos:
        try:
            model = algorithm_class(algo).load(path, device="cpu")
            break
        except Exception as error:  # SB3 raises many kinds for a foreign archive
            errors.append(f"{algo}: {type(error).__name__}: {error}")
    if model is None:
        raise ValueError(f"{path} is not a loadable stable-baselines3 PPO/SAC model ({'; '.join(errors)})")
    residual = bool(config.get("residual", False))
    normalizer = obs_normalizer_from_file(norm_path) if norm_path.exists() else None
    margin = float(config.get("lqr_safety_margin") or 1.0)
    tip_weight = float(config.get("lqr_terminal_tip_weight") or 0.0)
    return ResidualAgentPolicy(model, base_policy=lqr_policy(margin, tip_weight) if residual else None,
                               scale=float(config.get("residual_scale", 0.2)), obs_normalizer=normalizer,
                               label=label or config.get("label") or path.stem)


def plot_learning_curves(run_dirs, output) -> Path:
    """Eval success rate and mean return against timesteps, from each run's ``evaluations.npz``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (ax_success, ax_return) = plt.subplots(1, 2, figsize=(11, 4))
    for run_dir in run_dirs:
        run_dir = Path(run_dir)
        file = run_dir / "evaluations.npz"
        if not file.exists():
            continue
        with np.load(file) as data:
            steps = data["timesteps"]
            ax_return.plot(steps, data["results"].mean(axis=1), label=run_dir.name)
            if "successes" in data and data["successes"].size:
                ax_success.plot(steps, 100 * data["successes"].mean(axis=1), label=run_dir.name)
    ax_success.set_title("eval success rate (%)")
    ax_return.set_title("eval mean return")
    for axis in (ax_success, ax_return):
        axis.set_xlabel("timesteps")
        axis.grid(alpha=0.3)
        axis.legend(fontsize=8)
    figure.tight_layout()
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(output, dpi=100)
    plt.close(figure)
    return output


# -- training ----------------------------------------------------------------------------------------------------
def train(algo: str, seed: int = 0, n_timesteps: int | None = None, hyperparams_path=None, log_dir="runs",
          progress_bar: bool = True, eval_freq: int | None = None, n_eval_episodes: int | None = None,
          final_eval_episodes: int = 100, tensorboard: bool = True, verbose: int = 1,
          max_minutes: float | None = None, overrides: dict | None = None) -> dict:
    """Train ``algo`` ('ppo' or 'sac'); returns the run record (also written as ``model.json``).

    ``overrides``: hyperparameters replacing the file's (e.g. a smaller ``n_steps`` in tests).
    """
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    torch.set_num_threads(1)
    algo = algo.lower()
    cls = algorithm_class(algo)
    hyperparams_path = Path(hyperparams_path) if hyperparams_path else HYPERPARAMS_DIR / f"{algo}.yml"
    raw = {**load_hyperparams(hyperparams_path), **(overrides or {})}
    hyperparams = dict(raw)
    n_timesteps = int(n_timesteps if n_timesteps is not None else hyperparams.pop("n_timesteps", 100_000))
    hyperparams.pop("n_timesteps", None)
    n_envs = int(hyperparams.pop("n_envs", 8))
    policy = hyperparams.pop("policy", "MlpPolicy")
    normalize = _literal(hyperparams.pop("normalize", False))
    residual, scale, margin = residual_settings(hyperparams.pop("env_wrapper", None))
    env_kwargs = _literal(hyperparams.pop("env_kwargs", None)) or {}
    hyperparams["env_kwargs"] = env_kwargs
    policy_kwargs = _literal(hyperparams.pop("policy_kwargs", None))
    eval_freq = int(eval_freq if eval_freq is not None else hyperparams.pop("eval_freq", 20_000))
    n_eval_episodes = int(n_eval_episodes if n_eval_episodes is not None else hyperparams.pop("n_eval_episodes", 50))
    checkpoint_freq = int(hyperparams.pop("checkpoint_freq", 100_000))
    algo_kwargs = {k: _literal(v) if isinstance(v, str) and k not in ("policy",) and v[:1] in "d[(" else v
                   for k, v in hyperparams.items() if k != "env_kwargs" and k not in OUR_KEYS}

    run_dir = Path(log_dir) / f"{algo}_seed{seed}"
    run_dir.mkdir(parents=True, exist_ok=True)
    set_random_seed(seed)
    env = build_env(hyperparams, n_envs, seed, residual, scale, margin)
    eval_env = build_env(hyperparams, min(n_eval_episodes, 50), EVAL_SEED, residual, scale, margin)
    if normalize:
        norm_kwargs = normalize if isinstance(normalize, dict) else {}
        gamma = algo_kwargs.get("gamma", 0.99)
        env = VecNormalize(env, gamma=gamma, **norm_kwargs)
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False, gamma=gamma,
                                **{k: v for k, v in norm_kwargs.items() if k != "norm_reward"})

    model = cls(policy, env, seed=seed, verbose=verbose, device="cpu", policy_kwargs=policy_kwargs,
                tensorboard_log=str(run_dir / "tb") if tensorboard else None, **algo_kwargs)
    record: dict[str, Any] = {
        "algo": algo, "seed": seed, "n_timesteps": n_timesteps, "n_envs": n_envs, "policy": policy,
        "residual": residual, "residual_scale": scale if residual else None,
        "lqr_safety_margin": margin[0] if residual else None,
        "lqr_terminal_tip_weight": margin[1] if residual else None, "normalize": normalize,
        "hyperparams_file": str(hyperparams_path), "hyperparams": raw, "env_id": ENV_ID,
        "eval_seed": EVAL_SEED, "n_eval_episodes": n_eval_episodes,
    }

    def write_sidecars(model_path: Path, extra: dict):
        config_path, norm_path = sidecar_paths(model_path)
        if normalize:
            save_vecnormalize(env, norm_path)
        config_path.write_text(json.dumps({**record, **extra}, indent=2, default=str))

    from stable_baselines3.common.callbacks import BaseCallback

    class BestSidecars(BaseCallback):
        """Writes best_model.zip's sidecars (config, normalization statistics of that moment) when it is saved."""

        def _on_step(self) -> bool:
            write_sidecars(run_dir / "best_model.zip", {"best_mean_reward": float(self.parent.best_mean_reward),
                                                        "timesteps_at_save": int(self.num_timesteps)})
            return True

    eval_callback = _eval_callback_class()(
        eval_env, callback_on_new_best=BestSidecars(), n_eval_episodes=n_eval_episodes,
        eval_freq=max(eval_freq // n_envs, 1), log_path=str(run_dir), best_model_save_path=str(run_dir),
        deterministic=True, verbose=verbose)
    checkpoint = CheckpointCallback(save_freq=max(checkpoint_freq // n_envs, 1),
                                    save_path=str(run_dir / "checkpoints"), name_prefix=algo)
    callbacks = [eval_callback, checkpoint]
    if max_minutes is not None:
        class WallClockLimit(BaseCallback):
            """Stops training after ``max_minutes`` of wall time (the model is then saved as usual)."""

            def _on_step(self) -> bool:
                return time.perf_counter() - started < 60.0 * max_minutes

        callbacks.append(WallClockLimit())
        record["max_minutes"] = max_minutes
    started = time.perf_counter()
    model.learn(total_timesteps=n_timesteps, callback=CallbackList(callbacks),
                progress_bar=progress_bar, tb_log_name=algo)
    wall = time.perf_counter() - started
    model_path = run_dir / "model.zip"
    model.save(model_path)
    record.update({"wall_time_s": wall, "timesteps_done": int(model.num_timesteps),
                   "steps_per_s": model.num_timesteps / wall})
    write_sidecars(model_path, {})
    for name in ("model.zip", "best_model.zip"):
        path = run_dir / name
        if path.exists() and final_eval_episodes > 0:
            figures = evaluate_agent(load_agent(path), episodes=final_eval_episodes, env_kwargs=env_kwargs)
            config_path, _ = sidecar_paths(path)
            saved = json.loads(config_path.read_text()) if config_path.exists() else dict(record)
            saved.update({"wall_time_s": wall, "timesteps_done": int(model.num_timesteps),
                          "final_eval": {"seeds": f"{TEST_SEED}..{TEST_SEED + final_eval_episodes - 1}",
                                         **figures}})
            config_path.write_text(json.dumps(saved, indent=2, default=str))
            record[f"final_eval_{path.stem}"] = figures
    plot_learning_curves([run_dir], run_dir / "learning_curve.png")
    env.close()
    eval_env.close()
    return record


def main(args) -> int:
    record = train(args.algo, seed=args.seed, n_timesteps=args.n_timesteps, hyperparams_path=args.hyperparams,
                   log_dir=args.log_dir, progress_bar=not args.no_progress_bar, eval_freq=args.eval_freq,
                   n_eval_episodes=args.n_eval_episodes, final_eval_episodes=args.final_eval_episodes,
                   max_minutes=args.max_minutes)
    print(json.dumps({k: v for k, v in record.items() if k != "hyperparams"}, indent=2, default=str))
    return 0
