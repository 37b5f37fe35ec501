"""An SB3 ``VecEnv`` over the native vector environment (:class:`CableRendezvousVectorEnv`, or another
towcable id's, :func:`agents.env_ids.make_vector_env`).

Gymnasium's native vector env autoresets ``NEXT_STEP`` (the step after an episode
ends resets it and ignores its action) and returns ``info`` as a dict of arrays.
Stable-Baselines3 expects the other convention: the step that ends an episode
returns the *next* episode's first observation, the last one in
``info["terminal_observation"]``, and ``info`` as a list of dicts (``is_success``
and ``TimeLimit.truncated`` at the episode's end). :class:`SB3CableVecEnv` does
the reset on the same step: it reloads the ended rows of the batch at once from
each sub-environment's own generator, exactly what the native env would do one
step later, so the scenarios drawn are the same as the native env's.

Optionally a *base policy* (anything with a batched ``predict``, e.g. the LQR
tracker) makes the agent learn a residual: the action sent to the environment is
``clip(base(obs) + residual_scale * agent_action, -1, 1)``
(:mod:`agents.residual`). Rewards are the environment's own.

With ``history_length`` the agent observes the last that many observations, each with the
action that led to it (:func:`towcable_env.wrappers.observation_history`'s vectors, computed
for the batch by :class:`towcable_env.wrappers.HistoryBuffer`), ``terminal_observation``
included; the base policy still sees the raw observation.
"""
from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

import towcable_env  # noqa: F401  (registers the ids)
from agents.env_ids import DEFAULT_ENV_ID, make_vector_env

__all__ = ["SB3CableVecEnv", "make_sb3_vec_env"]


class SB3CableVecEnv(VecEnv):
    """SB3 ``VecEnv`` of ``num_envs`` episodes of ``env_id`` (CableRendezvous-v0 by default) stepped in one batch.

    ``env_kwargs`` go to the id's native vector env (:class:`CableRendezvousVectorEnv`,
    :class:`~towcable_env.delivery_env.CableDeliveryVectorEnv`); ``base_policy`` and
    ``residual_scale`` turn the agent's action into a residual on the base policy; ``history_length`` (None:
    none) makes its observation the history of that many frames.
    """

    def __init__(self, num_envs: int = 8, env_kwargs: dict | None = None, base_policy=None,
                 residual_scale: float = 0.2, env_id: str = DEFAULT_ENV_ID, history_length: int | None = None):
        self.env_id = env_id
        self.venv = make_vector_env(env_id, num_envs, **(env_kwargs or {}))
        observation_space = self.venv.single_observation_space
        self.history = None
        if history_length is not None:
            from towcable_env.wrappers import HistoryBuffer, history_space

            action_space = self.venv.single_action_space
            self.history = HistoryBuffer(num_envs, history_length, observation_space.shape[0], action_space.shape[0])
            observation_space = history_space(observation_space, action_space, history_length)
        super().__init__(num_envs, observation_space, self.venv.single_action_space)
        self.env_kwargs = dict(env_kwargs or {})
        self.base_policy = base_policy
        self.residual_scale = float(residual_scale)
        self._actions: np.ndarray | None = None
        self._last_obs: np.ndarray | None = None

    # -- SB3 API ---------------------------------------------------------------------------------------------------
    def reset(self):
        seeds = list(self._seeds)
        seed = None if all(s is None for s in seeds) else [None if s is None else int(s) for s in seeds]
        options = self._options[0] if self._options and self._options[0] else None
        obs, infos = self.venv.reset(seed=seed, options=options)
        self.reset_infos = self._split_infos(infos)
        self._reset_seeds()
        self._reset_options()
        self._last_obs = obs
        if self.history is not None:
            self.history.start(range(self.num_envs), obs)
            return self.history.vectors()
        return obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, -1)

    def env_actions(self, actions: np.ndarray) -> np.ndarray:
        """The actions sent to the environment for the agent's ``actions`` (residual if a base policy is set)."""
        if self.base_policy is None:
            return np.clip(actions, -1.0, 1.0)
        from agents.residual import residual_action

        return residual_action(self.base_policy, self._last_obs, actions, self.residual_scale)

    def step_wait(self):
        venv = self.venv
        applied = self.env_actions(self._actions)
        obs, rewards, terminated, truncated, info_arrays = venv.step(applied)
        infos = self._split_infos(info_arrays)
        dones = terminated | truncated
        ended = np.flatnonzero(dones)
        if self.history is not None:
            self.history.push(range(self.num_envs), obs, applied)
        if len(ended):
            terminal = self.history.vectors(ended) if self.history is not None else obs[ended]
            for i, last in zip(ended, terminal):
                infos[i]["terminal_observation"] = last.copy()
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            # Same-step autoreset (SB3): reload the ended rows now from their own generators, as the native
            # env would on the next step, and clear its NEXT_STEP flags.
            obs, reset_arrays = venv.reset_rows(ended)
            for i in ended:
                self.reset_infos[i] = {k: _item(v[i]) for k, v in reset_arrays.items() if not k.startswith("_")}
            if self.history is not None:
                self.history.start(ended, obs[ended])
        self._last_obs = obs
        observations = self.history.vectors() if self.history is not None else obs.copy()
        return observations, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        value = getattr(self, attr_name) if hasattr(self, attr_name) else getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        method = getattr(self.venv, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]

    # -- helpers ---------------------------------------------------------------------------------------------------
    def _split_infos(self, info_arrays: dict) -> list[dict]:
        keys = [k for k in info_arrays if not k.startswith("_")]
        infos = []
        for i in range(self.num_envs):
            info = {}
            for key in keys:
                mask = info_arrays.get("_" + key)
                if mask is not None and not mask[i]:
                    continue
                info[key] = _item(info_arrays[key][i])
            infos.append(info)
        return infos


def _item(value):
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, np.generic):
        return value.item()
    return value


def make_sb3_vec_env(n_envs: int, env_kwargs: dict | None = None, seed: int | None = None, base_policy=None,
                     residual_scale: float = 0.2, monitor: bool = True, env_id: str = DEFAULT_ENV_ID,
                     history_length: int | None = None):
    """An :class:`SB3CableVecEnv` of ``env_id`` seeded ``seed`` (sub-environment i: ``seed + i``), wrapped in
    ``VecMonitor``."""
    from stable_baselines3.common.vec_env import VecMonitor

    env = SB3CableVecEnv(n_envs, env_kwargs, base_policy=base_policy, residual_scale=residual_scale, env_id=env_id,
                         history_length=history_length)
    if seed is not None:
        env.seed(seed)
    return VecMonitor(env, info_keywords=("is_success",)) if monitor else env
