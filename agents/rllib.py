"""RLlib (Ray) for where a user outgrows one machine: the env in Ray's workers, and its metrics.

Gymnasium 1.x has no plugin entry points, so ``CableRendezvous-v0`` is registered only in
a process that imported ``towcable_env``; Ray's env runners are other processes, and
``config.environment("CableRendezvous-v0")`` fails there (``NameNotFound``). Two forms
work:

* ``config.environment("towcable_env:CableRendezvous-v0")``: Gymnasium imports the
  module first, in every worker; with ``env_runners(num_envs_per_env_runner=N,
  gym_env_vectorize_mode="vector_entry_point")`` each runner steps the native vector env;
* :func:`register` in the driver, then ``config.environment("CableRendezvous-v0")``:
  the id goes to Ray's own registry (``ray.tune.register_env``), which every worker reads.

:class:`TowcableMetrics` reports each finished episode's ``is_success``, ``cost_J`` and
``miss_distance`` (its last ``info``) as RLlib episode metrics (``env_runners/towcable/...``).
Ray is an optional extra (``pip install -e ".[rllib]"``: it pins its own Gymnasium).
"""
from __future__ import annotations

from ray.rllib.callbacks.callbacks import RLlibCallback

from towcable_env import ENV_ID  # importing it registers the ids in the driver too

__all__ = ["ENV_ID", "make_env", "register", "TowcableMetrics", "METRICS"]

#: The ``info`` keys reported per episode, under ``towcable/``.
METRICS = ("is_success", "cost_J", "miss_distance")


def make_env(env_config: dict | None = None):
    """``CableRendezvous-v0`` with ``env_config`` as its keyword arguments (imports the package in the worker)."""
    import gymnasium as gym

    import towcable_env  # noqa: F401  (registers the ids in this process)

    return gym.make(ENV_ID, **dict(env_config or {}))


def register() -> None:
    """Make the plain id work in Ray's workers (call it in the driver before building the algorithm)."""
    from ray.tune.registry import register_env

    register_env(ENV_ID, make_env)


class TowcableMetrics(RLlibCallback):
    """Logs ``towcable/is_success``, ``towcable/cost_J``, ``towcable/miss_distance`` (mean over episodes)."""

    def on_episode_end(self, *, episode, metrics_logger=None, **kwargs) -> None:
        if metrics_logger is None:
            return
        info = episode.get_infos(-1)
        for key in METRICS:
            if key in info:
                metrics_logger.log_value(f"towcable/{key}", float(info[key]), reduce="mean")
