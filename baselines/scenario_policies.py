"""The open-loop optimum and the LQR tracker for any episode: each about its own nominal optimum.

:class:`baselines.policies.OpenLoopPolicy` and :class:`~baselines.lqr.LQRPolicy`
fly one given solution, so they fly one start to one target. :class:`ScenarioPolicy`
reads an episode's start and target from its first observation, takes the calm-air
optimum from there (:func:`baselines.optimum_cache.nominal_optimum`: solved once, kept
in memory and on disk) and flies it open loop or tracks it with LQR, so that random
targets (``randomize_target``) and random starts (``randomize_initial_state``) are flown
by every baseline. On the default start and target it is the fixed policy exactly.
"""
from __future__ import annotations

import numpy as np

from baselines.episodic import EpisodicPolicy
from baselines.optimum_cache import nominal_optimum, solution_key
from baselines.solver_defaults import DEFAULT_SAFETY_MARGIN
from towcable_env import model

__all__ = ["ScenarioPolicy", "KINDS", "snap_to_default_start"]

KINDS = ("open-loop", "lqr")
# An observation holds the state in float32: a start this close (per state, in units of
# docs/model.md's scales) to the default one is the default start.
_DEFAULT_START_TOLERANCE = 1e-6


def snap_to_default_start(state: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The default start and target exactly where the observed ones are them up to float32 rounding."""
    state_close = np.all(np.abs(state - model.INITIAL_STATE) <= _DEFAULT_START_TOLERANCE * model.STATE_SCALE)
    target_close = np.all(np.abs(target - model.TARGET_POSITION) <= _DEFAULT_START_TOLERANCE * model.LENGTH_SCALE)
    return (model.INITIAL_STATE.copy() if state_close else state,
            model.TARGET_POSITION.copy() if target_close else target)


class ScenarioPolicy(EpisodicPolicy):
    """Open loop (``kind="open-loop"``) or LQR (``"lqr"``) about each episode's own optimum.

    ``safety_margin`` (m) of the nominal optimum; ``tracker_options`` go to
    :class:`baselines.lqr.LQRTracker` (e.g. ``terminal_tip_weight``). Trackers are built
    once per nominal and shared by the episodes with the same start and target.
    """

    def __init__(self, kind: str = "lqr", *, safety_margin: float = DEFAULT_SAFETY_MARGIN,
                 control_period: float = 0.1, **tracker_options):
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
        if kind == "open-loop" and tracker_options:
            raise ValueError(f"tracker options {sorted(tracker_options)} apply to kind='lqr' only")
        self.kind = kind
        self.safety_margin = float(safety_margin)
        self.tracker_options = dict(tracker_options)
        self._policies: dict[str, object] = {}
        super().__init__(control_period)

    def start(self, state, time, target):
        from baselines.lqr import LQRPolicy
        from baselines.policies import OpenLoopPolicy

        if time > 1e-9:
            raise ValueError(f"{type(self).__name__} starts at an episode's first observation (time 0), got {time:g} s")
        state, target = snap_to_default_start(state, target)
        key = solution_key("scenario-policy", state=state, target=target, margin=self.safety_margin)
        if key not in self._policies:
            nominal = nominal_optimum(state, target, safety_margin=self.safety_margin)
            if self.kind == "open-loop":
                self._policies[key] = OpenLoopPolicy(nominal, self.control_period)
            else:
                self._policies[key] = LQRPolicy(nominal, self.control_period, **self.tracker_options)
        return self._policies[key]

    def act(self, controller, state, time, target):
        return controller.control(state[None], np.array([time]))[0]

    def __repr__(self) -> str:
        options = "".join(f", {k}={v!r}" for k, v in self.tracker_options.items())
        return f"ScenarioPolicy(kind={self.kind!r}, safety_margin={self.safety_margin:g}{options})"
