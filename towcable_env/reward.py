"""The reward of CableRendezvous-v0, in one function.

Per step the agent pays its share of the paper's cost (eq. 10, non-dimensional,
MODEL.md): the step's non-dimensional duration plus half its squared
non-dimensional control times that duration. A potential-based shaping term
(Ng et al., 1999, with the undiscounted potential ``-distance / 1000 m``) pays
for bringing the tip closer to the target; it sums to a constant over an
episode, so it does not move the optimum. At the end, a rendezvous earns a bonus
and any other end a penalty growing with the miss distance, plus a fixed penalty
when the episode ends without touchdown (aircraft too low, cable out of range,
non-finite state).
"""
from __future__ import annotations

import dataclasses
import math

#: Index of each reward weight in the vector the compiled kernel receives.
REWARD_WEIGHT_NAMES = ("cost_weight", "shaping_weight", "success_bonus", "miss_weight", "crash_penalty")


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms; see :func:`step_reward`."""

    cost_weight: float = 1.0
    shaping_weight: float = 10.0
    success_bonus: float = 10.0
    miss_weight: float = 10.0
    crash_penalty: float = 10.0

    def __post_init__(self) -> None:
        for name in REWARD_WEIGHT_NAMES:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"reward weight {name} must be a finite number >= 0, got {value!r}")

    def as_tuple(self) -> tuple[float, ...]:
        return tuple(float(getattr(self, name)) for name in REWARD_WEIGHT_NAMES)


def step_reward(
    cost_increment: float,
    distance_before: float,
    distance_after: float,
    touched_down: bool,
    success: bool,
    crashed: bool,
    miss_distance: float,
    weights: tuple[float, ...],
) -> float:
    """Reward for one step.

    ``cost_increment`` is the step's share of the paper's cost J; distances are
    tip-to-target in metres; ``miss_distance`` the distance at touchdown (or at
    the end of the episode) in metres; ``weights`` is ``RewardWeights.as_tuple()``.
    """
    cost_weight, shaping_weight, success_bonus, miss_weight, crash_penalty = weights
    reward = -cost_weight * cost_increment
    reward += shaping_weight * (distance_before - distance_after) / 1000.0
    if success:
        reward += success_bonus
    elif touched_down or crashed:
        reward -= miss_weight * miss_distance / 1000.0
    if crashed:
        reward -= crash_penalty
    return reward
