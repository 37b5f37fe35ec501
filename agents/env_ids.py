"""The towcable environments that ``towcable train`` trains on, by their registered Gymnasium ids.

A hyperparameter file's top-level env key (rl-baselines3-zoo's layout) is one of
:data:`ENV_IDS`, the ids that ``towcable_env`` registers (``CableRendezvous-v0``,
``CableDelivery-v0``, ...); the run record and every saved model keep it (``env_id``), so
that evaluating or loading an agent uses the environment it was trained on. Each id's
native vector env (the one that training, the evaluations and the demonstrations step in
one batch) is its registered ``vector_entry_point``, made with the id's registered
keyword arguments under the caller's (as ``gym.make_vec`` does).
"""
from __future__ import annotations

import importlib

import gymnasium as gym

from towcable_env import ENV_ID as DEFAULT_ENV_ID  # importing towcable_env registers the ids

__all__ = ["DEFAULT_ENV_ID", "ENV_IDS", "check_env_id", "env_spec_kwargs", "make_vector_env", "vector_env_class"]

# DEFAULT_ENV_ID: towcable_env.ENV_ID, the rendezvous (the paper's task): the default where a file or a model
# names none.
#: The ids ``towcable train`` supports: every id registered by ``towcable_env``, in registration order.
ENV_IDS = tuple(env_id for env_id, spec in gym.registry.items()
                if isinstance(spec.entry_point, str) and spec.entry_point.startswith("towcable_env."))


def check_env_id(env_id, what: str = "env id") -> str:
    """``env_id`` if it is one of :data:`ENV_IDS`, else ``ValueError`` naming it and the allowed ids."""
    if not isinstance(env_id, str) or env_id not in ENV_IDS:
        raise ValueError(f"{what}: {env_id!r} is not a towcable environment; allowed: {', '.join(ENV_IDS)}")
    return env_id


def env_spec_kwargs(env_id: str) -> dict:
    """The keyword arguments ``env_id`` is registered with (e.g. a turbulence level)."""
    return dict(gym.spec(check_env_id(env_id)).kwargs or {})


def vector_env_class(env_id: str = DEFAULT_ENV_ID):
    """The native vector env class of ``env_id`` (its registered ``vector_entry_point``)."""
    entry_point = gym.spec(check_env_id(env_id)).vector_entry_point
    if not isinstance(entry_point, str):  # registered as the class itself
        return entry_point
    module, name = entry_point.split(":")
    return getattr(importlib.import_module(module), name)


def make_vector_env(env_id: str = DEFAULT_ENV_ID, num_envs: int = 1, **kwargs):
    """``num_envs`` episodes of ``env_id`` in its native vector env: the id's registered keyword arguments, then
    ``kwargs`` over them."""
    return vector_env_class(env_id)(num_envs=num_envs, **{**env_spec_kwargs(env_id), **kwargs})
