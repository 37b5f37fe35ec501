"""The reward of CableRendezvous-v0, in one function.

Per step the agent pays ``cost_weight`` times its share of the paper's cost J
(eq. 10, non-dimensional: the step's duration plus half its squared control
times that duration), and receives the potential-based shaping term
``gamma * phi(s') - phi(s)`` (Ng, Harada and Russell, 1999) with

    phi(s) = -shaping_weight * sqrt(dx^2 + (shaping_vertical_weight * dy)^2) / 1000 m,

``(dx, dy)`` the target minus the tip. With ``gamma`` the agent's own discount, the
shaping adds ``gamma^T phi(s_T) - phi(s_0)`` to the discounted return whatever the
path: it speeds learning without paying for lingering, and its only
policy-dependent part is a linear penalty on the distance left at the end. The
vertical gap weighs more because the tip answers the vertical controls late.

The episode's end decides the rest:

* a touchdown earns ``success_bonus`` on a rendezvous, plus the graded terms
  ``precision_bonus * exp(-miss / precision_scale) + approach_bonus * exp(-miss / approach_scale)``
  whatever the miss, so that 0 m > 4 m > 6 m > 50 m > 300 m by clear margins; and,
  where the task is a delivery (``CableDelivery-v0``; 0 otherwise), the touchdown
  speed graded the same way, ``speed_bonus * exp(-speed / speed_scale)``;
* any other end (the time limit included: the elapsed time is observed, so the
  limit is part of the task) costs ``failure_penalty``, plus the time cost of the
  time left to the limit, ``cost_weight * remaining / TIME_SCALE``, so that ending
  early never saves the time cost a touchdown pays.

``info["cost_J"]`` stays the paper's cost; the reward is for learning.
"""
from __future__ import annotations

import dataclasses
import math
import numbers

#: The reward weights, in the order of the vector the compiled kernel receives.
REWARD_WEIGHT_NAMES = (
    "cost_weight", "shaping_weight", "shaping_vertical_weight", "gamma", "success_bonus", "precision_bonus",
    "precision_scale", "approach_bonus", "approach_scale", "failure_penalty", "speed_bonus", "speed_scale",
)


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (see the module docstring); every one has a default.

    ``gamma`` is the discount of the shaping: set it to the agent's. Distances
    (``precision_scale``, ``approach_scale``) are in metres, ``speed_scale`` in m/s
    (``speed_bonus`` 0: the touchdown speed does not count, the fly-through task).
    """

    cost_weight: float = 1.0
    shaping_weight: float = 10.0
    shaping_vertical_weight: float = 2.5
    gamma: float = 0.999
    success_bonus: float = 10.0
    precision_bonus: float = 10.0
    precision_scale: float = 15.0
    approach_bonus: float = 5.0
    approach_scale: float = 100.0
    failure_penalty: float = 5.0
    speed_bonus: float = 0.0
    speed_scale: float = 20.0

    def __post_init__(self) -> None:
        for name in REWARD_WEIGHT_NAMES:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) or value < 0:
                raise ValueError(f"reward weight {name} must be a finite real number >= 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError(f"reward weight gamma must be in (0, 1], got {self.gamma!r}")
        for name, unit in (("precision_scale", "a distance > 0 m"), ("approach_scale", "a distance > 0 m"),
                           ("speed_scale", "a speed > 0 m/s")):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"reward weight {name} must be {unit}, got {getattr(self, name)!r}")

    def as_tuple(self) -> tuple[float, ...]:
        return tuple(float(getattr(self, name)) for name in REWARD_WEIGHT_NAMES)


def shaping_potential(dx: float, dy: float, weights: tuple[float, ...]) -> float:
    """``phi``: minus ``shaping_weight`` times the weighted target-minus-tip distance per 1000 m."""
    shaping_weight, vertical_weight = weights[1], weights[2]
    return -shaping_weight * math.sqrt(dx * dx + (vertical_weight * dy) ** 2) / 1000.0


def terminal_reward(touched_down: bool, success: bool, miss_distance: float, touchdown_speed: float,
                    weights: tuple[float, ...]) -> float:
    """The end-of-episode terms of a touchdown (``>= 0``), or minus ``failure_penalty`` for any other end."""
    success_bonus, precision_bonus, precision_scale, approach_bonus, approach_scale, failure_penalty = weights[4:10]
    speed_bonus, speed_scale = weights[10], weights[11]
    if not touched_down:
        return -failure_penalty
    reward = precision_bonus * math.exp(-miss_distance / precision_scale)
    reward += approach_bonus * math.exp(-miss_distance / approach_scale)
    reward += speed_bonus * math.exp(-touchdown_speed / speed_scale)
    if success:
        reward += success_bonus
    return reward


def step_reward(
    cost_increment: float,
    potential_before: float,
    potential_after: float,
    ended: bool,
    touched_down: bool,
    success: bool,
    miss_distance: float,
    touchdown_speed: float,
    remaining_time: float,
    weights: tuple[float, ...],
) -> float:
    """Reward for one step.

    ``cost_increment`` is the step's share of the paper's cost J; the potentials
    are :func:`shaping_potential` before and after the step; ``ended`` whether
    the episode ends with this step (``touched_down`` and ``success`` say how);
    ``miss_distance`` the tip-to-target distance at touchdown in metres,
    ``touchdown_speed`` the tip's ground speed there (m/s);
    ``remaining_time`` the non-dimensional time left to the time limit;
    ``weights`` is ``RewardWeights.as_tuple()``.
    """
    cost_weight, gamma = weights[0], weights[3]
    reward = -cost_weight * cost_increment + gamma * potential_after - potential_before
    if ended:
        reward += terminal_reward(touched_down, success, miss_distance, touchdown_speed, weights)
        if not touched_down:
            reward -= cost_weight * remaining_time
    return reward
