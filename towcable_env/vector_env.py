"""The native vector version of ``CableRendezvous-v0``: all sub-environments in one batch.

``gym.make_vec("CableRendezvous-v0", num_envs=N, vectorization_mode="vector_entry_point")``
builds it. Every step advances all episodes with one call of the compiled kernel
(:mod:`towcable_env.kernel`), the code the single environment runs on its batch of
one. Sub-environment ``i`` draws its scenarios from its own generator, seeded
``seed + i`` as Gymnasium's ``SyncVectorEnv`` seeds its copies, so ``N`` vector
sub-environments follow exactly the trajectories of ``N`` single environments
with the same seeds and actions.
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .batch import EpisodeBatch
from .env import CableRendezvousEnv, validate_actions
from .kernel import RUNNING
from .observation import observation_bounds
from .scenario import EnvConfig, sample_scenario


class CableRendezvousVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`~towcable_env.env.CableRendezvousEnv` in one batch.

    Arguments are the single environment's, plus ``num_envs`` and ``max_episode_steps``
    (None: no step limit; ``N``: a sub-environment's episode is truncated at its ``N``-th
    step, as ``gym.make(..., max_episode_steps=N)``'s ``TimeLimit`` truncates the single
    environment's, and as ``gym.make_vec`` passes it to a vector entry point). Autoreset is
    ``NEXT_STEP``: the step after an episode ends resets that sub-environment
    (without the options of the last ``reset`` call, as ``SyncVectorEnv``),
    ignores its action and returns its first observation with reward 0.
    ``info`` holds an array per key and its mask ``_key``, laid out as
    ``SyncVectorEnv`` lays out the single environments' infos.
    Rendering (``"rgb_array"``) draws the first sub-environment.
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": CableRendezvousEnv.metadata["render_fps"],
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, max_episode_steps: int | None = None,
                 **kwargs: Any):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool) or not isinstance(
                max_episode_steps, (int, np.integer)) or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be an integer >= 1 or None (no step limit), "
                             f"got {max_episode_steps!r}")
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.config = EnvConfig.from_kwargs(**kwargs)
        self.single_action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.single_observation_space = spaces.Box(
            *observation_bounds(self.config.cable_links, self.config.observation), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._batch = EpisodeBatch(self.num_envs, self.config)
        self._generators = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        self._done = np.zeros(self.num_envs, dtype=np.bool_)
        self._steps = np.zeros(self.num_envs, dtype=np.int64)  # steps of each current episode (max_episode_steps)
        self._started = False
        self._renderer = None

    @property
    def np_random_generators(self) -> list[np.random.Generator]:
        """Each sub-environment's generator."""
        return self._generators

    @property
    def scenarios(self) -> list:
        """Each sub-environment's current episode, a :class:`~towcable_env.scenario.Scenario` (None before reset)."""
        return list(self._batch.scenarios)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """Reset every sub-environment; ``seed`` an int (``seed + i`` for sub-environment ``i``) or a list."""
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int, None or a list of {self.num_envs} seeds, got {len(seeds)}")
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seeds[0])
        for i, sub_seed in enumerate(seeds):
            if sub_seed is not None or not self._started:
                self._generators[i] = seeding.np_random(sub_seed)[0]
        self._batch.load(range(self.num_envs), [sample_scenario(g, self.config, options) for g in self._generators])
        self._done[:] = False
        self._steps[:] = 0
        self._started = True
        return self._batch.observations.copy(), self._batch.infos()

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        batch = self._batch
        batch.step(validate_actions(actions, (self.num_envs, 3)))
        rewards = batch.rewards.copy()
        terminated = batch.reasons != RUNNING
        # The env ends its episodes itself (time_limit); a step limit truncates as TimeLimit does (at the N-th
        # step, whether or not the episode also terminated there).
        self._steps += 1
        truncated = (self._steps >= self.max_episode_steps if self.max_episode_steps is not None
                     else np.zeros(self.num_envs, dtype=np.bool_))
        resets = np.flatnonzero(self._done)  # NEXT_STEP autoreset of the episodes that ended last step
        if len(resets):
            batch.load(resets, [sample_scenario(self._generators[i], self.config) for i in resets])
            self._steps[resets] = 0  # the reset step is no step of the new episode
        rewards[self._done] = 0.0
        terminated[self._done] = False
        truncated[self._done] = False
        self._done = terminated | truncated
        return batch.observations.copy(), rewards, terminated, truncated, batch.infos()

    def reset_rows(self, rows) -> tuple[np.ndarray, dict]:
        """Start new episodes in sub-environments ``rows`` now; return all observations and infos.

        For libraries that reset in the same step (stable-baselines3's ``VecEnv``):
        each row draws its next scenario from its own generator, as the NEXT_STEP
        autoreset would on the next step, and that autoreset is cancelled.
        """
        rows = np.asarray(rows, dtype=np.int64)
        if rows.size and (rows.min() < 0 or rows.max() >= self.num_envs):
            raise ValueError(f"rows must be sub-environment indices in [0, {self.num_envs}), got {rows}")
        self._batch.load(rows, [sample_scenario(self._generators[i], self.config) for i in rows])
        self._done[rows] = False
        self._steps[rows] = 0
        return self._batch.observations.copy(), self._batch.infos()

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("You are calling render method without specifying any render mode.")
            return None
        if self._renderer is None:
            from .rendering import CableRenderer

            self._renderer = CableRenderer(self.render_mode, self.metadata["render_fps"])
        batch = self._batch
        return self._renderer.render(
            batch.states[0], batch.targets[0], float(batch.times[0]), batch.winds[0], batch.scenarios[0].params,
            links=self.config.cable_links,
        )

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
