"""What CableRendezvous-v0's reward pays for each outcome, from scripted episodes.

The open-loop optimum flown without gusts touches down on the paper's target (9 mm
off); moving the target by ``d`` along the ground makes the same flight miss by ``d``.
A time-out is level flight with the cable hanging, ``a = 0`` for the whole time limit.
For each outcome the return is reported undiscounted and discounted at the env's
``gamma`` (the one its shaping is written for, the agent's).

    python -m baselines.reward_table        # the README's table
"""
from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np

import towcable_env  # noqa: F401  (registers the environment)
from towcable_env.model import TARGET_POSITION

#: The scripted misses of the README's table (m).
MISSES = (0.0, 4.0, 6.0, 50.0, 300.0)


@dataclasses.dataclass(frozen=True)
class ScriptedOutcome:
    label: str
    episode_return: float
    discounted_return: float
    miss_distance: float
    end_time: float
    termination_reason: str
    cost_J: float


def scripted_episode(policy, label: str, target=TARGET_POSITION, env_kwargs: dict | None = None) -> ScriptedOutcome:
    """Fly ``policy`` (SB3's ``predict``) once without gusts to ``target``; its returns and end."""
    env = gym.make("CableRendezvous-v0", **(env_kwargs or {}))
    gamma = env.unwrapped.config.reward_weights.gamma
    observation, _ = env.reset(seed=0, options={"gusts": "none", "target": np.asarray(target, dtype=float)})
    total, discounted, step = 0.0, 0.0, 0
    while True:
        action, _ = policy.predict(observation, deterministic=True)
        observation, reward, terminated, truncated, info = env.step(action)
        total += reward
        discounted += gamma**step * reward
        step += 1
        if terminated or truncated:
            return ScriptedOutcome(label, total, discounted, float(info["miss_distance"]), float(info["time"]),
                                   info["termination_reason"], float(info["cost_J"]))


class _Hold:
    """The zero action: level flight, the cable hanging, until the time limit."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros(3, dtype=np.float32), state


def outcome_table(solution, misses=MISSES, env_kwargs: dict | None = None) -> list[ScriptedOutcome]:
    """The open-loop optimum of ``solution`` missing by each of ``misses`` (m), then a time-out."""
    from baselines.policies import OpenLoopPolicy

    policy = OpenLoopPolicy(solution)
    rows = [scripted_episode(policy, f"touchdown, miss {miss:g} m", solution.target + np.array([miss, 0.0]),
                             env_kwargs) for miss in misses]
    rows.append(scripted_episode(_Hold(), "time-out (a = 0 for 60 s)", solution.target, env_kwargs))
    return rows


def markdown(rows: list[ScriptedOutcome]) -> str:
    lines = ["| outcome | miss (m) | end (s) | return | discounted return |", "|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| {row.label} | {row.miss_distance:.2f} | {row.end_time:.1f} | {row.episode_return:.2f} | "
                     f"{row.discounted_return:.2f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    from baselines.pseudospectral import solve_rendezvous

    print(markdown(outcome_table(solve_rendezvous(progress=False, final_time_guesses=(35.0,)))))
