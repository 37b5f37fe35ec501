"""The optimal-control baselines as policies with the call of a Stable-Baselines3 model.

``policy.predict(observation) -> (action, state)`` acts on ``CableRendezvous-v0``
observations alone: :func:`towcable_env.observation.state_from_observation`
recovers the SI state and the elapsed time, and the action is the control scaled
by :data:`towcable_env.model.CONTROL_BOUNDS`, clipped to [-1, 1], float32. One
observation (17,) gives one action (3,); a batch (n, 17) gives (n, 3), as SB3's
``predict`` does, so the same evaluation loop serves both baselines and agents.

* :class:`OpenLoopPolicy`: the optimum's control, replayed by time.
* :class:`baselines.lqr.LQRPolicy` (beside its tracker): the optimum's control plus LQR
  feedback on the deviation from the nominal state.

The environment holds each action for its control period (a zero-order hold),
so by default the nominal control is the average of ``u_nom`` over
``[t, t + control_period]`` (Gauss-Legendre quadrature on the LGL interpolant)
rather than its value at ``t``: that is the constant which best replaces ``u_nom``
on the interval (the least-squares fit, and the one that gives the same velocity
change), and replayed without gusts it lands nearer the target than sampling
(``tests/test_policies.py`` checks it). ``control_period`` must be the
environment's (0.1 s by default). After ``t_f`` both policies hold ``u_nom(t_f)``.
The target entries of the observation are not used: the policies fly to the
target the solution was computed for.
"""
from __future__ import annotations

import numpy as np

from towcable_env import model
from towcable_env.observation import checked_observations, state_from_observation
from towcable_env.validation import real_number

__all__ = ["BaselinePolicy", "OpenLoopPolicy", "NOMINAL_SAMPLINGS", "held_control"]

#: How the nominal control is read over one held control period.
NOMINAL_SAMPLINGS = ("average", "point")
QUADRATURE_POINTS = 5


_UNIT_POINTS, _UNIT_WEIGHTS = np.polynomial.legendre.leggauss(QUADRATURE_POINTS)
_UNIT_POINTS, _UNIT_WEIGHTS = 0.5 * (_UNIT_POINTS + 1.0), 0.5 * _UNIT_WEIGHTS  # on [0, 1], summing to 1


def held_control(solution, t, period: float) -> np.ndarray:
    """The mean of ``solution``'s control (m/s^2) over ``[t, t + period]``; shape ``t.shape + (3,)``.

    The constant that best replaces the control over a zero-order hold (the least-squares
    fit, and the one that gives the same velocity change): the part of the interval
    before ``t_f`` by Gauss-Legendre quadrature on the interpolant, the part after it at
    ``u(t_f)`` (where the interpolant's clamp has a kink).
    """
    t = np.maximum(np.asarray(t, dtype=float), 0.0)
    final_time = float(solution.final_time)
    before = np.clip(final_time - t, 0.0, period)  # length of the interval's part before t_f
    points = t[..., None] + before[..., None] * _UNIT_POINTS  # (..., q)
    values = solution.control_at(points)  # (..., q, 3)
    integral = np.einsum("q,...qk->...k", _UNIT_WEIGHTS, values) * before[..., None]
    integral = integral + (period - before)[..., None] * solution.control_at(final_time)
    return integral / period


class BaselinePolicy:
    """Common ``predict`` of the baselines; a subclass provides :meth:`control` (SI)."""

    def __init__(self, solution, control_period: float = 0.1, nominal: str = "average"):
        control_period = real_number(control_period, "control_period (s)", above=0.0)
        if nominal not in NOMINAL_SAMPLINGS:
            raise ValueError(f"nominal must be one of {NOMINAL_SAMPLINGS}, got {nominal!r}")
        self.solution = solution
        self.control_period = float(control_period)
        self.nominal = nominal

    def nominal_control(self, t) -> np.ndarray:
        """The nominal control (m/s^2) the policy holds from time(s) ``t``; shape ``t.shape + (3,)``.

        ``"average"``: :func:`held_control`; ``"point"``: ``u_nom(t)``.
        """
        if self.nominal == "point":
            return self.solution.control_at(np.maximum(np.asarray(t, dtype=float), 0.0))
        return held_control(self.solution, t, self.control_period)

    def control(self, state: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Control (m/s^2), shape (n, 3), for SI states (n, 10) at times (n,)."""
        raise NotImplementedError

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Action(s) for observation(s), as SB3's ``model.predict``: returns ``(action, state)``.

        ``observation``: (17,) or (n, 17). ``state`` (the recurrent state) is
        returned unchanged; ``episode_start`` and ``deterministic`` are accepted and
        ignored (the policies are deterministic and memoryless).
        """
        observation = checked_observations(observation)
        batch = np.atleast_2d(observation)
        states, times, _ = state_from_observation(batch, self.solution.params)
        control = self.control(states, times)
        action = np.clip(control / model.CONTROL_BOUNDS, -1.0, 1.0).astype(np.float32)
        return (action if observation.ndim == 2 else action[0]), state


class OpenLoopPolicy(BaselinePolicy):
    """Replay the pseudospectral optimum's control by the observation's time.

    ``solution``: a :class:`~baselines.pseudospectral.RendezvousSolution`;
    ``control_period``: the environment's (s); ``nominal``: ``"average"`` (default,
    the period mean of ``u_nom``) or ``"point"`` (``u_nom(t)``). The state in
    the observation is not used.

        >>> policy = solution.as_policy()                    # doctest: +SKIP
        >>> action, _ = policy.predict(observation)          # doctest: +SKIP
    """

    def control(self, state, t):
        return np.clip(self.nominal_control(t), -model.CONTROL_BOUNDS, model.CONTROL_BOUNDS)

    def __repr__(self) -> str:
        return (f"OpenLoopPolicy(final_time={self.solution.final_time:.3f} s, nodes={self.solution.nodes.size}, "
                f"control_period={self.control_period:g}, nominal={self.nominal!r})")
