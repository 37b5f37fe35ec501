"""The observation history: what a policy needs to infer what it does not see (the wind, a wrong model).

One observation tells the state, not the air that pushes the cable nor the payload's true
mass; a short history of observations and the actions that led to them does (the
estimator of ``baselines.estimation`` reads exactly that). The history is Gymnasium's
standard frame stack over the observation and the last action::

    import gymnasium as gym
    from towcable_env.wrappers import observation_history

    env = observation_history(gym.make("CableRendezvousRobust-v0"), length=8)
    # = FlattenObservation(FrameStackObservation(LastActionObservation(env), 8)): 8 x (17 + 3) = 160 entries

:class:`LastActionObservation` appends the action that led to each observation (clipped to
[-1, 1] as the env applies it; zero at reset); ``FrameStackObservation`` keeps the last
``length`` of those, oldest first, the first one repeated before the episode's start
(``padding_type="reset"``); ``FlattenObservation`` makes it a vector. rl-baselines3-zoo names
them in a hyperparameter file's ``env_wrapper`` list (``towcable_env.wrappers.LastActionObservation``,
``gymnasium.wrappers.FrameStackObservation: {stack_size: 8}``, ``gymnasium.wrappers.FlattenObservation``),
RLlib's env creator returns :func:`observation_history` of the env.

:class:`HistoryBuffer` computes the same vectors for a batch of episodes (the rows of a
vector env, the episodes a loaded agent flies), equal to the wrappers' to the bit (tested):
the native training path and an agent's ``predict`` use it.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .validation import integer

__all__ = ["LastActionObservation", "history_space", "observation_history", "HistoryBuffer"]


class LastActionObservation(gym.ObservationWrapper):
    """The observation with the last action appended (clipped to the action space; zero at reset)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        observation, action = env.observation_space, env.action_space
        if not isinstance(observation, spaces.Box) or not isinstance(action, spaces.Box) \
                or len(observation.shape) != 1 or len(action.shape) != 1:
            raise ValueError(f"LastActionObservation needs 1-D Box observation and action spaces, got "
                             f"{observation} and {action}")
        self.observation_space = history_space(observation, action, 1)
        self._last_action = np.zeros(action.shape, dtype=np.float32)

    def reset(self, **kwargs):
        self._last_action = np.zeros_like(self._last_action)
        return super().reset(**kwargs)

    def step(self, action):
        space = self.env.action_space
        self._last_action = np.clip(np.asarray(action, dtype=np.float32), space.low, space.high)
        return super().step(action)

    def observation(self, observation):
        return np.concatenate([np.asarray(observation, dtype=np.float32), self._last_action])


def history_space(observation_space: spaces.Box, action_space: spaces.Box, length: int) -> spaces.Box:
    """The space of :func:`observation_history`'s vectors: ``length`` frames of the observation and the action,
    each within its own bounds (``length`` 1: :class:`LastActionObservation`'s)."""
    frame_low = np.concatenate([observation_space.low, action_space.low])
    frame_high = np.concatenate([observation_space.high, action_space.high])
    length = integer(length, "history length", minimum=1)
    return spaces.Box(np.tile(frame_low, length).astype(np.float32), np.tile(frame_high, length).astype(np.float32),
                      dtype=np.float32)


def observation_history(env: gym.Env, length: int) -> gym.Env:
    """``FlattenObservation(FrameStackObservation(LastActionObservation(env), length))``: the last ``length``
    observations, each with the action that led to it, oldest first."""
    from gymnasium.wrappers import FlattenObservation, FrameStackObservation

    length = integer(length, "history length", minimum=1)
    return FlattenObservation(FrameStackObservation(LastActionObservation(env), length, padding_type="reset"))


class HistoryBuffer:
    """The :func:`observation_history` vectors of ``rows`` episodes at once.

    :meth:`start` begins episodes from their first observations, :meth:`push` adds each
    row's next observation with the action that led to it, :meth:`vectors` returns the rows'
    histories (``length * (observation_size + action_size)`` entries, float32, oldest first).
    """

    def __init__(self, rows: int, length: int, observation_size: int, action_size: int = 3):
        self.length = integer(length, "history length", minimum=1)
        self.observation_size = integer(observation_size, "observation_size", minimum=1)
        self.action_size = integer(action_size, "action_size", minimum=1)
        self.frames = np.zeros((integer(rows, "rows", minimum=0), self.length, self.frame_size), dtype=np.float32)

    @property
    def frame_size(self) -> int:
        return self.observation_size + self.action_size

    @property
    def size(self) -> int:
        """Entries of one history vector."""
        return self.length * self.frame_size

    def _observations(self, observations, rows) -> np.ndarray:
        observations = np.asarray(observations, dtype=np.float32)
        if observations.shape != (len(rows), self.observation_size):
            raise ValueError(f"observations must have shape ({len(rows)}, {self.observation_size}), got "
                             f"{observations.shape}")
        return observations

    def start(self, rows, observations) -> None:
        """Rows ``rows`` begin episodes at ``observations``: every frame that observation with no action."""
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        frame = np.concatenate([self._observations(observations, rows),
                                np.zeros((len(rows), self.action_size), dtype=np.float32)], axis=1)
        self.frames[rows] = frame[:, None, :]

    def push(self, rows, observations, actions) -> None:
        """Rows ``rows`` observed ``observations`` after ``actions`` (clipped to [-1, 1], as the env applies them)."""
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        actions = np.clip(np.asarray(actions, dtype=np.float32), -1.0, 1.0)
        if actions.shape != (len(rows), self.action_size):
            raise ValueError(f"actions must have shape ({len(rows)}, {self.action_size}), got {actions.shape}")
        frames = self.frames[rows]
        frames[:, :-1] = frames[:, 1:]
        frames[:, -1] = np.concatenate([self._observations(observations, rows), actions], axis=1)
        self.frames[rows] = frames

    def vectors(self, rows=None) -> np.ndarray:
        """The histories of ``rows`` (default all), ``(len(rows), size)``."""
        frames = self.frames if rows is None else self.frames[np.asarray(rows, dtype=np.int64).reshape(-1)]
        return frames.reshape(len(frames), self.size).copy()
