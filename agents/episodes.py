"""The one episode runner: a policy on seeded episodes in one native vector env, each policy in its own env.

:func:`run_episodes` flies one episode per seed, all in one native vector env
(:func:`agents.env_ids.make_vector_env`), ``policy.predict`` called on the whole batch of
running episodes as SB3 calls a recurrent policy; :class:`EpisodeResults` holds how each
episode ended. ``towcable compare``, the robustness study and the training's final
evaluations (:func:`agents.train.evaluate_agent`) all fly through it.

Which env: :func:`episode_env`. A policy that names the env it was trained on (an
agent from :func:`agents.loading.load_agent`: ``env_id`` and ``env_kwargs`` from its
metadata) flies that env id with those keyword arguments, the caller's over them; it
must be the env the caller asks for (the same environment class: a rendezvous agent
trained in turbulence, ``CableRendezvousTurbulent-v0``, can fly ``CableRendezvous-v0``'s
episodes, the delivery agent cannot), else ``ValueError`` naming both ids. A policy that
names none (the baselines) flies the env asked for. Studies that pair policies on the
same seeds set every argument that draws a scenario (:data:`SCENARIO_KWARGS`), so that an
agent's own values of those do not give it other episodes than the baselines'.
"""
from __future__ import annotations

import dataclasses
import time

import gymnasium as gym
import numpy as np

from agents.env_ids import DEFAULT_ENV_ID, check_env_id, make_vector_env
from agents.statistics import wilson_interval

__all__ = ["SUMMARY_COLUMNS", "EPISODE_COLUMNS", "SCENARIO_KWARGS", "EpisodeResults", "episode_env", "run_episodes"]

#: The keys of :meth:`EpisodeResults.summary` (compare's ``comparison.csv``).
SUMMARY_COLUMNS = ("policy", "scenario", "episodes", "successes", "success_rate", "success_ci_low", "success_ci_high",
                   "miss_mean_m", "miss_median_m", "miss_p95_m", "rendezvous_time_mean_s", "touchdowns",
                   "effort_mean_s", "cost_J_mean", "cost_J_touchdown_mean", "regret_mean", "regret_p95",
                   "regret_episodes", "decision_us")
#: The keys of :meth:`EpisodeResults.episode_rows` (compare's ``episodes.csv``).
EPISODE_COLUMNS = ("policy", "scenario", "seed", "success", "miss_m", "touchdown", "end_time_s",
                   "termination_reason", "cost_J", "cost_J_touchdown", "cost_J_star", "regret", "effort_s")
#: The env arguments that draw an episode's scenario (the gusts, the turbulence, the physics, the start and
#: target), at the envs' defaults. Compare and the robustness study set every one of them (their own values over
#: these) for every policy; the agents' own values of the other arguments (time limit, control period,
#: touchdown-speed limit, reward) stay theirs.
SCENARIO_KWARGS = {"gusts": "random", "turbulence": None, "randomize_physics": False, "randomize_target": False,
                   "randomize_initial_state": False}


def episode_env(policy, env_id: str | None = None, env_kwargs: dict | None = None) -> tuple[str, dict]:
    """The env id and keyword arguments ``policy`` flies when asked for ``env_id`` with ``env_kwargs``.

    A policy with an ``env_id`` attribute (an agent): that id, with its ``env_kwargs`` and the caller's
    over them; ``ValueError`` naming both ids if ``env_id`` (None: any) is another environment (another
    registered class). A policy without (a baseline): ``env_id`` (None: :data:`agents.env_ids.DEFAULT_ENV_ID`)
    with ``env_kwargs``. The keyword arguments go over the id's registered ones.
    """
    requested = None if env_id is None else check_env_id(env_id, "the requested env id")
    own = getattr(policy, "env_id", None)
    if own is None:
        return requested or DEFAULT_ENV_ID, dict(env_kwargs or {})
    name = getattr(policy, "label", None) or type(policy).__name__
    own = check_env_id(own, f"{name}: the env id it was trained on")
    if requested is not None:
        own_class, requested_class = gym.spec(own).entry_point, gym.spec(requested).entry_point
        if own_class != requested_class:
            raise ValueError(f"{name} was trained on {own} ({own_class}), which cannot fly {requested} "
                             f"({requested_class}): give a model trained on {requested} or one of its variants")
    own_kwargs = getattr(policy, "env_kwargs", None) or {}
    if not isinstance(own_kwargs, dict):
        raise ValueError(f"{name}: env_kwargs must be a dict, got {own_kwargs!r}")
    return own, {**own_kwargs, **dict(env_kwargs or {})}


@dataclasses.dataclass
class EpisodeResults:
    """The end of every episode of one policy on one scenario set (``seeds[i]`` seeded episode ``i``).

    ``env_id`` and ``env_kwargs``: the env it flew (:func:`episode_env`).
    """

    policy: str
    scenario: str
    success: np.ndarray
    miss: np.ndarray
    end_time: np.ndarray
    touchdown: np.ndarray
    effort: np.ndarray
    cost_J: np.ndarray
    decision_seconds: float
    decisions: int
    reasons: list
    tips: list | None = None
    seeds: np.ndarray | None = None
    cost_J_touchdown: np.ndarray | None = None  # J to the instant the tip crossed the ground (NaN: no touchdown)
    scenarios: list | None = None  # each episode's towcable_env.scenario.Scenario
    cost_J_star: np.ndarray | None = None  # the episode's clairvoyant optimum (NaN: not solved)
    touchdown_speed: np.ndarray | None = None  # the tip's ground speed at the crossing, m/s (NaN: no touchdown)
    env_id: str | None = None
    env_kwargs: dict | None = None

    @property
    def regret(self) -> np.ndarray:
        """``J - J*`` per successful episode: J to the touchdown instant against the clairvoyant optimum.

        NaN where the episode failed (a touchdown off the target, or none, flies another problem:
        missing by 50 m can cost less than the optimum) or J* is missing.
        """
        n = self.success.size
        if self.cost_J_touchdown is None or self.cost_J_star is None:
            return np.full(n, np.nan)
        return np.where(self.success, self.cost_J_touchdown - self.cost_J_star, np.nan)

    def summary(self) -> dict:
        """The policy's figures on the set (:data:`SUMMARY_COLUMNS`)."""
        miss = self.miss[np.isfinite(self.miss)]
        touch = self.end_time[self.touchdown]
        nan = float("nan")
        successes = int(self.success.sum())
        low, high = wilson_interval(successes, int(self.success.size))
        regret = self.regret[np.isfinite(self.regret)]
        touchdown_cost = (self.cost_J_touchdown[np.isfinite(self.cost_J_touchdown)]
                          if self.cost_J_touchdown is not None else np.array([]))
        return {
            "policy": self.policy, "scenario": self.scenario, "episodes": int(self.success.size),
            "successes": successes, "success_rate": float(self.success.mean()),
            "success_ci_low": low, "success_ci_high": high,
            "miss_mean_m": float(miss.mean()) if miss.size else nan,
            "miss_median_m": float(np.median(miss)) if miss.size else nan,
            "miss_p95_m": float(np.percentile(miss, 95)) if miss.size else nan,
            "rendezvous_time_mean_s": float(touch.mean()) if touch.size else nan,
            "touchdowns": int(self.touchdown.sum()),
            "effort_mean_s": float(self.effort.mean()),
            "cost_J_mean": float(self.cost_J.mean()),
            "cost_J_touchdown_mean": float(touchdown_cost.mean()) if touchdown_cost.size else nan,
            "regret_mean": float(regret.mean()) if regret.size else nan,
            "regret_p95": float(np.percentile(regret, 95)) if regret.size else nan,
            "regret_episodes": int(regret.size),
            "decision_us": 1e6 * self.decision_seconds / max(self.decisions, 1),
        }

    def episode_rows(self) -> list[dict]:
        """One row per episode (:data:`EPISODE_COLUMNS`)."""
        n = self.success.size
        seeds = self.seeds if self.seeds is not None else np.full(n, -1)
        touchdown_cost = self.cost_J_touchdown if self.cost_J_touchdown is not None else np.full(n, np.nan)
        star = self.cost_J_star if self.cost_J_star is not None else np.full(n, np.nan)
        regret = self.regret
        return [{"policy": self.policy, "scenario": self.scenario, "seed": int(seeds[i]),
                 "success": bool(self.success[i]), "miss_m": float(self.miss[i]),
                 "touchdown": bool(self.touchdown[i]), "end_time_s": float(self.end_time[i]),
                 "termination_reason": self.reasons[i], "cost_J": float(self.cost_J[i]),
                 "cost_J_touchdown": float(touchdown_cost[i]), "cost_J_star": float(star[i]),
                 "regret": float(regret[i]), "effort_s": float(self.effort[i])} for i in range(n)]


def run_episodes(policy, seeds, options=None, env_kwargs=None, label="policy", scenario="random",
                 record_tips=False, progress=None, env_id: str | None = None) -> EpisodeResults:
    """Run one episode per seed, all in one native vector env of the env :func:`episode_env` gives for
    ``env_id`` and ``env_kwargs`` (an agent: its own; ``env_id`` None: any); ``policy.predict`` on the running
    batch.

    An episode ends when it is terminated or truncated, whichever the env reports (the
    env's own ``time_limit``, an env keyword argument, ends every episode).

    ``predict`` is called as SB3 calls a recurrent policy: ``state`` (what the previous call
    returned, per row) and ``episode_start`` (True on each episode's first observation) go
    in, so per-episode baselines (:class:`baselines.episodic.EpisodicPolicy`) keep one
    controller per episode; memoryless policies return ``state`` None. ``cost_J_touchdown``:
    the env's ``cost_J`` charges the whole touchdown step; this charges it only up to the
    crossing (the step's cost times the fraction of it flown before ``info["touchdown_time"]``,
    the env's Hermite crossing), like with like against an optimum that ends there; a
    touchdown's ``end_time`` is that instant too (the other ends: the step's end).
    """
    env_id, env_kwargs = episode_env(policy, env_id, env_kwargs)
    n = len(seeds)
    env = make_vector_env(env_id, n, **env_kwargs)
    obs, info = env.reset(seed=[int(s) for s in seeds], options=options)
    scenarios = env.scenarios
    dt = env.config.control_period
    action_size = int(np.prod(env.single_action_space.shape))
    active = np.ones(n, dtype=bool)
    success = np.zeros(n, dtype=bool)
    miss = np.full(n, np.nan)
    end_time = np.zeros(n)
    touchdown = np.zeros(n, dtype=bool)
    effort = np.zeros(n)
    cost = np.zeros(n)
    reasons = [""] * n
    tips = [[info["tip_position"][i].copy()] for i in range(n)] if record_tips else None
    decision_seconds, decisions = 0.0, 0
    actions = np.zeros((n, action_size), dtype=np.float64)
    cost_touchdown = np.full(n, np.nan)
    touchdown_speed = np.full(n, np.nan)
    previous_cost = np.zeros(n)
    policy_state, episode_start = None, np.ones(n, dtype=bool)
    while active.any():
        rows = np.flatnonzero(active)
        started = time.perf_counter()
        # A privileged policy (a ceiling: baselines.episodic.EpisodicPolicy.privileged) is told the scenarios.
        truth = {"scenarios": [scenarios[i] for i in rows]} if getattr(policy, "privileged", False) else {}
        action, state = policy.predict(obs[rows], state=None if policy_state is None else policy_state[rows],
                                       episode_start=episode_start[rows], deterministic=True, **truth)
        decision_seconds += time.perf_counter() - started
        episode_start[rows] = False
        if state is not None:
            if policy_state is None:
                policy_state = np.full(n, -1, dtype=np.int64)
            policy_state[rows] = np.asarray(state).reshape(rows.size)
        decisions += rows.size
        action = np.clip(np.asarray(action, dtype=np.float64).reshape(rows.size, action_size), -1.0, 1.0)
        actions[:] = 0.0
        actions[rows] = action
        obs, _, terminated, truncated, info = env.step(actions)
        effort[rows] += (action ** 2).sum(axis=1) * dt
        if record_tips:
            for i in rows:
                tips[i].append(info["tip_position"][i].copy())
        ended = rows[(terminated | truncated)[rows]]
        has_miss = info.get("_miss_distance", np.zeros(n, dtype=bool))
        for i in ended:
            success[i] = bool(info["is_success"][i])
            miss[i] = float(info["miss_distance"][i] if has_miss[i] else info["distance_to_target"][i])
            end_time[i] = float(info["time"][i])  # the step's end; a touchdown's own instant below
            reasons[i] = str(info["termination_reason"][i]) or ("time limit" if truncated[i] else "terminated")
            touchdown[i] = reasons[i] == "touchdown"
            cost[i] = float(info["cost_J"][i])
            if touchdown[i] and info.get("_touchdown_speed", np.ones(n, dtype=bool))[i] and "touchdown_speed" in info:
                touchdown_speed[i] = float(info["touchdown_speed"][i])
            if touchdown[i]:  # the share of the last step flown before the crossing (the env's Hermite instant)
                end_time[i] = float(info["touchdown_time"][i])
                flown = (end_time[i] - (float(info["time"][i]) - dt)) / dt
                cost_touchdown[i] = previous_cost[i] + flown * (cost[i] - previous_cost[i])
        previous_cost[rows] = info["cost_J"][rows]
        active[ended] = False
        if progress is not None and len(ended):
            progress.update(len(ended))
    env.close()
    return EpisodeResults(label, scenario, success, miss, end_time, touchdown, effort, cost, decision_seconds,
                          decisions, reasons, [np.array(t) for t in tips] if record_tips else None,
                          seeds=np.array([int(s) for s in seeds]), cost_J_touchdown=cost_touchdown,
                          scenarios=scenarios, touchdown_speed=touchdown_speed, env_id=env_id, env_kwargs=env_kwargs)
