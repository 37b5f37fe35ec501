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
layout): one of :data:`agents.env_ids.ENV_IDS`, the ids ``towcable_env`` registers
(``CableRendezvous-v0``, ``CableDelivery-v0``, e.g. ``agents/hyperparams/sac_delivery.yml``),
exactly one env block beside ``towcable:``; the run trains, evaluates and records in that
environment.

:func:`load_config` checks a file before anything is built, against declared schemas
(pydantic models, strict: a YAML value is taken as it is, ``"256"`` is no integer):

* the env block against :func:`block_model`: the zoo keys ``towcable train`` supports
  (:class:`ZooBlock`) and the SB3 class's keyword arguments, their types those of the
  installed class's signature (``inspect.signature`` at run time, so an argument SB3 adds
  is accepted and one it drops is reported), with the zoo's readings (a schedule may be
  ``'lin_<start>'``, ``*_kwargs`` a ``'dict(...)'`` string); ``normalize`` against
  VecNormalize's signature, ``env_wrapper`` against :class:`Residual`, ``env_kwargs`` by
  the environment's own check (:meth:`towcable_env.scenario.EnvConfig.from_kwargs`);
* the ``towcable:`` section against :class:`ProjectSection` (``demonstrations`` by
  :class:`agents.demonstrations.DemonstrationConfig`).

Every problem is reported in one ``ValueError`` (:class:`ConfigError`) naming the file, the
key and what is allowed. Reading SB3's signatures imports it (and torch): the first check in
a process takes a few seconds.
"""
from __future__ import annotations

import ast
import collections.abc
import dataclasses
import difflib
import functools
import inspect
import math
import re
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, ValidationInfo,
                      create_model, field_validator)

from agents.env_ids import ENV_IDS, env_spec_kwargs
from agents.loading import (ALGORITHMS, OFF_POLICY_ALGORITHMS, RECURRENT_ALGORITHMS,  # noqa: F401
                            algorithm_class)
from towcable_env import DELIVERY_ENV_ID, ENV_ID
from towcable_env.scenario import EnvConfig

__all__ = ["ENV_ID", "PROJECT_SECTION", "HYPERPARAMS_DIR", "RESIDUAL_WRAPPER", "RESIDUAL_WRAPPER_KWARGS", "HISTORY_WRAPPERS", "ZOO_KEYS",
           "PROJECT_KEYS", "ConfigError", "Residual", "ZooBlock", "ProjectSection", "TrainConfig", "block_model",
           "algorithm_parameters", "policy_aliases", "literal", "validate", "env_id_of", "read_yaml", "default_path",
           "load_config", "check_policy_kwargs", "algorithm_kwargs", "linear_schedule"]

PROJECT_SECTION = "towcable"
HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
RESIDUAL_WRAPPER = "agents.residual.ResidualActionWrapper"
#: The observation history as rl-baselines3-zoo's ``env_wrapper`` list names it (towcable_env.wrappers): these
#: three, in this order, ``FrameStackObservation`` with its ``stack_size`` (and ``padding_type: reset``, its default).
HISTORY_WRAPPERS = ("towcable_env.wrappers.LastActionObservation", "gymnasium.wrappers.FrameStackObservation",
                    "gymnasium.wrappers.FlattenObservation")
#: Zoo keys that ``towcable train`` does not implement.
ZOO_ONLY_KEYS = ("frame_stack", "monitor_kwargs", "vec_env_wrapper", "callback", "noise_type", "noise_std",
                 "replay_buffer_class")
#: Algorithm arguments that the zoo's command line (and towcable train's) sets.
RESERVED_KEYS = ("env", "seed", "verbose", "device", "tensorboard_log", "_init_setup_model", "action_noise")
#: Keys the zoo turns into schedules: a number, or "lin_<start>" (linear from start to 0).
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")
#: Keys whose string values the zoo evaluates as Python (we parse them as literals).
EVALUATED_KEYS = ("policy_kwargs", "replay_buffer_kwargs")
REMOVED_KEYS = {"terminal_miss_weight": "removed: the environment's reward grades misses itself"}
#: The schemas' common setting: unknown keys are errors, values are taken as the YAML gives them (no
#: conversion of strings to numbers); classes in SB3's annotations (torch.device, ...) are checked by isinstance.
STRICT = ConfigDict(extra="forbid", strict=True, arbitrary_types_allowed=True)


class ConfigError(ValueError):
    """An invalid hyperparameter file or training setting (a ``ValueError``)."""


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


# -- the schemas ---------------------------------------------------------------------------------------------------
def _read_literal(value):
    """A ``'dict(...)'`` / literal string read as the zoo evaluates it (:func:`literal`); other values as they are."""
    if not isinstance(value, str):
        return value
    try:
        return literal(value)
    except (ValueError, SyntaxError) as error:
        raise ValueError(f"cannot read {value!r} ({error}); allowed: a 'dict(...)' string or a mapping") from None


def _list_as_tuple(value):
    """A YAML list as the tuple SB3 gets (:func:`algorithm_kwargs`), e.g. ``train_freq: [1, episode]``."""
    return tuple(value) if isinstance(value, list) else value


def _check_schedule(text: str) -> str:
    match = re.fullmatch(r"lin_(.+)", text)
    try:
        ok = match is not None and math.isfinite(float(match.group(1)))
    except ValueError:
        ok = False
    if not ok:
        raise ValueError(f"{text!r} is not a schedule; allowed: a number or 'lin_<start>' (the zoo's linear "
                         "schedule), e.g. 'lin_3e-4'")
    return text


#: The zoo's linear schedule in a YAML: 'lin_<start>'.
ZooSchedule = Annotated[str, AfterValidator(_check_schedule)]


def _yaml_annotation(name: str, annotation):
    """The type a YAML value of SB3 argument ``name`` must have: SB3's annotation, read as the zoo reads the file
    (a schedule, i.e. a callable, may be 'lin_<start>'; an evaluated key a 'dict(...)' string; lists as tuples)."""
    if name in SCHEDULE_KEYS:
        union = typing.get_origin(annotation) in (typing.Union, types.UnionType)
        members = typing.get_args(annotation) if union else (annotation,)
        return typing.Union[tuple(ZooSchedule if typing.get_origin(member) is collections.abc.Callable else member
                                  for member in members)]
    if name in EVALUATED_KEYS:
        return Annotated[annotation, BeforeValidator(_read_literal)]
    return Annotated[annotation, BeforeValidator(_list_as_tuple)]


def _signature_fields(parameters, owner: str, annotate=lambda name, annotation: annotation) -> dict:
    """pydantic fields from signature parameters: each ``(type, Field(default, description="<owner>'s <parameter>"))``."""
    return {name: (annotate(name, Any if parameter.annotation is parameter.empty else parameter.annotation),
                   Field(... if parameter.default is parameter.empty else parameter.default,
                         description=f"{owner}'s {parameter}"))
            for name, parameter in parameters.items()}


def _keyword_parameters(function, skip=()) -> dict[str, inspect.Parameter]:
    """A function's named parameters less ``self``, ``skip`` and private ones (``_init_setup_model``)."""
    return {name: parameter for name, parameter in inspect.signature(function).parameters.items()
            if name != "self" and name not in skip and not name.startswith("_")
            and parameter.kind not in (parameter.VAR_POSITIONAL, parameter.VAR_KEYWORD)}


def _problems(error: ValidationError, values: dict, model: type[BaseModel], prefix: str, unknown) -> list[str]:
    """``model``'s ValidationError on ``values`` as one problem per key, in the file's order: ``unknown(key)`` for a
    key it lacks, a validator's own message, or the value against the field's description."""
    by_key: dict = {}
    for item in error.errors():
        by_key.setdefault(item["loc"][0] if item["loc"] else "", []).append(item)
    order = list(values)
    problems = []
    for key in sorted(by_key, key=lambda k: order.index(k) if k in order else len(order)):
        kinds = [item["type"] for item in by_key[key]]
        value = values.get(key)
        if "extra_forbidden" in kinds:
            text = unknown(key)
        elif "value_error" in kinds:  # one of our validators: its message says what is allowed
            text = f"{key}: {by_key[key][kinds.index('value_error')]['ctx']['error']}"
        elif kinds == ["literal_error"]:
            text = f"{key}: got {value!r}; allowed: one of {list(typing.get_args(model.model_fields[key].annotation))}"
        else:
            text = f"{key}: got {value!r} ({_type_name(value)}); allowed: {model.model_fields[key].description}"
        problems.append(prefix + text)
    return problems


def _checked_arguments(model: type[BaseModel], values: dict, owner: str):
    """``model`` from a nested mapping (``owner``'s arguments), or a ``ValueError`` naming each bad argument."""
    try:
        return model.model_validate(values)
    except ValidationError as error:
        problems = _problems(error, values, model, "", lambda key: f"unknown {owner} argument {key!r}; allowed: "
                                                                   f"{sorted(model.model_fields)}")
        raise ValueError("; ".join(problems)) from None


def _default_margin() -> float:
    from agents.residual import DEFAULT_MARGIN  # the wrapper's default (agents.residual imports the solver: lazily)

    return float(DEFAULT_MARGIN)


class Residual(BaseModel):
    """The residual on the LQR tracker: :class:`agents.residual.ResidualActionWrapper`'s arguments (its
    ``__init__`` less ``env`` and ``base_policy``) in a file's ``env_wrapper``."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    scale: float = Field(0.2, gt=0, allow_inf_nan=False, description="the residual's scale, a finite number > 0")
    safety_margin: float = Field(default_factory=_default_margin, ge=0, allow_inf_nan=False,
                                 description="the LQR optimum's margin above the pull-out floor, m, a finite number "
                                             ">= 0")
    terminal_tip_weight: float = Field(0.0, ge=0, allow_inf_nan=False,
                                       description="the LQR terminal weight on the tip, a finite number >= 0")


#: ResidualActionWrapper's YAML arguments, each a number.
RESIDUAL_WRAPPER_KWARGS = tuple(Residual.model_fields)


@functools.lru_cache(maxsize=None)
def vecnormalize_model() -> type[BaseModel]:
    """VecNormalize's keyword arguments (less ``venv``) as a schema, from its signature."""
    from stable_baselines3.common.vec_env import VecNormalize

    fields = _signature_fields(_keyword_parameters(VecNormalize.__init__, skip=("venv",)), "VecNormalize")
    return create_model("VecNormalizeArguments", __config__=STRICT, **fields)


class ZooBlock(BaseModel):
    """The zoo keys of an env block that ``towcable train`` supports (:func:`block_model` adds the algorithm's
    arguments). Validated with ``context={"env_id": <the file's env id>}``; the validators turn ``normalize``
    into VecNormalize's arguments (None: none), ``env_wrapper`` into a :class:`Residual` (None: a plain policy),
    ``env_kwargs`` and ``policy_kwargs`` into mappings."""

    model_config = STRICT

    n_envs: int = Field(1, ge=1, description="the number of parallel environments, an integer >= 1 (default 1)")
    n_timesteps: float = Field(ge=1, allow_inf_nan=False,
                               description="the training budget in env steps, a number >= 1 (required; the zoo takes "
                                           "int())")
    policy: str = Field("MlpPolicy", description="the name of one of the algorithm's policies")
    normalize: bool | dict[str, Any] | str | None = Field(
        False, validate_default=True,
        description="true/false, or VecNormalize's arguments as a mapping or a 'dict(...)' string")
    env_wrapper: str | dict[str, Any] | list[Any] | None = Field(
        None, validate_default=True, description=f"{RESIDUAL_WRAPPER} (its name, or {{name: {{{', '.join(RESIDUAL_WRAPPER_KWARGS)}}}}}, "
                          f"or a list of one of these), or the observation history, the list {HISTORY_WRAPPERS[0]}, "
                          f"{{{HISTORY_WRAPPERS[1]}: {{stack_size: N}}}}, {HISTORY_WRAPPERS[2]}")
    env_kwargs: dict[str, Any] | None = Field(
        None, validate_default=True,
        description="a mapping of the environment's keyword arguments (those of the file's env id)")
    policy_kwargs: dict[str, Any] | str | None = Field(
        None, description="the policy's arguments as a mapping or a 'dict(...)' string")

    @field_validator("normalize")
    @classmethod
    def _vecnormalize_arguments(cls, value) -> dict | None:
        if value is None or isinstance(value, bool):
            return {} if value else None
        arguments = _read_literal(value)
        if not isinstance(arguments, dict):
            raise ValueError(f"got {value!r} ({_type_name(value)}); allowed: {ZOO_KEYS['normalize']}")
        _checked_arguments(vecnormalize_model(), arguments, "VecNormalize")
        return dict(arguments)

    @field_validator("env_wrapper")
    @classmethod
    def _wrappers(cls, value) -> dict:
        """``{"residual": Residual or None, "history": frames or None}``."""
        if value is None:
            return {"residual": None, "history": None}
        entries = value if isinstance(value, list) else [value]
        allowed = ZOO_KEYS["env_wrapper"]
        names = [next(iter(e)) if isinstance(e, dict) and len(e) == 1 else e for e in entries]
        if HISTORY_WRAPPERS[0] in names or HISTORY_WRAPPERS[1] in names:
            return {"residual": None, "history": _history_length(entries, names, allowed)}
        if len(entries) != 1:
            raise ValueError(f"towcable train supports one wrapper, got {len(entries)}; allowed: {allowed}")
        entry = entries[0]
        name, arguments = next(iter(entry.items())) if isinstance(entry, dict) and len(entry) == 1 else (entry, {})
        if name != RESIDUAL_WRAPPER:
            raise ValueError(f"unsupported wrapper {name!r}; allowed: {allowed}")
        arguments = {} if arguments is None else arguments
        if not isinstance(arguments, dict):
            raise ValueError(f"{name}'s arguments must be a mapping, got {arguments!r}")
        return {"residual": _checked_arguments(Residual, arguments, name), "history": None}

    @field_validator("env_kwargs")
    @classmethod
    def _environment_arguments(cls, value, info: ValidationInfo) -> dict:
        if not info.context or "env_id" not in info.context:
            raise RuntimeError("an env block is validated with context={'env_id': <the file's env id>}")
        env_id, value = info.context["env_id"], dict(value or {})
        if env_id == DELIVERY_ENV_ID and "max_touchdown_speed" in value and value["max_touchdown_speed"] is None:
            raise ValueError(f"max_touchdown_speed: {DELIVERY_ENV_ID} needs a limit (m/s, > 0); for no limit use the "
                             f"top-level key {ENV_ID}")
        if value:  # the environment's own check, over the defaults its id sets
            try:
                EnvConfig.from_kwargs(**{**_env_defaults(env_id), **value})
            except (TypeError, ValueError) as error:
                raise ValueError(str(error)) from None
        return value

    @field_validator("policy_kwargs")
    @classmethod
    def _policy_arguments(cls, value) -> dict | None:
        value = _read_literal(value)
        if value is not None and not isinstance(value, dict):
            raise ValueError(f"got {value!r}; allowed: {ZOO_KEYS['policy_kwargs']}")
        return value


def _history_length(entries, names, allowed) -> int:
    """The frames of an ``env_wrapper`` list that is the observation history (:data:`HISTORY_WRAPPERS`)."""
    if tuple(names) != HISTORY_WRAPPERS:
        raise ValueError(f"the observation history is the list {list(HISTORY_WRAPPERS)} in this order (and no other "
                         f"wrapper: a residual's action would not be the one recorded), got {names}; allowed: "
                         f"{allowed}")
    arguments = entries[1][HISTORY_WRAPPERS[1]] if isinstance(entries[1], dict) else None
    if not isinstance(arguments, dict) or set(arguments) - {"stack_size", "padding_type"} \
            or arguments.get("padding_type", "reset") != "reset":
        raise ValueError(f"{HISTORY_WRAPPERS[1]} takes stack_size (and padding_type: reset), got {arguments!r}")
    length = arguments.get("stack_size")
    if isinstance(length, bool) or not isinstance(length, int) or length < 1:
        raise ValueError(f"{HISTORY_WRAPPERS[1]}'s stack_size must be an integer >= 1, got {length!r}")
    return length


#: The zoo keys ``towcable train`` supports, with their meaning (as the zoo reads them).
ZOO_KEYS = {name: field.description for name, field in ZooBlock.model_fields.items()}


def _env_defaults(env_id: str) -> dict:
    """The keyword arguments an env id sets over CableRendezvous-v0's defaults (checked with the file's): its
    registered ones, and the delivery's class defaults."""
    defaults = env_spec_kwargs(env_id)
    if env_id == DELIVERY_ENV_ID:
        from towcable_env.delivery_env import DELIVERY_SPEED_LIMIT, DELIVERY_TIME_LIMIT

        defaults = {"max_touchdown_speed": DELIVERY_SPEED_LIMIT, "time_limit": DELIVERY_TIME_LIMIT, **defaults}
    return defaults


@functools.lru_cache(maxsize=None)
def algorithm_parameters(algo: str) -> dict[str, inspect.Parameter]:
    """The keyword arguments of ``algo``'s SB3 class that a file may set: its ``__init__``'s (the installed
    class's signature) less the zoo's keys, those the command line sets and private ones."""
    return _keyword_parameters(algorithm_class(algo).__init__,
                               skip=("policy", *RESERVED_KEYS, *ZOO_KEYS, *ZOO_ONLY_KEYS))


@functools.lru_cache(maxsize=None)
def block_model(algo: str) -> type[ZooBlock]:
    """The env block's schema for ``algo``: :class:`ZooBlock`, ``policy`` one of the algorithm's, and its
    keyword arguments (:func:`algorithm_parameters`) with SB3's types as the zoo reads a YAML."""
    cls = algorithm_class(algo)
    fields = _signature_fields(algorithm_parameters(algo), cls.__name__, annotate=_yaml_annotation)
    policy = (Literal[tuple(cls.policy_aliases)], Field("MlpPolicy", description=ZOO_KEYS["policy"]))
    return create_model(f"{cls.__name__}Block", __base__=ZooBlock, policy=policy, **fields)


def policy_aliases(algo: str) -> tuple[str, ...]:
    """The names of the algorithm's policies ("MlpPolicy", ...), from the installed SB3 class."""
    return tuple(algorithm_class(algo).policy_aliases)


class ProjectSection(BaseModel):
    """The ``towcable:`` section: towcable train's own settings (the zoo ignores it)."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    eval_freq: int = Field(20_000, description="env steps between evaluations, an integer (<= 0: no evaluation)")
    n_eval_episodes: int = Field(50, ge=1, description="episodes per evaluation, an integer >= 1")
    checkpoint_freq: int = Field(100_000, description="env steps between checkpoints, an integer (<= 0: none)")
    actor_warmup_steps: int = Field(
        0, ge=0, description="env steps of RL at the start with the policy (actor) frozen, so that the critic or "
                             "value function learns first, an integer >= 0")
    demonstrations: dict[str, Any] | None = Field(
        None, description="null, or a mapping of agents.demonstrations.DemonstrationConfig's fields: pretrain the "
                          "policy by behaviour cloning and DAgger from an expert before RL")
    demonstration_fraction: float = Field(
        0.0, ge=0.0, le=1.0, description="RLPD's symmetric sampling (agents.rlpd): this fraction of every SAC batch "
                                         "drawn from the transitions flown in the demonstrations, a number from 0 "
                                         "to 1 (0: none; needs sac and demonstrations)")
    imitation_bootstrap: bool = Field(
        False, description="IBRL (agents.ibrl): the pretrained policy kept frozen beside SAC's actor, the action "
                           "and the critic's bootstrap taken from whichever of the two the critic values more, "
                           "true or false (needs sac and demonstrations)")
    critic_layer_norm: bool = Field(
        False, description="RLPD's LayerNorm critics (agents.rlpd): a LayerNorm after every hidden layer of SAC's "
                           "critics, true or false (needs sac)")
    calql_weight: float = Field(
        0.0, ge=0.0, description="Cal-QL (agents.calql): the weight of its calibrated conservative penalty on SAC's "
                                 "critics, a number >= 0 (0: none; needs sac and demonstration_fraction, not with "
                                 "imitation_bootstrap)")
    calql_actions: int = Field(
        4, ge=1, description="Cal-QL (agents.calql): uniform actions and as many policy samples per state in its "
                             "penalty, an integer >= 1")
    actor_bc_weight: float = Field(
        0.0, ge=0.0, description="TD3+BC's behaviour cloning on SAC's actor (agents.actor_bc): the weight, 1 / alpha "
                                 "of TD3+BC (0.4: its alpha 2.5), of the squared distance from the expert's actions "
                                 "on the pretraining's labelled states, a number >= 0 (0: none; needs sac and "
                                 "demonstration_fraction, not with imitation_bootstrap or calql_weight)")


#: The ``towcable:`` keys: meaning and default.
PROJECT_KEYS = {name: (field.description, field.default) for name, field in ProjectSection.model_fields.items()}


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
    history_length: int | None = None  # frames of the observation history the policy sees (None: the observation)
    demonstration_fraction: float = 0.0  # RLPD's share of each SAC batch from the demonstrations (agents.rlpd)
    imitation_bootstrap: bool = False  # IBRL: the frozen pretrained policy proposes beside SAC's actor (agents.ibrl)
    critic_layer_norm: bool = False  # RLPD's LayerNorm after every hidden layer of SAC's critics (agents.rlpd)
    calql_weight: float = 0.0  # Cal-QL's penalty on SAC's critics (agents.calql); 0: none
    calql_actions: int = 4  # Cal-QL's sampled actions per state, uniform and the policy's each
    actor_bc_weight: float = 0.0  # TD3+BC's behaviour-cloning term on SAC's actor (agents.actor_bc); 0: none

    def replace(self, **changes) -> "TrainConfig":
        return dataclasses.replace(self, **changes)


# -- validation ----------------------------------------------------------------------------------------------------
def _unknown_key_message(algo, key, env_id: str = ENV_ID) -> str:
    name = algorithm_class(algo).__name__
    if key in PROJECT_KEYS:
        return (f"{key}: a towcable key, not the zoo's: put it under the top-level '{PROJECT_SECTION}:' section "
                f"(the zoo passes every key of the {env_id} block on to {name})")
    if key in REMOVED_KEYS:
        return f"{key}: {REMOVED_KEYS[key]}"
    if key in ZOO_ONLY_KEYS:
        return f"{key}: a zoo key that towcable train does not support; supported zoo keys: {list(ZOO_KEYS)}"
    if key in RESERVED_KEYS:
        return f"{key}: set from the command line (the zoo's and towcable train's), not in the file"
    settable = sorted(algorithm_parameters(algo))
    close = difflib.get_close_matches(str(key), sorted(set(ZOO_KEYS) | set(settable)), n=3)
    hint = f" (did you mean {', '.join(close)}?)" if close else ""
    return f"{key}: unknown key{hint}; allowed: the zoo keys {list(ZOO_KEYS)} and {name}'s arguments {settable}"


def _check_project(section, problems) -> tuple[ProjectSection, Any]:
    """The ``towcable:`` section and its demonstrations (a DemonstrationConfig or None); defaults where invalid."""
    section = {} if section is None else section
    if not isinstance(section, dict):
        problems.append(f"{PROJECT_SECTION}: must be a mapping of {list(PROJECT_KEYS)}, got {section!r}")
        return ProjectSection(), None
    try:
        project = ProjectSection.model_validate(section)
    except ValidationError as error:
        problems += _problems(error, section, ProjectSection, f"{PROJECT_SECTION}.",
                              lambda key: f"{key}: unknown key; allowed: {list(PROJECT_KEYS)}")
        project = ProjectSection()
        if not isinstance(section.get("demonstrations"), (dict, type(None))):
            return project, None  # reported above
    return project, _check_demonstrations(section.get("demonstrations"), problems)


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

    The env id is the file's one top-level key besides ``towcable:`` (:func:`env_id_of`); its
    block is checked against :func:`block_model`, the section against :class:`ProjectSection`.
    """
    if algo not in ALGORITHMS:
        raise ConfigError(f"algo must be one of {sorted(ALGORITHMS)}, got {algo!r}")
    env_id = env_id_of(data, where)
    problems: list[str] = _unknown_top_level(data)
    block = dict(data[env_id])
    schema = block_model(algo)
    try:
        checked = schema.model_validate(block, context={"env_id": env_id})
    except ValidationError as error:
        checked = None
        problems += _problems(error, block, schema, "", lambda key: _unknown_key_message(algo, key, env_id))
    project, demonstrations = _check_project(data.get(PROJECT_SECTION), problems)
    if project.demonstration_fraction and (algo not in OFF_POLICY_ALGORITHMS or demonstrations is None):
        problems.append(f"{PROJECT_SECTION}.demonstration_fraction: needs algo sac or tqc (an off-policy learner's "
                        f"replay) and demonstrations (its prior data), got algo {algo} and demonstrations "
                        f"{'set' if demonstrations is not None else 'null'}")
    if project.imitation_bootstrap and (algo != "sac" or demonstrations is None):
        problems.append(f"{PROJECT_SECTION}.imitation_bootstrap: needs algo sac (IBRL's critic chooses between SAC's "
                        f"actor and the pretrained policy) and demonstrations (what pretrains it), got algo {algo} "
                        f"and demonstrations {'set' if demonstrations is not None else 'null'}")
    if project.critic_layer_norm and algo != "sac":
        problems.append(f"{PROJECT_SECTION}.critic_layer_norm: needs algo sac (agents.rlpd builds SAC's critics; "
                        f"TQC's quantile critics are not covered), got algo {algo}")
    if project.calql_weight and (algo != "sac" or not project.demonstration_fraction or project.imitation_bootstrap):
        problems.append(f"{PROJECT_SECTION}.calql_weight: needs algo sac and demonstration_fraction > 0 (the "
                        f"demonstrations' returns-to-go are its reference values), without imitation_bootstrap (each "
                        f"changes SAC's update), got algo {algo}, demonstration_fraction "
                        f"{project.demonstration_fraction} and imitation_bootstrap {project.imitation_bootstrap}")
    if project.actor_bc_weight and (algo != "sac" or not project.demonstration_fraction
                                    or project.imitation_bootstrap or project.calql_weight):
        problems.append(f"{PROJECT_SECTION}.actor_bc_weight: needs algo sac and demonstration_fraction > 0 (the "
                        f"buffer that holds the expert's labels), without imitation_bootstrap or calql_weight (each "
                        f"changes SAC's update), got algo {algo}, demonstration_fraction "
                        f"{project.demonstration_fraction}, imitation_bootstrap {project.imitation_bootstrap} and "
                        f"calql_weight {project.calql_weight}")
    if algo in RECURRENT_ALGORITHMS and (demonstrations is not None or project.actor_warmup_steps):
        problems.append(f"{PROJECT_SECTION}: demonstrations and actor_warmup_steps need a feed-forward policy (ppo, "
                        f"sac or tqc; an LSTM is not fitted on single observations), got algo {algo}")
    if demonstrations is not None and checked is not None and checked.normalize is not None:
        problems.append(f"{PROJECT_SECTION}.demonstrations: needs normalize: false (the policy is fitted on raw "
                        "observations, which VecNormalize's running statistics would then shift)")
    if problems:
        raise ConfigError(f"{where}: invalid hyperparameters for {algo}:\n  - " + "\n  - ".join(problems))
    algo_kwargs = {k: v for k, v in block.items() if k not in ZOO_KEYS}
    return TrainConfig(algo=algo, path=Path(where), n_timesteps=int(checked.n_timesteps), n_envs=checked.n_envs,
                       policy=checked.policy, normalize=checked.normalize, residual=checked.env_wrapper["residual"],
                       history_length=checked.env_wrapper["history"],
                       env_kwargs=checked.env_kwargs, policy_kwargs=checked.policy_kwargs, algo_kwargs=algo_kwargs,
                       eval_freq=project.eval_freq, n_eval_episodes=project.n_eval_episodes,
                       checkpoint_freq=project.checkpoint_freq, actor_warmup_steps=project.actor_warmup_steps,
                       demonstration_fraction=project.demonstration_fraction,
                       imitation_bootstrap=project.imitation_bootstrap,
                       critic_layer_norm=project.critic_layer_norm,
                       calql_weight=project.calql_weight, calql_actions=project.calql_actions,
                       actor_bc_weight=project.actor_bc_weight,
                       demonstrations=demonstrations, zoo_block=block,
                       project=dict(data.get(PROJECT_SECTION) or {}), env_id=env_id)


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
    allowed = set()
    for cls in policy_class.__mro__:  # a subclass's **kwargs pass on to its base's arguments
        parameters = inspect.signature(cls.__init__).parameters
        allowed |= set(parameters)
        if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()) or cls is object:
            break
    allowed -= {"self", "observation_space", "action_space", "lr_schedule", "args", "kwargs"}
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
