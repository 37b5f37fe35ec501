"""Hyperparameter files in rl-baselines3-zoo's layout: read, validate, convert for ``towcable train``.

A file (``agents/hyperparams/<algo>.yml``; residual variants ``<algo>_residual.yml``)::

    CableRendezvous-v0:          # the zoo's block: the zoo reads only this one
      n_envs: 8
      n_timesteps: !!float 3e5
      policy: 'MlpPolicy'
      normalize: "dict(norm_obs=True, norm_reward=False)"
      env_wrapper: ...           # residual variants only: agents.residual.ResidualActionWrapper
      env_kwargs: {}             # CableRendezvous-v0's keyword arguments
      policy_kwargs: "dict(net_arch=[256, 256])"
      learning_rate: !!float 3e-4   # ... and the algorithm's own arguments (its SB3 __init__)
    towcable:                    # ours; the zoo ignores every top-level key but the env id
      eval_freq: 20000           # env steps between evaluations (<= 0: none, no best_model.zip)
      n_eval_episodes: 50
      checkpoint_freq: 100000    # env steps between checkpoints (<= 0: none)

So ``python -m rl_zoo3.train --algo sac --env CableRendezvous-v0 --gym-packages towcable_env
-conf agents/hyperparams/sac.yml`` reads it unchanged. The top-level key is the env id (the zoo's
layout): one of :data:`agents.env_ids.ENV_IDS` (``CableRendezvous-v0``, ``CableDelivery-v0``,
e.g. ``agents/hyperparams/sac_delivery.yml``), exactly one env block beside ``towcable:``; the
run trains, evaluates and records in that environment. :func:`load_config` checks it before
anything is built: every key of the env block must be a zoo key that ``towcable train``
supports or an argument of the SB3 class's ``__init__`` (names and types read from the
installed SB3's source, without importing torch, so an error comes within a second); a
value must have the zoo's meaning (``n_envs`` an integer, ``normalize`` VecNormalize's
arguments, ...) or the type of the argument's annotation. Every problem is reported in
one ``ValueError`` (:class:`ConfigError`) naming the file, the key and what is allowed.
"""
from __future__ import annotations

import ast
import dataclasses
import difflib
import math
import re
from pathlib import Path
from typing import Any

from agents.env_ids import DEFAULT_ENV_ID, ENV_IDS
from agents.sb3_signatures import class_dict_keys, init_parameters, matches

#: The default env id (the rendezvous); a file's top-level key may name any of :data:`ENV_IDS`.
ENV_ID = DEFAULT_ENV_ID
PROJECT_SECTION = "towcable"
HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
RESIDUAL_WRAPPER = "agents.residual.ResidualActionWrapper"
#: ResidualActionWrapper's YAML arguments (its __init__ less env and base_policy), each a number.
RESIDUAL_WRAPPER_KWARGS = ("scale", "safety_margin", "terminal_tip_weight")

#: The zoo keys ``towcable train`` supports, with their meaning (as the zoo reads them).
ZOO_KEYS = {
    "n_envs": "the number of parallel environments, an integer >= 1 (default 1)",
    "n_timesteps": "the training budget in env steps, a number >= 1 (required; the zoo takes int())",
    "policy": "the name of one of the algorithm's policies",
    "normalize": "true/false, or VecNormalize's arguments as a mapping or a 'dict(...)' string",
    "env_wrapper": f"{RESIDUAL_WRAPPER} (its name, or {{name: {{{', '.join(RESIDUAL_WRAPPER_KWARGS)}}}}}, "
                   "or a list of one of these)",
    "env_kwargs": "a mapping of the environment's keyword arguments (those of the file's env id)",
    "policy_kwargs": "the policy's arguments as a mapping or a 'dict(...)' string",
}
#: Zoo keys that ``towcable train`` does not implement.
ZOO_ONLY_KEYS = ("frame_stack", "monitor_kwargs", "vec_env_wrapper", "callback", "noise_type", "noise_std",
                 "replay_buffer_class")
#: Algorithm arguments that the zoo's command line (and towcable train's) sets.
RESERVED_KEYS = ("env", "seed", "verbose", "device", "tensorboard_log", "_init_setup_model", "action_noise")
#: Keys the zoo turns into schedules: a number, or "lin_<start>" (linear from start to 0).
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")
#: Keys whose string values the zoo evaluates as Python (we parse them as literals).
EVALUATED_KEYS = ("policy_kwargs", "replay_buffer_kwargs")
PROJECT_KEYS = {
    "eval_freq": ("env steps between evaluations, an integer (<= 0: no evaluation)", 20_000),
    "n_eval_episodes": ("episodes per evaluation, an integer >= 1", 50),
    "checkpoint_freq": ("env steps between checkpoints, an integer (<= 0: none)", 100_000),
    "actor_warmup_steps": ("env steps of RL at the start with the policy (actor) frozen, so that the critic or "
                           "value function learns first, an integer >= 0", 0),
    "demonstrations": ("null, or a mapping of agents.demonstrations.DemonstrationConfig's fields: pretrain the "
                       "policy by behaviour cloning and DAgger from an expert before RL", None),
}
REMOVED_KEYS = {"terminal_miss_weight": "removed: the environment's reward grades misses itself"}
ALGORITHM_SOURCES = {"ppo": ("stable_baselines3.ppo.ppo", "PPO"), "sac": ("stable_baselines3.sac.sac", "SAC")}
VECNORMALIZE_SOURCE = ("stable_baselines3.common.vec_env.vec_normalize", "VecNormalize")


class ConfigError(ValueError):
    """An invalid hyperparameter file or training setting (a ``ValueError``)."""


@dataclasses.dataclass(frozen=True)
class Residual:
    """The residual on the LQR tracker (:class:`agents.residual.ResidualActionWrapper`'s arguments)."""

    scale: float
    safety_margin: float
    terminal_tip_weight: float


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """A validated hyperparameter file: what ``towcable train`` builds."""

    algo: str
    path: Path
    n_timesteps: int
    n_envs: int
    policy: str
    normalize: dict | None  # VecNormalize's arguments; None: no normalization
    residual: Residual | None  # None: a plain policy
    env_kwargs: dict
    policy_kwargs: dict | None
    algo_kwargs: dict  # the algorithm's own arguments, as in the file
    eval_freq: int
    n_eval_episodes: int
    checkpoint_freq: int
    actor_warmup_steps: int
    demonstrations: Any  # agents.demonstrations.DemonstrationConfig, or None: no pretraining
    zoo_block: dict  # the env block as read (with overrides), for the run record
    project: dict  # the towcable section as read
    env_id: str = ENV_ID  # the file's top-level key: the environment trained and evaluated on

    def replace(self, **changes) -> "TrainConfig":
        return dataclasses.replace(self, **changes)


def policy_aliases(algo: str) -> tuple[str, ...]:
    """The names of the algorithm's policies ("MlpPolicy", ...), from SB3's source."""
    return class_dict_keys(*ALGORITHM_SOURCES[algo], "policy_aliases")


def _type_name(value) -> str:
    return "null" if value is None else type(value).__name__


# -- literals ------------------------------------------------------------------------------------------------------
def literal(text):
    """A zoo ``dict(...)`` / literal string as a Python value, without evaluating code (``nn.ReLU``-style names ok)."""
    if not isinstance(text, str):
        return text
    tree = ast.parse(text, mode="eval").body

    def convert(node):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args:
            return {kw.arg: convert(kw.value) for kw in node.keywords}
        if isinstance(node, ast.Attribute) and ast.unparse(node.value) in ("nn", "th.nn", "torch.nn"):
            import torch.nn as nn

            if not hasattr(nn, node.attr):
                raise ValueError(f"torch.nn has no {node.attr!r}")
            return getattr(nn, node.attr)
        if isinstance(node, ast.List):
            return [convert(e) for e in node.elts]
        if isinstance(node, ast.Tuple):
            return tuple(convert(e) for e in node.elts)
        if isinstance(node, ast.Dict):
            return {convert(k): convert(v) for k, v in zip(node.keys, node.values)}
        return ast.literal_eval(node)

    return convert(tree)


# -- validation ----------------------------------------------------------------------------------------------------
def _positive_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 1


def _check_normalize(value, problems) -> dict | None:
    if isinstance(value, bool) or value is None:
        return {} if value else None
    try:
        kwargs = literal(value) if isinstance(value, str) else value
    except (ValueError, SyntaxError) as error:
        problems.append(f"normalize: cannot read {value!r} ({error}); allowed: {ZOO_KEYS['normalize']}")
        return None
    if not isinstance(kwargs, dict):
        problems.append(f"normalize: got {value!r} ({_type_name(value)}); allowed: {ZOO_KEYS['normalize']}")
        return None
    parameters = {k: p for k, p in init_parameters(*VECNORMALIZE_SOURCE).items() if k != "venv"}
    for key, item in kwargs.items():
        if key not in parameters:
            problems.append(f"normalize: unknown VecNormalize argument {key!r}; allowed: {sorted(parameters)}")
        elif not matches(item, parameters[key].annotation):
            problems.append(f"normalize: {key}={item!r} ({_type_name(item)}) does not fit "
                            f"VecNormalize's {parameters[key].describe()}")
    return dict(kwargs)


def _check_env_wrapper(value, problems) -> Residual | None:
    if value is None:
        return None
    entries = value if isinstance(value, list) else [value]
    allowed = ZOO_KEYS["env_wrapper"]
    if len(entries) != 1:
        problems.append(f"env_wrapper: towcable train supports one wrapper, got {len(entries)}; allowed: {allowed}")
        return None
    entry = entries[0]
    if isinstance(entry, dict) and len(entry) == 1:
        name, kwargs = next(iter(entry.items()))
    else:
        name, kwargs = entry, {}
    if name != RESIDUAL_WRAPPER:
        problems.append(f"env_wrapper: unsupported wrapper {name!r}; allowed: {allowed}")
        return None
    kwargs = kwargs if kwargs is not None else {}
    if not isinstance(kwargs, dict):
        problems.append(f"env_wrapper: {name}'s arguments must be a mapping, got {kwargs!r}")
        return None
    values = {}
    for key, item in kwargs.items():
        if key not in RESIDUAL_WRAPPER_KWARGS:
            problems.append(f"env_wrapper: unknown {name} argument {key!r}; allowed: {list(RESIDUAL_WRAPPER_KWARGS)}")
            continue
        positive = key == "scale"
        if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item) or (
                item <= 0 if positive else item < 0):
            problems.append(f"env_wrapper: {name} {key}={item!r} must be a finite number "
                            f"{'> 0' if positive else '>= 0'}")
            continue
        values[key] = float(item)
    if "safety_margin" not in values:
        from agents.residual import DEFAULT_MARGIN  # the wrapper's default

        values["safety_margin"] = float(DEFAULT_MARGIN)
    return Residual(values.get("scale", 0.2), values["safety_margin"], values.get("terminal_tip_weight", 0.0))


def _check_env_kwargs(value, problems, env_id: str = ENV_ID) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        problems.append(f"env_kwargs: got {value!r} ({_type_name(value)}); allowed: {ZOO_KEYS['env_kwargs']}")
        return {}
    if value:
        try:  # the environment's own check of its keyword arguments, where it offers one
            from towcable_env.scenario import EnvConfig

            check = getattr(EnvConfig, "from_kwargs", None)
        except ImportError:
            check = None
        if check is not None:
            try:
                check(**{**_env_defaults(env_id), **value})
            except (TypeError, ValueError) as error:
                problems.append(f"env_kwargs: {error}")
    return dict(value)


def _env_defaults(env_id: str) -> dict:
    """The keyword arguments an env id sets over CableRendezvous-v0's defaults (checked with the file's): its
    registered ones, and the delivery's class defaults."""
    from agents.env_ids import env_spec_kwargs

    defaults = env_spec_kwargs(env_id)
    if env_id == "CableDelivery-v0":
        from towcable_env.delivery_env import DELIVERY_SPEED_LIMIT, DELIVERY_TIME_LIMIT

        defaults = {"max_touchdown_speed": DELIVERY_SPEED_LIMIT, "time_limit": DELIVERY_TIME_LIMIT, **defaults}
    return defaults


def _check_delivery_kwargs(env_id: str, env_kwargs: dict, problems) -> None:
    if env_id == "CableDelivery-v0" and "max_touchdown_speed" in env_kwargs and \
            env_kwargs["max_touchdown_speed"] is None:
        problems.append("env_kwargs: max_touchdown_speed: CableDelivery-v0 needs a limit (m/s, > 0); for no limit "
                        "use the top-level key CableRendezvous-v0")


def _check_algorithm_key(algo, key, value, parameters, problems):
    parameter = parameters[key]
    if key in SCHEDULE_KEYS and isinstance(value, str):
        match = re.fullmatch(r"lin_(.+)", value)
        try:
            ok = match is not None and math.isfinite(float(match.group(1)))
        except ValueError:
            ok = False
        if not ok:
            problems.append(f"{key}: {value!r} is not a schedule; allowed: a number or 'lin_<start>' (the zoo's "
                            "linear schedule), e.g. 'lin_3e-4'")
        return
    if key in SCHEDULE_KEYS and isinstance(value, (int, float)) and not isinstance(value, bool):
        return
    if key in EVALUATED_KEYS and isinstance(value, str):
        try:
            value = literal(value)
        except (ValueError, SyntaxError) as error:
            problems.append(f"{key}: cannot read {value!r} ({error}); allowed: a 'dict(...)' string or a mapping")
            return
    if not matches(value, parameter.annotation):
        problems.append(f"{key}: got {value!r} ({_type_name(value)}); allowed: {ALGORITHM_SOURCES[algo][1]}'s "
                        f"{parameter.describe()}")


def _unknown_key_message(algo, key, parameters, env_id: str = ENV_ID) -> str:
    if key in PROJECT_KEYS:
        return (f"{key}: a towcable key, not the zoo's: put it under the top-level '{PROJECT_SECTION}:' section "
                f"(the zoo passes every key of the {env_id} block on to {ALGORITHM_SOURCES[algo][1]})")
    if key in REMOVED_KEYS:
        return f"{key}: {REMOVED_KEYS[key]}"
    if key in ZOO_ONLY_KEYS:
        return f"{key}: a zoo key that towcable train does not support; supported zoo keys: {list(ZOO_KEYS)}"
    if key in RESERVED_KEYS:
        return f"{key}: set from the command line (the zoo's and towcable train's), not in the file"
    settable = sorted(set(parameters) - set(RESERVED_KEYS) - set(ZOO_KEYS))
    close = difflib.get_close_matches(str(key), sorted(set(ZOO_KEYS) | set(settable)), n=3)
    hint = f" (did you mean {', '.join(close)}?)" if close else ""
    return (f"{key}: unknown key{hint}; allowed: the zoo keys {list(ZOO_KEYS)} and "
            f"{ALGORITHM_SOURCES[algo][1]}'s arguments {settable}")


def _check_project(section, problems) -> dict:
    if section is None:
        section = {}
    if not isinstance(section, dict):
        problems.append(f"{PROJECT_SECTION}: must be a mapping of {list(PROJECT_KEYS)}, got {section!r}")
        return {key: default for key, (_, default) in PROJECT_KEYS.items()}
    values = {}
    for key, item in section.items():
        if key not in PROJECT_KEYS:
            problems.append(f"{PROJECT_SECTION}.{key}: unknown key; allowed: {list(PROJECT_KEYS)}")
            continue
        meaning = PROJECT_KEYS[key][0]
        if key == "demonstrations":
            values[key] = _check_demonstrations(item, problems)
            continue
        if isinstance(item, bool) or not isinstance(item, int) or (
                key in ("n_eval_episodes", "actor_warmup_steps") and item < (key == "n_eval_episodes")):
            problems.append(f"{PROJECT_SECTION}.{key}: got {item!r} ({_type_name(item)}); allowed: {meaning}")
            continue
        values[key] = item
    return {key: values.get(key, default) for key, (_, default) in PROJECT_KEYS.items()}


def _check_demonstrations(value, problems):
    """A :class:`~agents.demonstrations.DemonstrationConfig` from the section's mapping, or None."""
    from agents.demonstrations import DemonstrationConfig

    if value is None:
        return None
    fields = [f.name for f in dataclasses.fields(DemonstrationConfig)]
    if not isinstance(value, dict):
        problems.append(f"{PROJECT_SECTION}.demonstrations: got {value!r}; allowed: null or a mapping of {fields}")
        return None
    unknown = sorted(set(value) - set(fields))
    if unknown:
        problems.append(f"{PROJECT_SECTION}.demonstrations: unknown key(s) {unknown}; allowed: {fields}")
        return None
    try:
        return DemonstrationConfig(**value)
    except (TypeError, ValueError) as error:
        problems.append(f"{PROJECT_SECTION}.{error}")
        return None


def _allowed_top_level() -> str:
    return (f"exactly one env id of {', '.join(ENV_IDS)} (the zoo's block: the env id, then its hyperparameters) "
            f"and {PROJECT_SECTION} (towcable train's own settings)")


def _unknown_top_level(data) -> list[str]:
    """A problem per top-level key that is neither a towcable env id nor ``towcable:``."""
    return [f"{key}: unknown top-level key (not a towcable environment); allowed: {_allowed_top_level()}"
            for key in data if key != PROJECT_SECTION and key not in ENV_IDS]


def env_id_of(data, where="hyperparameters") -> str:
    """The env id of a parsed file: its one top-level key among :data:`ENV_IDS` (the zoo's layout).

    ``ConfigError`` naming the keys and the allowed ids where there is none or several, or where
    the env block is not a mapping; other unknown top-level keys are :func:`validate`'s to report.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: must be a mapping with the top-level keys: {_allowed_top_level()}; got "
                          f"{_type_name(data)}")
    keys = [key for key in data if key in ENV_IDS]
    if len(keys) != 1:
        found = f"{len(keys)} ({', '.join(keys)})" if keys else "none"
        unknown = [str(key) for key in data if key != PROJECT_SECTION and key not in ENV_IDS]
        also = f"; unknown top-level key(s): {', '.join(unknown)}" if unknown else ""
        raise ConfigError(f"{where}: needs exactly one env block, found {found}{also}; allowed: "
                          f"{_allowed_top_level()}")
    env_id = keys[0]
    if not isinstance(data[env_id], dict):
        raise ConfigError(f"{where}: the top-level key {env_id!r} must hold its hyperparameters as a mapping, got "
                          f"{_type_name(data[env_id])} (the zoo's layout)")
    return env_id


def validate(data, algo: str, where="hyperparameters") -> TrainConfig:
    """A :class:`TrainConfig` from a parsed file (``{env id: block, 'towcable': section}``), or ``ValueError``.

    The env id is the file's one top-level key besides ``towcable:`` (:func:`env_id_of`).
    """
    if algo not in ALGORITHM_SOURCES:
        raise ConfigError(f"algo must be one of {sorted(ALGORITHM_SOURCES)}, got {algo!r}")
    env_id = env_id_of(data, where)
    problems: list[str] = _unknown_top_level(data)
    block = dict(data[env_id])
    parameters = {k: p for k, p in init_parameters(*ALGORITHM_SOURCES[algo]).items() if k not in ("policy", "env")}
    for key in block:
        if key in ZOO_KEYS:
            continue
        if key not in parameters or key in RESERVED_KEYS:
            problems.append(_unknown_key_message(algo, key, parameters, env_id))
        else:
            _check_algorithm_key(algo, key, block[key], parameters, problems)
    n_envs = block.get("n_envs", 1)
    if not _positive_int(n_envs):
        problems.append(f"n_envs: got {n_envs!r} ({_type_name(n_envs)}); allowed: {ZOO_KEYS['n_envs']}")
    n_timesteps = block.get("n_timesteps")
    if isinstance(n_timesteps, bool) or not isinstance(n_timesteps, (int, float)) or not (
            math.isfinite(n_timesteps) and n_timesteps >= 1):
        problems.append(f"n_timesteps: got {n_timesteps!r} ({_type_name(n_timesteps)}); "
                        f"allowed: {ZOO_KEYS['n_timesteps']}")
        n_timesteps = 1
    policy = block.get("policy", "MlpPolicy")
    if policy not in policy_aliases(algo):
        problems.append(f"policy: got {policy!r}; allowed: one of {list(policy_aliases(algo))}")
    policy_kwargs = block.get("policy_kwargs")
    try:
        policy_kwargs = literal(policy_kwargs)
    except (ValueError, SyntaxError) as error:
        problems.append(f"policy_kwargs: cannot read {policy_kwargs!r} ({error}); allowed: {ZOO_KEYS['policy_kwargs']}")
        policy_kwargs = None
    if policy_kwargs is not None and not isinstance(policy_kwargs, dict):
        problems.append(f"policy_kwargs: got {policy_kwargs!r}; allowed: {ZOO_KEYS['policy_kwargs']}")
        policy_kwargs = None
    normalize = _check_normalize(block.get("normalize", False), problems)
    residual = _check_env_wrapper(block.get("env_wrapper"), problems)
    env_kwargs = _check_env_kwargs(block.get("env_kwargs"), problems, env_id)
    _check_delivery_kwargs(env_id, env_kwargs, problems)
    project = _check_project(data.get(PROJECT_SECTION), problems)
    if project["demonstrations"] is not None and normalize is not None:
        problems.append(f"{PROJECT_SECTION}.demonstrations: needs normalize: false (the policy is fitted on raw "
                        "observations, which VecNormalize's running statistics would then shift)")
    if problems:
        raise ConfigError(f"{where}: invalid hyperparameters for {algo}:\n  - " + "\n  - ".join(problems))
    algo_kwargs = {k: v for k, v in block.items() if k not in ZOO_KEYS}
    return TrainConfig(algo=algo, path=Path(where), n_timesteps=int(n_timesteps), n_envs=int(n_envs), policy=policy,
                       normalize=normalize, residual=residual, env_kwargs=env_kwargs, policy_kwargs=policy_kwargs,
                       algo_kwargs=algo_kwargs, eval_freq=project["eval_freq"],
                       n_eval_episodes=project["n_eval_episodes"], checkpoint_freq=project["checkpoint_freq"],
                       actor_warmup_steps=project["actor_warmup_steps"], demonstrations=project["demonstrations"],
                       zoo_block=block, project=dict(data.get(PROJECT_SECTION) or {}), env_id=env_id)


def read_yaml(path) -> dict:
    """A hyperparameter file as parsed YAML; ``FileNotFoundError`` / ``ValueError`` naming it."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"hyperparameter file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise ConfigError(f"{path} is not valid YAML ({error})") from error
    return data


def default_path(algo: str, residual: bool = False) -> Path:
    """``agents/hyperparams/<algo>.yml`` (plain) or ``<algo>_residual.yml``."""
    return HYPERPARAMS_DIR / f"{algo}{'_residual' if residual else ''}.yml"


def load_config(path, algo: str, overrides: dict | None = None, project_overrides: dict | None = None) -> TrainConfig:
    """The validated :class:`TrainConfig` of a file; ``overrides`` replace keys of its env block first,
    ``project_overrides`` keys of its ``towcable:`` section."""
    data = read_yaml(path)
    if overrides:
        env_id = env_id_of(data, str(path))
        data = {**data, env_id: {**data[env_id], **overrides}}
    if project_overrides and isinstance(data, dict):
        data = {**data, PROJECT_SECTION: {**(data.get(PROJECT_SECTION) or {}), **project_overrides}}
    return validate(data, algo, where=str(path))


# -- conversion, after the SB3 import ------------------------------------------------------------------------------
def check_policy_kwargs(algorithm_class, config: TrainConfig) -> None:
    """``policy_kwargs`` names checked against the policy class's ``__init__`` (``ValueError`` naming the file)."""
    import inspect

    if not config.policy_kwargs:
        return
    policy_class = algorithm_class.policy_aliases[config.policy]
    allowed = set(inspect.signature(policy_class.__init__).parameters) - {
        "self", "observation_space", "action_space", "lr_schedule", "args", "kwargs"}
    unknown = sorted(set(config.policy_kwargs) - allowed)
    if unknown:
        raise ConfigError(f"{config.path}: policy_kwargs: unknown {policy_class.__name__} argument(s) {unknown}; "
                         f"allowed: {sorted(allowed)}")


def algorithm_kwargs(config: TrainConfig) -> dict[str, Any]:
    """The algorithm's arguments as the zoo passes them: schedules from 'lin_<x>', lists as tuples, literals read."""
    kwargs: dict[str, Any] = {}
    for key, value in config.algo_kwargs.items():
        if key in SCHEDULE_KEYS and isinstance(value, str):
            kwargs[key] = linear_schedule(float(value.split("_", 1)[1]))
        elif key in EVALUATED_KEYS:
            kwargs[key] = literal(value)
        elif isinstance(value, list):
            kwargs[key] = tuple(value)
        else:
            kwargs[key] = value
    return kwargs


def linear_schedule(start: float):
    """``progress_remaining * start``, the zoo's 'lin_<start>'."""
    try:
        from stable_baselines3.common.utils import LinearSchedule
    except ImportError:  # SB3 before 2.5
        from stable_baselines3.common.utils import get_linear_fn

        return get_linear_fn(start, 0.0, 1.0)
    return LinearSchedule(start, 0.0, 1.0)
