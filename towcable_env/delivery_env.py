"""``CableDelivery-v0``: put the tip on the ground target gently, a delivery rather than a fly-through."""
from __future__ import annotations

from typing import Any

from .env import CableRendezvousEnv
from .vector_env import CableRendezvousVectorEnv

#: CableDelivery-v0's limit on the tip's ground speed at touchdown (m/s).
DELIVERY_SPEED_LIMIT = 5.0
#: Its time limit (s): the soft optimum takes 53 s, and a gust can add several.
DELIVERY_TIME_LIMIT = 90.0


def _delivery_limit(max_touchdown_speed) -> Any:
    if max_touchdown_speed is None:
        raise ValueError("CableDelivery-v0 needs a max_touchdown_speed (m/s, > 0); for no limit use "
                         "CableRendezvous-v0")
    return max_touchdown_speed


class CableDeliveryEnv(CableRendezvousEnv):
    """
    ## Description

    `CableRendezvous-v0` with a gentle ending: the payload is delivered, not flown through the
    target. The paper's rendezvous leaves the tip moving with the aircraft, so it crosses the
    ground at about 80 m/s; here a touchdown succeeds only if the tip's ground-frame speed is
    at most `max_touchdown_speed` (5 m/s), the paper's "payload capture/delivery" further work
    (docs/model.md, "Soft delivery"). The cable must swing the tip backwards against the
    aircraft's motion at the instant it reaches the ground: the optimum reels out to about
    1500 m and climbs (`towcable solve --touchdown soft`).

    ## Action Space

    As `CableRendezvous-v0`: `Box(-1, 1, (3,), float32)`, the aircraft's forward and vertical
    accelerations (±10, ±7.5 m/s²) and the reel's (±7.5 m/s²).

    ## Observation Space

    As `CableRendezvous-v0`: `Box((17,), float32)`; entries 13-14 are the tip's velocity (65 m/s),
    the quantity this task bounds.

    ## Rewards

    As `CableRendezvous-v0`, plus at a touchdown `speed_bonus * exp(-speed / speed_scale)`
    (10 and 20 m/s): the touchdown speed graded as the miss is, so that slower is better at
    every speed (80 m/s earns 0.2, 20 m/s 3.7, 5 m/s 7.8). `success_bonus` (10) needs the
    speed within the limit.

    ## Starting State

    As `CableRendezvous-v0`, with the same randomizations and reset options.

    ## Episode End

    As `CableRendezvous-v0`, with one more condition for a success: the tip's ground speed where
    its path crosses the ground (the rate of the same cubic Hermite interpolant that places the
    crossing) at most `max_touchdown_speed`. `info["touchdown_speed"]` (m/s) is reported at
    every touchdown, in both environments.

    ## Arguments

    Those of `CableRendezvous-v0`, with these defaults:

    | argument | default | meaning |
    |---|---|---|
    | `max_touchdown_speed` | 5.0 | m/s, the limit on the tip's ground speed at touchdown (> 0) |
    | `speed_bonus`, `speed_scale` | 10, 20 m/s | reward: the touchdown speed's grading |
    | `time_limit` | 90.0 | s (the soft optimum takes 53 s; the paper's gusts delay an open-loop replay past 60 s) |

    `gym.make("CableRendezvous-v0", max_touchdown_speed=V, time_limit=90)` is the same task with limit `V`.

    ## Version History

    * v0: Initial version (unreleased, so changed in place: the aircraft's lagged response to
      the wind, as `CableRendezvous-v0`'s; `info["touchdown_time"]`).
    """

    def __init__(self, render_mode: str | None = None, max_touchdown_speed: float = DELIVERY_SPEED_LIMIT,
                 **kwargs: Any):
        kwargs.setdefault("time_limit", DELIVERY_TIME_LIMIT)
        super().__init__(render_mode, max_touchdown_speed=_delivery_limit(max_touchdown_speed), **kwargs)


class CableDeliveryVectorEnv(CableRendezvousVectorEnv):
    """``num_envs`` copies of :class:`CableDeliveryEnv` in one batch (see :class:`CableRendezvousVectorEnv`)."""

    def __init__(self, num_envs: int = 1, render_mode: str | None = None,
                 max_touchdown_speed: float = DELIVERY_SPEED_LIMIT, **kwargs: Any):
        kwargs.setdefault("time_limit", DELIVERY_TIME_LIMIT)
        super().__init__(num_envs, render_mode, max_touchdown_speed=_delivery_limit(max_touchdown_speed), **kwargs)
