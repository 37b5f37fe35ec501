"""One memory per running episode, behind SB3's recurrent ``predict`` convention.

A policy that acts on the history of its observations (:mod:`towcable_env.wrappers`) or on
an LSTM's state (sb3-contrib's ``RecurrentPPO``) stays, to its callers, a policy of raw
observations: ``predict(observation, state, episode_start)`` as SB3 calls a recurrent policy.
``state`` is one episode id per row (the previous call's, passed back), ``episode_start``
starts that row's memory afresh; with ``state=None`` the rows keep their ids by position, and a
row whose observed time goes back starts a new episode, as in
:class:`baselines.episodic.EpisodicPolicy`. So ``towcable compare``, the studies and user code
fly such a policy on the env's own observations, any number of episodes at once.

* :class:`EpisodeHistories`: each episode's history vector and last action;
* :class:`EpisodeLSTMStates`: each episode's LSTM hidden and cell states.
"""
from __future__ import annotations

import numpy as np

from baselines.episodic import EpisodeRows
from towcable_env.observation import OBSERVATION_DIM
from towcable_env.wrappers import HistoryBuffer

__all__ = ["EpisodeMemory", "EpisodeHistories", "EpisodeLSTMStates"]

_TIME_ENTRY = 12  # the observation's elapsed time (towcable_env.observation)


class EpisodeMemory:
    """Episode ids for the rows of each call (:class:`baselines.episodic.EpisodeRows`, the baselines' own
    bookkeeping): a subclass keeps what it remembers of each episode and forgets an ended one."""

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        """Forget every episode."""
        self.rows = EpisodeRows("episode id")

    def forget(self, identifier: int) -> None:
        """An episode ended (a subclass drops what it kept of it)."""

    def episodes(self, observations, state=None, episode_start=None) -> tuple[np.ndarray, np.ndarray]:
        """``(ids, new)``: each row's episode id and whether it starts there (``episode_start``, an unknown id,
        or its observed time gone back: the old episode is forgotten)."""
        ids, new, ended = self.rows.assign(np.asarray(observations)[:, _TIME_ENTRY], state, episode_start)
        for identifier in ended:
            self.forget(identifier)
        return ids, new


class EpisodeHistories(EpisodeMemory):
    """The histories of ``length`` frames of every running episode."""

    def __init__(self, length: int, action_size: int = 3):
        self.buffer = HistoryBuffer(0, length, OBSERVATION_DIM, action_size)
        super().__init__()

    @property
    def size(self) -> int:
        """Entries of one history vector (the model's observation)."""
        return self.buffer.size

    def reset(self) -> None:
        super().reset()
        self.buffer.frames = self.buffer.frames[:0]
        self._rows: dict[int, int] = {}  # episode id -> row of the buffer
        self._last_actions: dict[int, np.ndarray] = {}

    def forget(self, identifier: int) -> None:
        super().forget(identifier)
        del self._rows[identifier], self._last_actions[identifier]

    def _new_row(self) -> int:
        """A buffer row no running episode holds (the buffer grows when all are held)."""
        held = set(self._rows.values())
        if len(held) == len(self.buffer.frames):
            frames = self.buffer.frames
            self.buffer.frames = np.concatenate([frames, np.zeros((max(len(frames), 8), *frames.shape[1:]),
                                                                  dtype=frames.dtype)])
        return next(row for row in range(len(self.buffer.frames)) if row not in held)

    def observe(self, observations, state=None, episode_start=None) -> tuple[np.ndarray, np.ndarray]:
        """The history vectors of ``observations`` ``(n, 17)`` and the rows' episode ids (the next ``state``).

        A new episode starts from its observation; a running one adds it with the action :meth:`acted` last
        recorded for it.
        """
        observations = np.asarray(observations, dtype=np.float32)
        ids, new = self.episodes(observations, state, episode_start)
        for identifier in ids[new].tolist():
            self._rows[identifier] = self._new_row()
            self._last_actions[identifier] = np.zeros(self.buffer.action_size, dtype=np.float32)
        rows = np.array([self._rows[identifier] for identifier in ids.tolist()], dtype=np.int64)
        self.buffer.start(rows[new], observations[new])
        running = ~new
        self.buffer.push(rows[running], observations[running],
                         np.array([self._last_actions[identifier] for identifier in ids[running].tolist()],
                                  dtype=np.float32).reshape(-1, self.buffer.action_size))
        return self.buffer.vectors(rows), ids

    def acted(self, ids, actions) -> None:
        """Record the actions the episodes ``ids`` took (as the env applies them, clipped to [-1, 1])."""
        actions = np.clip(np.asarray(actions, dtype=np.float32).reshape(len(ids), -1), -1.0, 1.0)
        for identifier, action in zip(np.asarray(ids).reshape(-1), actions):
            self._last_actions[int(identifier)] = action.copy()


class EpisodeLSTMStates(EpisodeMemory):
    """The LSTM states of every running episode, for an sb3-contrib recurrent model's ``predict``."""

    def reset(self) -> None:
        super().reset()
        self._states: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # id -> (hidden, cell), each (layers, size)

    def forget(self, identifier: int) -> None:
        super().forget(identifier)
        self._states.pop(identifier, None)

    def predict(self, model, observations, state=None, episode_start=None, deterministic: bool = True):
        """``model.predict`` on ``observations`` with each episode's LSTM state; ``(actions, ids)``."""
        ids, new = self.episodes(np.asarray(observations), state, episode_start)
        layers, _, size = model.policy.lstm_hidden_state_shape
        zeros = np.zeros((layers, size), dtype=np.float32)  # a new episode's (the model resets it: episode_start)
        remembered = [self._states.get(int(i), (zeros, zeros)) for i in ids]
        lstm = (np.stack([h for h, _ in remembered], axis=1), np.stack([c for _, c in remembered], axis=1))
        actions, (hidden, cell) = model.predict(observations, state=lstm, episode_start=new,
                                                deterministic=deterministic)
        for k, identifier in enumerate(ids.tolist()):
            self._states[identifier] = (hidden[:, k].copy(), cell[:, k].copy())
        return actions, ids
