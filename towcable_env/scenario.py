"""What an episode starts from: the environment's configuration and its random scenarios.

:class:`EnvConfig` holds every keyword argument of ``CableRendezvous-v0`` (and of
its vector version), validated; :func:`sample_scenario` draws one episode's
initial state, target, gusts and physical parameters from the environment's
``np_random``, in a fixed order, so the single and the vector environment draw
identical scenarios from identical seeds.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

import numpy as np

from .gusts import Gust, GustSampler, GustSchedule
from .model import DEFAULT_PARAMS, GROUND_HEIGHT, INITIAL_STATE, TARGET_POSITION, CableParams
from .reward import RewardWeights

GUST_MODES = ("random", "paper", "none")

#: Default ranges of the optional randomizations (each a ``(low, high)`` pair).
TARGET_RANGES = {"x": (1500.0, 2500.0)}
INITIAL_STATE_RANGES = {"speed": (55.0, 75.0), "length": (400.0, 600.0), "theta": (-0.1, 0.1)}
PHYSICS_RANGES = {"payload_mass_scale": (0.8, 1.2), "drag_scale": (0.8, 1.2), "air_density_scale": (0.9, 1.1)}

RESET_OPTIONS = ("initial_state", "target", "gusts")


def _ranges(name: str, value: Any, defaults: Mapping[str, tuple[float, float]]) -> dict | None:
    """``False``/``None`` -> off, ``True`` -> the defaults, a dict -> the defaults updated."""
    if value is None or value is False:
        return None
    if value is True:
        return dict(defaults)
    if not isinstance(value, Mapping):
        raise ValueError(f"{name} must be a bool or a dict with keys {sorted(defaults)}, got {value!r}")
    unknown = set(value) - set(defaults)
    if unknown:
        raise ValueError(f"{name} has unknown keys {sorted(unknown)}; allowed: {sorted(defaults)}")
    ranges = dict(defaults)
    for key, pair in value.items():
        low, high = (float(v) for v in pair)
        if not (math.isfinite(low) and math.isfinite(high) and low <= high):
            raise ValueError(f"{name}[{key!r}] must be a finite (low, high) with low <= high, got {pair!r}")
        ranges[key] = (low, high)
    return ranges


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """The keyword arguments of ``CableRendezvous-v0``, validated (see the env's docstring)."""

    gusts: str = "random"
    gust_sampler: GustSampler = GustSampler()
    capture_radius: float = 5.0
    randomize_target: dict | None = None
    randomize_initial_state: dict | None = None
    randomize_physics: dict | None = None
    params: CableParams = DEFAULT_PARAMS
    control_period: float = 0.1
    time_limit: float = 60.0
    reward_weights: RewardWeights = RewardWeights()

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> "EnvConfig":
        allowed = ("gusts", "gust_shape", "gust_sampler", "capture_radius", "randomize_target",
                   "randomize_initial_state", "randomize_physics", "params", "control_period", "time_limit",
                   *RewardWeights.__dataclass_fields__)
        unknown = sorted(set(kwargs) - set(allowed))
        if unknown:
            raise ValueError(f"unknown keyword argument(s) {unknown}; allowed: {list(allowed)}")
        gusts = kwargs.get("gusts", "random")
        if gusts not in GUST_MODES:
            raise ValueError(f"gusts must be one of {GUST_MODES}, got {gusts!r}")
        sampler = kwargs.get("gust_sampler", None)
        if sampler is None:
            sampler = GustSampler()
        elif isinstance(sampler, Mapping):
            sampler = GustSampler(**sampler)
        elif not isinstance(sampler, GustSampler):
            raise ValueError(f"gust_sampler must be a GustSampler or a dict of its fields, got {sampler!r}")
        if "gust_shape" in kwargs:
            sampler = dataclasses.replace(sampler, shape=kwargs["gust_shape"])
        capture_radius = float(kwargs.get("capture_radius", 5.0))
        if not (math.isfinite(capture_radius) and capture_radius > 0):
            raise ValueError(f"capture_radius must be a finite distance > 0 m, got {capture_radius!r}")
        control_period = float(kwargs.get("control_period", 0.1))
        if not (math.isfinite(control_period) and 0.005 <= control_period <= 1.0):
            raise ValueError(f"control_period must be within [0.005, 1.0] s, got {control_period!r}")
        time_limit = float(kwargs.get("time_limit", 60.0))
        if not (math.isfinite(time_limit) and control_period <= time_limit <= 600.0):
            raise ValueError(f"time_limit must be within [control_period, 600] s, got {time_limit!r}")
        params = kwargs.get("params", DEFAULT_PARAMS)
        if isinstance(params, Mapping):
            params = CableParams(**params)
        elif not isinstance(params, CableParams):
            raise ValueError(f"params must be a CableParams or a dict of its fields, got {params!r}")
        weights = RewardWeights(**{k: kwargs[k] for k in RewardWeights.__dataclass_fields__ if k in kwargs})
        return cls(
            gusts=gusts,
            gust_sampler=sampler,
            capture_radius=capture_radius,
            randomize_target=_ranges("randomize_target", kwargs.get("randomize_target"), TARGET_RANGES),
            randomize_initial_state=_ranges(
                "randomize_initial_state", kwargs.get("randomize_initial_state"), INITIAL_STATE_RANGES),
            randomize_physics=_ranges("randomize_physics", kwargs.get("randomize_physics"), PHYSICS_RANGES),
            params=params,
            control_period=control_period,
            time_limit=time_limit,
            reward_weights=weights,
        )

    @property
    def gust_slots(self) -> int:
        """How many gusts one episode may hold."""
        return max(4, self.gust_sampler.count_range[1])


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One episode, as it was drawn at reset: everything that makes it what it is.

    ``initial_state`` (10, SI, docs/model.md's order) at time 0, ``target`` (x, y) in m
    on the ground, ``gusts`` the episode's whole :class:`~towcable_env.gusts.GustSchedule`,
    ``params`` its :class:`~towcable_env.model.CableParams` (randomized physics included).
    Public as ``env.unwrapped.scenario`` and ``envs.scenarios[i]``: what a baseline that
    knows the future (``baselines.clairvoyant``) needs, and what a learner never sees.
    """

    initial_state: np.ndarray
    target: np.ndarray
    gusts: GustSchedule
    params: CableParams


def _gust_schedule(value: Any, shape: str) -> GustSchedule:
    if isinstance(value, GustSchedule):
        return value
    if value == "paper":
        return GustSchedule.paper(shape)
    if value in ("none", None):
        return GustSchedule()
    if isinstance(value, (list, tuple)):
        return GustSchedule(tuple(g if isinstance(g, Gust) else Gust(**g) for g in value))
    raise ValueError(f"options['gusts'] must be a GustSchedule, 'paper', 'none' or a list of gusts, got {value!r}")


def _vector_option(options: Mapping, name: str, size: int) -> np.ndarray:
    value = np.asarray(options[name], dtype=float)
    if value.shape != (size,) or not np.all(np.isfinite(value)):
        raise ValueError(f"options[{name!r}] must be {size} finite numbers, got {options[name]!r}")
    return value.copy()


def sample_scenario(rng: np.random.Generator, config: EnvConfig, options: Mapping | None = None) -> Scenario:
    """Draw one episode's scenario; ``options`` (reset's) fix any of its parts exactly.

    Draws, in this order and only where enabled and not fixed by ``options``: the
    gusts (``gusts="random"``), the target's ``x``, the initial speed, upper-link
    length and both link angles, and the physical-parameter scales.
    """
    options = dict(options or {})
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; allowed: {list(RESET_OPTIONS)}")

    if "gusts" in options:
        gusts = _gust_schedule(options["gusts"], config.gust_sampler.shape)
    elif config.gusts == "random":
        gusts = config.gust_sampler.sample(rng)
    else:
        gusts = _gust_schedule(config.gusts, config.gust_sampler.shape)

    if "target" in options:
        target = _vector_option(options, "target", 2)
    elif config.randomize_target:
        target = np.array([rng.uniform(*config.randomize_target["x"]), GROUND_HEIGHT])
    else:
        target = TARGET_POSITION.copy()

    if "initial_state" in options:
        initial_state = _vector_option(options, "initial_state", 10)
    else:
        initial_state = INITIAL_STATE.copy()
        if config.randomize_initial_state:
            ranges = config.randomize_initial_state
            initial_state[5] = rng.uniform(*ranges["speed"])
            initial_state[4] = rng.uniform(*ranges["length"])
            initial_state[2:4] = rng.uniform(*ranges["theta"], size=2)

    params = config.params
    if config.randomize_physics:
        ranges = config.randomize_physics
        mass, drag, density = (rng.uniform(*ranges[k]) for k in ("payload_mass_scale", "drag_scale", "air_density_scale"))
        params = dataclasses.replace(
            params,
            payload_density=params.payload_density * mass,
            cable_drag_coefficient=params.cable_drag_coefficient * drag,
            payload_drag_coefficient=params.payload_drag_coefficient * drag,
            air_density=params.air_density * density,
        )
    return Scenario(initial_state, target, gusts, params)
