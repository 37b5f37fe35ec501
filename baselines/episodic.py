"""Policies with one controller per running episode, behind SB3's ``predict``.

A baseline that plans for the episode it flies (a tracker about that episode's own
optimum, a receding-horizon controller) keeps state per episode. It is called as a
recurrent Stable-Baselines3 policy is:

    action, state = policy.predict(observation, state=state, episode_start=episode_start)

``state`` is an integer array, one controller id per row (SB3 passes the previous
call's back); ``episode_start`` (bool per row, SB3's convention) starts a new controller
for that row. With ``state=None`` the policy keeps the ids itself by row position, so a
plain loop over one env or a fixed vector env works too. A row also starts a new
controller when its observed time is earlier than the last one its controller saw (a
new episode the caller did not announce). :meth:`EpisodicPolicy.reset` forgets every
controller.

A subclass provides :meth:`EpisodicPolicy.start` (a controller for an episode's first
observation) and :meth:`EpisodicPolicy.act` (its control for an observation).

A *privileged* policy (``privileged = True``: a ceiling, not a controller one could fly)
is also told each episode's :class:`towcable_env.scenario.Scenario`: ``predict`` then
takes ``scenarios`` (one per row; :func:`agents.episodes.run_episodes` passes the vector
env's) and :meth:`EpisodicPolicy.start` gets the row's as ``scenario``.
"""
from __future__ import annotations

import numpy as np

from towcable_env import model
from towcable_env.observation import checked_observations, state_from_observation
from towcable_env.validation import real_number

__all__ = ["EpisodeRows", "EpisodicPolicy"]


class EpisodeRows:
    """Which episode each row of a batch belongs to, as SB3 calls a recurrent policy (the module's docstring):
    one id per row, passed back as ``state``; ``episode_start``, an unknown id or time gone back starts a new
    one. ``what`` names the ids in errors."""

    def __init__(self, what: str = "episode id"):
        self.what = what
        self.last_times: dict[int, float] = {}  # each running episode's last observed time (s)
        self._row_ids: list[int] = []
        self._next_id = 0

    def assign(self, times, state=None, episode_start=None) -> tuple[np.ndarray, np.ndarray, list[int]]:
        """``(ids, new, ended)`` for rows observed at ``times`` (s): each row's id, whether its episode starts
        there, and the ids of the episodes that ended (a row's new episode replaced them)."""
        times = np.asarray(times, dtype=float).reshape(-1)
        n = times.size
        if state is None:
            self._row_ids += [-1] * (n - len(self._row_ids))
            ids = np.array(self._row_ids[:n], dtype=np.int64)
        else:
            ids = np.array(state, dtype=np.int64).reshape(-1).copy()
            if ids.size != n:
                raise ValueError(f"state must hold one {self.what} per observation ({n}), got {ids.size}")
        starts = np.zeros(n, dtype=bool) if episode_start is None else np.asarray(episode_start, dtype=bool).reshape(-1)
        if starts.size != n:
            raise ValueError(f"episode_start must have one flag per observation ({n}), got {starts.size}")
        new, ended = np.zeros(n, dtype=bool), []
        for i in range(n):
            identifier = int(ids[i])
            known = identifier in self.last_times
            if known and (starts[i] or times[i] < self.last_times[identifier] - 1e-9):
                ended.append(identifier)
                del self.last_times[identifier]
                known = False
            if not known:
                identifier = ids[i] = self._next_id
                self._next_id += 1
                new[i] = True
            self.last_times[identifier] = float(times[i])
        if state is None:
            self._row_ids[:n] = ids.tolist()
        return ids, new, ended


class EpisodicPolicy:
    """Base of the per-episode baselines; ``control_period`` is the environment's (s)."""

    #: Whether :meth:`predict` needs each episode's scenario (the future, or the truth a controller cannot see).
    privileged = False

    def __init__(self, control_period: float = 0.1):
        self.control_period = real_number(control_period, "control_period (s)", above=0.0)
        self.reset()

    def reset(self) -> None:
        """Forget every episode's controller."""
        self.controllers: dict[int, object] = {}
        self.rows = EpisodeRows("controller id")

    # -- what a subclass provides ---------------------------------------------

    def start(self, state: np.ndarray, time: float, target: np.ndarray, **scenario):
        """A controller for an episode observed first in SI ``state`` at ``time`` (s), flying to ``target``
        (a privileged policy's also gets ``scenario=``, the episode's :class:`~towcable_env.scenario.Scenario`)."""
        raise NotImplementedError

    def act(self, controller, state: np.ndarray, time: float, target: np.ndarray) -> np.ndarray:
        """The control (m/s^2, (3,)) ``controller`` holds from ``time`` on."""
        raise NotImplementedError

    # -- SB3's predict ---------------------------------------------------------

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True, scenarios=None):
        """Action(s) for observation(s) ``(17,)`` or ``(n, 17)``; returns ``(action, state)``, ``state`` the ids.

        ``deterministic`` is accepted and ignored (the baselines are deterministic). ``scenarios``: each row's
        :class:`~towcable_env.scenario.Scenario`, required by a privileged policy (``ValueError`` without),
        ignored by the others.
        """
        observation = checked_observations(observation)
        batch = np.atleast_2d(observation)
        n = batch.shape[0]
        if self.privileged:
            if scenarios is None:
                raise ValueError(f"{type(self).__name__} is privileged: predict needs each row's scenario "
                                 "(scenarios=, e.g. a vector env's envs.scenarios; agents.episodes.run_episodes "
                                 "passes them)")
            scenarios = list(scenarios) if observation.ndim == 2 else [scenarios]
            if len(scenarios) != n:
                raise ValueError(f"scenarios must hold one scenario per observation ({n}), got {len(scenarios)}")
        states, times, targets = state_from_observation(batch)
        ids, new, ended = self.rows.assign(times, state, episode_start)
        for identifier in ended:  # their episodes are over
            del self.controllers[identifier]
        controls = np.empty((n, 3))
        for i in range(n):
            if new[i]:
                extra = {"scenario": scenarios[i]} if self.privileged else {}
                self.controllers[int(ids[i])] = self.start(states[i], float(times[i]), targets[i], **extra)
            controls[i] = self.act(self.controllers[int(ids[i])], states[i], float(times[i]), targets[i])
        action = np.clip(controls / model.CONTROL_BOUNDS, -1.0, 1.0).astype(np.float32)
        return (action if observation.ndim == 2 else action[0]), ids
