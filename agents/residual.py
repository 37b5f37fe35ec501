"""Residual learning on the LQR tracker.

The agent's action ``a`` in [-1, 1]^3 is a correction to the LQR tracker's:
the environment receives ``clip(lqr(obs) + scale * a, -1, 1)``. The tracker is
built from the pseudospectral optimum, shipped as ``.npz`` (:meth:`RendezvousSolution.save`,
no pickles) at :data:`SOLUTION_PATH`, or solved once and kept in the user cache.

* :class:`ResidualActionWrapper`: the ``gymnasium.ActionWrapper`` for a single env
  (the zoo-style ``env_wrapper: agents.residual.ResidualActionWrapper``);
* :class:`agents.vec_env.SB3CableVecEnv` applies the same residual on a batch
  (``base_policy=``), which is what training uses;
* :class:`ResidualAgentPolicy`: a trained residual model plus its tracker (and its
  observation normalization) as one policy acting on raw observations, batched.
"""
from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from baselines.solver_defaults import DEFAULT_SAFETY_MARGIN
from baselines.transcription import TOUCHDOWNS  # the optimum's terminal conditions: fly-through or soft
from towcable_env.delivery_env import DELIVERY_SPEED_LIMIT

__all__ = ["SOLUTION_PATH", "load_solution", "lqr_policy", "residual_action", "ResidualActionWrapper",
           "ResidualAgentPolicy"]

#: The cached pseudospectral optimum (paper's start and target, operational constraints).
SOLUTION_PATH = Path(__file__).resolve().parent / "trained" / "solution.npz"
#: The soft-touchdown optimum (CableDelivery-v0's task: the tip at most 5 m/s over the ground; 1 m margin).
SOFT_SOLUTION_PATH = SOLUTION_PATH.with_name("solution_soft5.npz")
#: The touchdown speed limit (m/s) of the shipped soft optimum, CableDelivery-v0's.
SOFT_TOUCHDOWN_SPEED = DELIVERY_SPEED_LIMIT


#: The default safety margin of ``solve_rendezvous`` (m above docs/model.md's altitude and pull-out floors).
DEFAULT_MARGIN = DEFAULT_SAFETY_MARGIN


def _check_touchdown(touchdown) -> str:
    if touchdown not in TOUCHDOWNS:
        raise ValueError(f"touchdown must be one of {list(TOUCHDOWNS)}, got {touchdown!r}")
    return touchdown


def solution_path(safety_margin: float = DEFAULT_MARGIN, touchdown: str = "fly-through") -> Path:
    """Where the optimum solved with ``safety_margin`` is cached (``solution.npz`` for the default 1 m;
    ``touchdown="soft"``: ``solution_soft5.npz``, the 5 m/s delivery, ``solution_soft5_margin<M>.npz``)."""
    soft = _check_touchdown(touchdown) == "soft"
    stem = f"solution_soft{SOFT_TOUCHDOWN_SPEED:g}" if soft else "solution"
    if float(safety_margin) == DEFAULT_MARGIN:
        return SOLUTION_PATH.with_name(f"{stem}.npz")
    return SOLUTION_PATH.with_name(f"{stem}{'_' if soft else ''}margin{float(safety_margin):g}.npz")


def load_solution(safety_margin: float = DEFAULT_MARGIN, solve_if_missing: bool = True,
                  touchdown: str = "fly-through"):
    """The optimum solved with ``safety_margin`` (m): the shipped file where there is one, else the user
    cache's (:func:`baselines.optimum_cache.nominal_optimum`: solved in 2-20 s, the soft one in minutes,
    and kept there, atomically; never written into the package). ``touchdown="soft"``: the delivery's
    optimum, the tip at most :data:`SOFT_TOUCHDOWN_SPEED` m/s over the ground at touchdown."""
    from baselines.optimum_cache import nominal_optimum
    from baselines.solution import RendezvousSolution

    path = solution_path(safety_margin, touchdown)
    if path.exists():
        return RendezvousSolution.load(path)
    if not solve_if_missing:
        raise FileNotFoundError(f"no pseudospectral solution at {path}")
    return nominal_optimum(safety_margin=float(safety_margin), touchdown=touchdown,
                           max_touchdown_speed=SOFT_TOUCHDOWN_SPEED if touchdown == "soft" else None)


_LQR_CACHE: dict = {}


def lqr_policy(safety_margin: float = DEFAULT_MARGIN, terminal_tip_weight: float = 0.0,
               touchdown: str = "fly-through", terminal_tip_velocity_weight: float = 0.0):
    """The LQR tracker (:class:`baselines.lqr.LQRPolicy`) on the cached optimum (built once per process).

    The optimum rides the pull-out bound; a larger ``safety_margin`` (e.g. 15 m) keeps the
    aircraft above it under gusts, at the price of a slightly later touchdown.
    ``terminal_tip_weight`` (:class:`baselines.lqr.LQRTracker`) aims the tracker at the
    target with the tip rather than at the nominal state. ``touchdown="soft"`` tracks the
    delivery's optimum (``solution_soft5.npz``, CableDelivery-v0's task), where
    ``terminal_tip_velocity_weight`` weighs the tip's terminal velocity too (the tuned soft
    expert: tip weight 1e6, velocity weight 1e4).
    """
    from baselines.lqr import LQRPolicy

    key = (float(safety_margin), float(terminal_tip_weight), _check_touchdown(touchdown),
           float(terminal_tip_velocity_weight))
    if key not in _LQR_CACHE:
        options = {"terminal_tip_velocity_weight": key[3]} if key[3] else {}  # the fly-through's call as before
        _LQR_CACHE[key] = LQRPolicy(load_solution(key[0], touchdown=key[2]), terminal_tip_weight=key[1], **options)
    return _LQR_CACHE[key]


def residual_action(base_policy, observation, action, scale: float) -> np.ndarray:
    """``clip(base_policy(observation) + scale * clip(action), -1, 1)``, one or a batch (float64)."""
    base, _ = base_policy.predict(observation, deterministic=True)
    action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    return np.clip(np.asarray(base, dtype=np.float64) + scale * action, -1.0, 1.0)


class ResidualActionWrapper(gym.ActionWrapper):
    """``action -> clip(LQR(last observation) + scale * action, -1, 1)`` on a single environment.

    The LQR tracks the optimum solved with ``safety_margin`` (m), with ``terminal_tip_weight``
    (see :func:`lqr_policy`).
    """

    def __init__(self, env: gym.Env, scale: float = 0.2, safety_margin: float = DEFAULT_MARGIN,
                 terminal_tip_weight: float = 0.0, base_policy=None):
        super().__init__(env)
        if not np.isfinite(scale) or scale <= 0:
            raise ValueError(f"scale must be a positive number, got {scale!r}")
        self.scale = float(scale)
        self.base_policy = base_policy if base_policy is not None else lqr_policy(safety_margin, terminal_tip_weight)
        self._last_obs = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._last_obs = obs
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(self.action(action))
        self._last_obs = obs
        return obs, reward, terminated, truncated, info

    def action(self, action):
        if self._last_obs is None:
            raise RuntimeError("call reset() before step()")
        return residual_action(self.base_policy, self._last_obs, action, self.scale).astype(np.float32)


class ResidualAgentPolicy:
    """A trained SB3 model acting as residual (or plain) policy on raw observations, with an SB3 ``predict``.

    ``obs_normalizer``: a function raw -> normalized observations (the saved VecNormalize
    statistics) or None; ``base_policy`` None means a plain (non-residual) agent.
    ``safety_margin`` and ``terminal_tip_weight`` record the base tracker's settings
    (None for a plain agent); ``metadata``: the model file's ``towcable.json`` (or None);
    ``env_id`` and ``env_kwargs``: the env it was trained in, which the episode runner flies
    it in (:func:`agents.episodes.episode_env`; None: the env asked for); ``model_sha256``:
    the model file's hash (None: not from a file); ``history_length``: the model acts on the last that many
    observations with the actions that led to them (:mod:`towcable_env.wrappers`; None: on the observation
    alone), the histories kept per episode (:class:`agents.history.EpisodeHistories`: ``state`` is then the
    episodes' ids, SB3's recurrent convention); ``recurrent``: an sb3-contrib recurrent model (``RecurrentPPO``),
    its LSTM states kept per episode (:class:`agents.history.EpisodeLSTMStates`, the same convention).
    :func:`agents.loading.load_agent` builds it from a model file.
    """

    def __init__(self, model, base_policy=None, scale: float = 0.2, obs_normalizer=None, label: str = "agent",
                 safety_margin: float | None = None, terminal_tip_weight: float | None = None,
                 metadata: dict | None = None, env_id: str | None = None, env_kwargs: dict | None = None,
                 model_sha256: str | None = None, history_length: int | None = None, recurrent: bool = False):
        self.model = model
        self.base_policy = base_policy
        self.scale = float(scale)
        self.obs_normalizer = obs_normalizer
        self.label = label
        self.safety_margin = safety_margin
        self.terminal_tip_weight = terminal_tip_weight
        self.metadata = metadata
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs or {})
        self.model_sha256 = model_sha256
        self.history_length = history_length
        self.histories = None
        self.lstm_states = None
        if recurrent:
            if history_length is not None:
                raise ValueError(f"{label}: a recurrent model keeps its own memory; it takes no observation history")
            from agents.history import EpisodeLSTMStates

            self.lstm_states = EpisodeLSTMStates()
        if history_length is not None:
            from agents.history import EpisodeHistories

            self.histories = EpisodeHistories(history_length)
            if tuple(model.observation_space.shape) != (self.histories.size,):
                raise ValueError(f"{label}: a history of {history_length} frames is {self.histories.size} entries, "
                                 f"the model observes {tuple(model.observation_space.shape)}")

    def reset(self) -> None:
        """Forget every episode's history or LSTM state (a memoryless agent has none)."""
        for memory in (self.histories, self.lstm_states):
            if memory is not None:
                memory.reset()

    @property
    def residual(self) -> bool:
        """True for a residual on a base policy (the LQR tracker), False for a plain agent."""
        return self.base_policy is not None

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        observation = np.asarray(observation, dtype=np.float32)
        expected = tuple(self.model.observation_space.shape)
        if self.histories is not None:  # the model's observation is the history; the caller's the env's own
            expected = (self.histories.buffer.observation_size,)
        single = observation.shape == expected
        batch = observation[None] if single else observation
        if batch.shape[1:] != expected:
            raise ValueError(f"{self.label}: observations must have shape {expected} or (n, *{expected}), got "
                             f"{observation.shape} (the model was trained on another observation)")
        model_obs = batch
        if self.histories is not None:
            model_obs, state = self.histories.observe(batch, state, episode_start)
        if self.obs_normalizer is not None:
            model_obs = self.obs_normalizer(model_obs)
        if self.lstm_states is not None:
            action, state = self.lstm_states.predict(self.model, model_obs, state, episode_start, deterministic)
        else:
            action, _ = self.model.predict(model_obs, deterministic=deterministic)
        action = np.asarray(action, dtype=np.float64).reshape(batch.shape[0], -1)
        if self.base_policy is not None:
            action = residual_action(self.base_policy, batch, action, self.scale)
        action = np.clip(action, -1.0, 1.0).astype(np.float32)
        if self.histories is not None:
            self.histories.acted(state, action)
        return (action[0] if single else action), state

    def __repr__(self) -> str:
        kind = f"residual on LQR, scale {self.scale:g}" if self.residual else "plain"
        if self.history_length is not None:
            kind += f", history of {self.history_length}"
        if self.lstm_states is not None:
            kind += ", recurrent"
        return f"ResidualAgentPolicy({self.label!r}, {kind})"
