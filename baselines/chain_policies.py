"""The baselines re-planned on an N-link cable: its optimum replayed open loop, or tracked by time-varying LQR.

:class:`ChainOptimumPolicy` flies ``CableRendezvous-v0`` with ``observation="full"`` (every link's angle and rate,
:mod:`towcable_env.observation`), on whatever cable the env has: the link count is read off the observation's
width, and the policy flies that cable's calm-air optimum from the paper's start
(:func:`baselines.chain_optimum.solve_chain_rendezvous`, solved once per process and link count). It is the
two-link ``ScenarioPolicy("open-loop")`` and ``ScenarioPolicy("lqr")`` of the default start, designed on the cable
it flies instead of on two links (the reality-gap study's re-planned rows, docs/studies/fidelity.md).

The tracker (:class:`ChainTracker`) is the paper's LQR (``Q = 10 I``, ``R = I`` in docs/model.md's units) on the
N-link model: the dynamics linearized at the optimum's state and held control of each control period,
discretized exactly for the held control (the matrix exponential; the second-order series that
:class:`baselines.adaptive_mpc.PlanTracker` uses on two links is wrong for the faster links of a longer chain),
and the discrete Riccati recursion, the discretization of the paper's continuous tracker: its cost
``int (x'Q x + u'R u) dt + x_f' S x_f`` over steps of ``h`` (non-dimensional) is ``h`` times
``sum (x'Q x + u'R u) + x_N' (S / h) x_N``, so the recursion weighs each step by ``Q`` and ``R`` and starts from
``P = S / h`` (the paper's ``S = Q``). Started from ``P = S`` instead, its terminal weight was ``1 / h`` = 154
times weaker than the continuous tracker's at 0.1 s (its gains off by up to 98 % at the end; on two links
28 and 44 of 50 seeds landed where the continuous paper and tuned trackers land 25 and 49; now 25 and 49).
The tuned tracker of the two-link study (``safety_margin=30``, ``terminal_tip_weight=1e6``,
:class:`baselines.lqr.LQRTracker`) is the same tracker about the N-link optimum solved with that margin,
``S = Q + w C^T C``, ``C`` the Jacobian of the non-dimensional tip position at the optimum's end.
"""
from __future__ import annotations

import functools
import math

import casadi
import numpy as np
import scipy.linalg

from baselines.chain_optimum import ChainSolution, chain_dynamics_nd, chain_state_scale, solve_chain_rendezvous
from baselines.policies import held_control
from baselines.solver_defaults import DEFAULT_SAFETY_MARGIN
from towcable_env import model
from towcable_env.chain import chain_state_dim, make_chain_kinematics
from towcable_env.observation import OBSERVATION_DIM, state_from_observation
from towcable_env.validation import real_number

__all__ = ["ChainTracker", "ChainOptimumPolicy", "chain_optimum", "tip_jacobian", "full_observation_batch", "KINDS"]

#: What :class:`ChainOptimumPolicy` does with the optimum.
KINDS = ("open-loop", "lqr")
#: The paper's LQR weights (non-dimensional), per state and per control.
STATE_WEIGHT, CONTROL_WEIGHT = 10.0, 1.0


def full_observation_batch(observation: np.ndarray, policy) -> tuple[np.ndarray, int]:
    """``(batch (n, 17 + 2 N), N)`` of full observation(s) (``observation="full"``: every link's angle and rate),
    one or a batch; ``ValueError`` naming ``policy`` and the shape otherwise."""
    width = observation.shape[-1] if observation.ndim else 0
    links = (width - OBSERVATION_DIM) // 2
    if observation.ndim not in (1, 2) or links < 2 or width != OBSERVATION_DIM + 2 * links:
        raise ValueError(f"{policy!r} flies the full observation (observation='full'), 17 + 2 N entries for N >= 2 "
                         f"links, one or a batch; got shape {observation.shape}")
    return np.atleast_2d(observation), links


@functools.lru_cache(maxsize=None)
def chain_optimum(links: int, safety_margin: float = DEFAULT_SAFETY_MARGIN) -> ChainSolution:
    """The calm-air optimum on ``links`` links from the paper's start (floors ``safety_margin`` m inside the
    bounds), solved once per process."""
    return solve_chain_rendezvous(links, safety_margin=safety_margin, progress=False)


@functools.lru_cache(maxsize=None)
def _jacobians(links: int, params: model.CableParams) -> casadi.Function:
    d = chain_state_dim(links)
    x, u = casadi.SX.sym("x", d), casadi.SX.sym("u", 3)
    f = chain_dynamics_nd(links, params)(x, u)
    return casadi.Function("chain_jacobians", [x, u], [casadi.jacobian(f, x), casadi.jacobian(f, u)])


@functools.lru_cache(maxsize=None)
def tip_jacobian(links: int, params: model.CableParams) -> casadi.Function:
    """``d tip_nd / d x_nd`` (2 x (2 N + 6)) in docs/model.md's units, from the same kinematics as the env's."""
    x_nd = casadi.SX.sym("x", chain_state_dim(links))
    xs, ys, _, _ = make_chain_kinematics(casadi.sin, casadi.cos)(x_nd * chain_state_scale(links), links,
                                                                 params.lower_link_length)
    tip_nd = casadi.vertcat(xs[-1], ys[-1]) / model.LENGTH_SCALE
    return casadi.Function("chain_tip_jacobian", [x_nd], [casadi.jacobian(tip_nd, x_nd)])


class ChainTracker:
    """Discrete time-varying LQR about an N-link optimum ``solution``, at every ``control_period`` (s) from 0 to
    its end; :meth:`control` is ``u_k - K_k (x - x_k)`` (SI), after the end the last gain and control.
    ``terminal_tip_weight`` ``w`` (default 0, the paper's ``S = Q``) adds ``w C^T C`` to the terminal weight, ``C``
    the Jacobian of the non-dimensional tip position at the optimum's end: the tracker aims the tip at the target
    rather than the whole state at the optimum's (:class:`baselines.lqr.LQRTracker`'s option of that name)."""

    def __init__(self, solution: ChainSolution, control_period: float = 0.1, state_weight: float = STATE_WEIGHT,
                 control_weight: float = CONTROL_WEIGHT, terminal_tip_weight: float = 0.0):
        dt = real_number(control_period, "control_period (s)", above=0.0)
        tip_weight = real_number(terminal_tip_weight, "terminal_tip_weight", minimum=0.0)
        links, d = solution.links, chain_state_dim(solution.links)
        steps = max(int(math.ceil((solution.final_time - solution.initial_time) / dt - 1e-9)), 1)
        times = solution.initial_time + dt * np.arange(steps)
        scale = chain_state_scale(links)
        states, controls = solution.state_at(times), held_control(solution, times, dt)
        a, b = _jacobians(links, solution.params).map(steps)(states.T / scale[:, None],
                                                             controls.T / model.ACCELERATION_SCALE)
        a = np.asarray(a).reshape(d, steps, d).transpose(1, 0, 2)  # (steps, d, d): the map lays A_k side by side
        b = np.asarray(b).reshape(d, steps, 3).transpose(1, 0, 2)
        # The control held over each period (zero-order hold), exactly: exp([[A, B], [0, 0]] h). The second-order
        # series of the two-link tracker is wrong here: about the eight-link optimum the fastest mode is 20 /s,
        # |lambda| dt = 2.0 at 0.1 s (two links 0.83, four 1.0), far outside the series' accuracy.
        h = dt / model.TIME_SCALE
        block = np.zeros((steps, d + 3, d + 3))
        block[:, :d, :d], block[:, :d, d:] = a * h, b * h
        hold = scipy.linalg.expm(block)
        a_d, b_d = hold[:, :d, :d], hold[:, :d, d:]
        q, r = state_weight * np.eye(d), control_weight * np.eye(3)
        final_nd = solution.state_at(np.array([solution.final_time]))[0] / scale
        tip = np.asarray(tip_jacobian(links, solution.params)(final_nd))
        # The continuous tracker's terminal weight over the step (the module's docstring): the steps weigh Q and R.
        gains, p = np.empty((steps, 3, d)), (q + tip_weight * tip.T @ tip) / h
        for k in range(steps - 1, -1, -1):
            bp = b_d[k].T @ p
            gains[k] = np.linalg.solve(r + bp @ b_d[k], bp @ a_d[k])
            p = q + a_d[k].T @ p @ (a_d[k] - b_d[k] @ gains[k])
        if not np.all(np.isfinite(gains)):
            raise np.linalg.LinAlgError(f"the {links}-link tracker's Riccati recursion diverged")
        self.solution, self.control_period, self.scale, self.terminal_tip_weight = solution, dt, scale, tip_weight
        self.times, self.states, self.controls, self.gains = times, states, controls, gains

    def control(self, states, times) -> np.ndarray:
        """Controls (m/s^2, ``(n, 3)``, unclipped) for SI states ``(n, 2 N + 6)`` at times ``(n,)`` (s)."""
        k = np.clip(np.rint((np.asarray(times, dtype=float) - self.solution.initial_time) / self.control_period),
                    0, self.times.size - 1).astype(int)
        deviation = (np.asarray(states, dtype=float) - self.states[k]) / self.scale
        feedback = np.einsum("nij,nj->ni", self.gains[k], deviation) * model.ACCELERATION_SCALE
        return self.controls[k] - feedback


class ChainOptimumPolicy:
    """The N-link optimum flown ``kind`` (:data:`KINDS`) on the full observation of any cable (the module's
    docstring); SB3's ``predict`` call. ``env_id`` and ``env_kwargs`` say what it flies (an episode runner's
    :func:`agents.episodes.episode_env` reads them): the rendezvous with ``observation="full"``."""

    env_id = "CableRendezvous-v0"
    env_kwargs = {"observation": "full"}

    def __init__(self, kind: str = "lqr", control_period: float = 0.1, *,
                 safety_margin: float = DEFAULT_SAFETY_MARGIN, terminal_tip_weight: float = 0.0):
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
        self.kind, self.control_period = kind, real_number(control_period, "control_period (s)", above=0.0)
        self.safety_margin = real_number(safety_margin, "safety_margin (m)", minimum=0.0)
        self.terminal_tip_weight = real_number(terminal_tip_weight, "terminal_tip_weight", minimum=0.0)
        if kind != "lqr" and self.terminal_tip_weight:
            raise ValueError(f"terminal_tip_weight ({self.terminal_tip_weight:g}) is the tracker's: it needs "
                             f"kind 'lqr', got {kind!r}")

    @functools.lru_cache(maxsize=None)
    def tracker(self, links: int) -> ChainTracker:
        """The tracker about :func:`chain_optimum` of ``links`` links, built once per policy."""
        return ChainTracker(chain_optimum(links, self.safety_margin), self.control_period,
                            terminal_tip_weight=self.terminal_tip_weight)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Action(s) for full observation(s) ``(17 + 2 N,)`` or ``(n, 17 + 2 N)``; returns ``(action, state)``,
        ``state`` unchanged (the policy is memoryless: the time is in the observation)."""
        observation = np.asarray(observation, dtype=float)
        batch, links = full_observation_batch(observation, self)
        states, times, _ = state_from_observation(batch, links=links)
        if self.kind == "open-loop":
            control = held_control(chain_optimum(links, self.safety_margin), times, self.control_period)
        else:
            control = self.tracker(links).control(states, times)
        action = np.clip(control / model.CONTROL_BOUNDS, -1.0, 1.0).astype(np.float32)
        return (action if observation.ndim == 2 else action[0]), state

    def __repr__(self) -> str:
        extra = "" if self.safety_margin == DEFAULT_SAFETY_MARGIN else f", safety_margin={self.safety_margin:g}"
        extra += f", terminal_tip_weight={self.terminal_tip_weight:g}" if self.terminal_tip_weight else ""
        return f"ChainOptimumPolicy(kind={self.kind!r}, control_period={self.control_period:g}{extra})"
