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

from .chain import chain_state_from_two_link, chain_tip_position, check_env_links
from .gusts import Gust, GustSampler, GustSchedule
from .integrator import MIN_AIRCRAFT_LAG
from .model import (AIRCRAFT_LAG, CABLE_LENGTH_RANGE, DEFAULT_PARAMS, GROUND_HEIGHT, INITIAL_STATE, MIN_ALTITUDE, SPEED_RANGE,
                    TARGET_POSITION, CableParams, tip_position)
from .observation import (FEATURE_START, OBSERVATION_HIGH, OBSERVATION_LOW, OBSERVATION_MODES, OBSERVATION_NAMES,
                          observation_from_state)
from .reward import RewardWeights
from .turbulence import TurbulenceRealization, sample_turbulence, turbulence_knot_spacing, turbulence_spec
from .validation import real_number, real_pair

GUST_MODES = ("random", "paper", "none")

#: Default ranges of the optional randomizations (each a ``(low, high)`` pair).
TARGET_RANGES = {"x": (1500.0, 2500.0)}
INITIAL_STATE_RANGES = {"speed": (55.0, 75.0), "length": (400.0, 600.0), "theta": (-0.1, 0.1)}
PHYSICS_RANGES = {"payload_mass_scale": (0.8, 1.2), "drag_scale": (0.8, 1.2), "air_density_scale": (0.9, 1.1)}

RESET_OPTIONS = ("initial_state", "target", "gusts")

#: Seconds of turbulence beyond the time limit (the last step's stages reach past it).
TURBULENCE_MARGIN = 1.0

#: The reward's ``speed_bonus`` when a ``max_touchdown_speed`` is set and the bonus is not given.
DELIVERY_SPEED_BONUS = 10.0


#: Where each randomized quantity may lie at all (the model's operational limits).
RANGE_LIMITS = {
    "randomize_target": {"x": (-20000.0, 20000.0)},
    "randomize_initial_state": {"speed": SPEED_RANGE, "length": CABLE_LENGTH_RANGE, "theta": (-1.5, 1.5)},
    "randomize_physics": {key: (1e-3, 1e3) for key in PHYSICS_RANGES},
}


def _ranges(name: str, value: Any, defaults: Mapping[str, tuple[float, float]]) -> dict | None:
    """``False``/``None`` -> off, ``True`` -> the defaults, a dict -> the defaults updated (each range checked)."""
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
        low, high = RANGE_LIMITS[name][key]
        ranges[key] = real_pair(pair, f"{name}[{key!r}]", minimum=low, maximum=high)
    return ranges


def _known_fields(name: str, values: Mapping, cls) -> dict:
    """``values`` if every key is a field of the dataclass ``cls``, else ``ValueError`` listing the allowed ones."""
    allowed = [field.name for field in dataclasses.fields(cls)]
    unknown = sorted(set(values) - set(allowed))
    if unknown:
        raise ValueError(f"{name} has unknown keys {unknown}; allowed: {allowed}")
    return dict(values)


def _turbulence_choice(value):
    """One turbulence choice, checked: None (or ``"none"``), a level or a dict, at the default start (each
    episode's parameters come from its own start)."""
    if value == "none":
        return None
    if isinstance(value, Mapping):
        value = dict(value)
    turbulence_spec(value, INITIAL_STATE[1] - GROUND_HEIGHT, float(np.hypot(*INITIAL_STATE[5:7])))
    return value


def turbulence_choices(config: "EnvConfig") -> tuple:
    """The turbulence an episode of ``config`` may draw: its ``turbulence`` as a tuple of choices."""
    return config.turbulence if isinstance(config.turbulence, tuple) else (config.turbulence,)


def _aircraft_lag(value) -> tuple[float, float]:
    """The env's ``aircraft_lag``: per axis 0 (the instant push) or from MIN_AIRCRAFT_LAG s (what the RK4 steps
    resolve) to 1e4 s."""
    lags = real_pair(value, "aircraft_lag (s, along x and y; 0: the instant push)", minimum=0.0, maximum=1e4,
                     ordered=False)
    short = [lag for lag in lags if 0.0 < lag < MIN_AIRCRAFT_LAG]
    if short:
        raise ValueError(f"aircraft_lag must be 0 (the instant push) or at least {MIN_AIRCRAFT_LAG:g} s per axis "
                         f"(a shorter lag's transient falls inside one RK4 step), got {value!r}")
    return lags


def check_initial_state(state, target, params: CableParams, links: int = 2) -> np.ndarray:
    """A reset's initial state (``2 links + 6`` SI values: 10 for two links), or ``ValueError`` naming what is
    outside the model's envelope.

    The upper link within ``CABLE_LENGTH_RANGE``, the aircraft at least ``MIN_ALTITUDE`` above
    the ground and its speed within ``SPEED_RANGE``, the tip above the ground, and the
    observation of it (with ``target``) inside the observation space.
    """
    state = np.asarray(state, dtype=float)
    dim = 2 * links + 6
    if state.shape != (dim,) or not np.all(np.isfinite(state)):
        order = "docs/model.md's state" if links == 2 else "towcable_env.chain.chain_state_names' order"
        raise ValueError(f"options['initial_state'] must be {dim} finite numbers for cable_links={links} ({order}), "
                         f"got {state!r}")
    length, speed_x, speed_y = links + 2, links + 3, links + 4  # 4, 5, 6 for two links
    low, high = CABLE_LENGTH_RANGE
    if not low <= state[length] <= high:
        raise ValueError(f"options['initial_state']: the upper link (entry {length}) must be within [{low:g}, "
                         f"{high:g}] m, got {state[length]!r}")
    if state[1] - GROUND_HEIGHT < MIN_ALTITUDE:
        raise ValueError(f"options['initial_state']: the aircraft (entry 1, y = {state[1]:g} m) must fly at least "
                         f"{MIN_ALTITUDE:g} m above the ground at y = {GROUND_HEIGHT:g} m")
    speed = math.hypot(state[speed_x], state[speed_y])
    if not SPEED_RANGE[0] <= speed <= SPEED_RANGE[1]:
        raise ValueError(f"options['initial_state']: the aircraft's speed (entries {speed_x}-{speed_y}) must be "
                         f"within [{SPEED_RANGE[0]:g}, {SPEED_RANGE[1]:g}] m/s, got {speed:g}")
    tip = tip_position(state, params) if links == 2 else chain_tip_position(state, links, params)
    if tip[1] <= GROUND_HEIGHT:
        raise ValueError("options['initial_state']: the tip must start above the ground")
    observation = observation_from_state(state, 0.0, target, params)[:FEATURE_START]
    outside = np.flatnonzero((observation < OBSERVATION_LOW[:FEATURE_START]) | (observation > OBSERVATION_HIGH[:FEATURE_START]))
    if outside.size:
        names = [OBSERVATION_NAMES[i] for i in outside]
        raise ValueError(f"options['initial_state'] (with the target) is outside the observation space in {names}: "
                         f"bounds {OBSERVATION_LOW[outside].tolist()} to {OBSERVATION_HIGH[outside].tolist()}, "
                         f"got {observation[outside].tolist()}")
    return state


def check_target(target) -> np.ndarray:
    """A reset's target ``(x, y)``: finite and on the ground (``y = GROUND_HEIGHT``)."""
    target = np.asarray(target, dtype=float)
    if target.shape != (2,) or not np.all(np.isfinite(target)):
        raise ValueError(f"options['target'] must be 2 finite numbers (x, y) in m, got {target!r}")
    if abs(target[1] - GROUND_HEIGHT) > 1e-6:
        raise ValueError(f"options['target'] must lie on the ground, y = {GROUND_HEIGHT:g} m, got y = {target[1]:g}")
    return target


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
    max_touchdown_speed: float | None = None
    # None, a level or a dict (towcable_env.turbulence.turbulence_spec), or a tuple of those: one drawn per episode
    turbulence: Any = None
    aircraft_lag: tuple[float, float] = AIRCRAFT_LAG  # s, x and y: how the aircraft follows the wind
    cable_links: int = 2  # rigid links of the cable (towcable_env.chain): 2 is the two-link model
    observation: str = "standard"  # or "full": every link's angle and rate appended

    @property
    def initial_state(self) -> np.ndarray:
        """The default start in this cable's state (``2 cable_links + 6``): every link hanging vertically."""
        if self.cable_links == 2:
            return INITIAL_STATE.copy()
        return chain_state_from_two_link(INITIAL_STATE, self.cable_links)

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> "EnvConfig":
        allowed = ("gusts", "gust_shape", "gust_sampler", "capture_radius", "randomize_target",
                   "randomize_initial_state", "randomize_physics", "params", "control_period", "time_limit",
                   "max_touchdown_speed", "turbulence", "aircraft_lag", "cable_links", "observation",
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
            sampler = GustSampler(**_known_fields("gust_sampler", sampler, GustSampler))
        elif not isinstance(sampler, GustSampler):
            raise ValueError(f"gust_sampler must be a GustSampler or a dict of its fields, got {sampler!r}")
        if "gust_shape" in kwargs:
            sampler = dataclasses.replace(sampler, shape=kwargs["gust_shape"])
        capture_radius = real_number(kwargs.get("capture_radius", 5.0), "capture_radius (m)", above=0.0)
        control_period = real_number(kwargs.get("control_period", 0.1), "control_period (s)", minimum=0.005,
                                     maximum=1.0)
        time_limit = real_number(kwargs.get("time_limit", 60.0), "time_limit (s, at least control_period)",
                                 minimum=control_period, maximum=600.0)
        params = kwargs.get("params", DEFAULT_PARAMS)
        if isinstance(params, Mapping):
            params = CableParams(**_known_fields("params", params, CableParams))
        elif not isinstance(params, CableParams):
            raise ValueError(f"params must be a CableParams or a dict of its fields, got {params!r}")
        max_touchdown_speed = kwargs.get("max_touchdown_speed")
        if max_touchdown_speed is not None:
            max_touchdown_speed = real_number(max_touchdown_speed, "max_touchdown_speed (m/s, or None: no limit)",
                                              above=0.0)
        weights = {k: kwargs[k] for k in RewardWeights.__dataclass_fields__ if k in kwargs}
        if max_touchdown_speed is not None:  # a delivery grades its touchdown speed unless told otherwise
            weights.setdefault("speed_bonus", DELIVERY_SPEED_BONUS)
        weights = RewardWeights(**weights)
        cable_links = check_env_links(kwargs.get("cable_links", 2))
        observation = kwargs.get("observation", "standard")
        if observation not in OBSERVATION_MODES:
            raise ValueError(f"observation must be one of {OBSERVATION_MODES} (full: every link's angle and rate "
                             f"appended), got {observation!r}")
        turbulence = kwargs.get("turbulence")
        if isinstance(turbulence, (list, tuple)):
            if not turbulence:
                raise ValueError("turbulence as a list of choices (one drawn per episode) must hold at least one, "
                                 "got []")
            turbulence = tuple(_turbulence_choice(choice) for choice in turbulence)
        else:
            turbulence = _turbulence_choice(turbulence)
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
            max_touchdown_speed=max_touchdown_speed,
            turbulence=turbulence,
            aircraft_lag=_aircraft_lag(kwargs.get("aircraft_lag", AIRCRAFT_LAG)),
            cable_links=cable_links,
            observation=observation,
        )

    @property
    def gust_slots(self) -> int:
        """How many gusts one episode may hold."""
        return max(4, self.gust_sampler.count_range[1])


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One episode, as it was drawn at reset: everything that makes it what it is.

    ``initial_state`` (SI, at time 0: 10 in docs/model.md's order for two links, ``2 N + 6`` in
    :func:`towcable_env.chain.chain_state_names`' order for ``N`` links), ``target`` (x, y) in m
    on the ground, ``gusts`` the episode's whole :class:`~towcable_env.gusts.GustSchedule`,
    ``params`` its :class:`~towcable_env.model.CableParams` (randomized physics included),
    ``turbulence`` its :class:`~towcable_env.turbulence.TurbulenceRealization` (None without); the
    aircraft's lags to the wind are ``gusts.aircraft_lag`` (the turbulence's are the same).
    Public as ``env.unwrapped.scenario`` and ``envs.scenarios[i]``: what a baseline that
    knows the future (``baselines.clairvoyant``) needs, and what a learner never sees.
    """

    initial_state: np.ndarray
    target: np.ndarray
    gusts: GustSchedule
    params: CableParams
    turbulence: TurbulenceRealization | None = None
    turbulence_level: Any = None  # what was drawn of the env's turbulence (None: calm air)

    def wind_and_rate(self, time: float) -> np.ndarray:
        """``(wx, wy, a_x, a_y)`` at ``time`` (s): the wind the env's ``info["wind"]`` reports (gusts plus
        turbulence, m/s) and the acceleration it gives the aircraft (m/s^2) through ``gusts.aircraft_lag``.
        The present only: what a controller that senses the air perfectly knows (``baselines.mpc``'s oracle)."""
        time = float(time)
        value = np.concatenate([self.gusts.wind(time), self.gusts.aircraft_acceleration(time)])
        if self.turbulence is not None:
            value += self.turbulence.wind_and_rate(time)
        return value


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


def sample_scenario(rng: np.random.Generator, config: EnvConfig, options: Mapping | None = None) -> Scenario:
    """Draw one episode's scenario; ``options`` (reset's) fix any of its parts exactly.

    Draws, in this order and only where enabled and not fixed by ``options``: the
    gusts (``gusts="random"``), the target's ``x``, the initial speed, upper-link
    length and two link angles (the upper link's, and one for every lower link: the same
    draws whatever ``cable_links``), the physical-parameter scales, the turbulence level
    (where ``turbulence`` is a tuple of choices: one, uniformly) and the turbulence
    (its parameters at the start's altitude and airspeed, knots to the time limit).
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
    gusts = dataclasses.replace(gusts, aircraft_lag=config.aircraft_lag)  # the env's aircraft, whoever gave the gusts

    if "target" in options:
        target = check_target(options["target"])
    elif config.randomize_target:
        target = np.array([rng.uniform(*config.randomize_target["x"]), GROUND_HEIGHT])
    else:
        target = TARGET_POSITION.copy()

    links = config.cable_links
    if "initial_state" in options:
        initial_state = check_initial_state(options["initial_state"], target, config.params, links)
    else:
        initial_state = INITIAL_STATE.copy()
        if config.randomize_initial_state:
            ranges = config.randomize_initial_state
            initial_state[5] = rng.uniform(*ranges["speed"])
            initial_state[4] = rng.uniform(*ranges["length"])
            initial_state[2:4] = rng.uniform(*ranges["theta"], size=2)
        if links > 2:  # the lower links straight, at the lower link's angle
            initial_state = chain_state_from_two_link(initial_state, links)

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
    level = config.turbulence
    if isinstance(level, tuple):
        level = level[int(rng.integers(len(level)))]
    turbulence = None
    parameters = turbulence_spec(level, initial_state[1] - GROUND_HEIGHT,
                                 float(np.hypot(initial_state[links + 3], initial_state[links + 4])))
    if parameters is not None:
        turbulence = sample_turbulence(rng, parameters, config.time_limit + TURBULENCE_MARGIN,
                                       turbulence_knot_spacing(level), config.aircraft_lag)
    return Scenario(initial_state, target, gusts, params, turbulence, level)
