"""The checks of the pseudospectral solver's arguments, and the problem a start solves.

Every bad argument of :func:`baselines.pseudospectral.solve_rendezvous` and
:class:`baselines.rendezvous_problem.RendezvousProblem` is a ``ValueError`` naming it and
what is allowed; :func:`validated_start_problem` turns valid ones into a
:class:`StartProblem`, what each start of the multi-start solves.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from baselines.solution import RendezvousSolution
from baselines.solver_defaults import DEFAULT_MAX_TOUCHDOWN_SPEED, DEFAULT_SAFETY_MARGIN
from baselines.transcription import CONSTRAINT_SETS, FINAL_TIME_RANGE, TOUCHDOWNS
from towcable_env import model
from towcable_env.gusts import GustSchedule
from towcable_env.validation import real_number

__all__ = ["StartProblem", "validated_common_arguments", "touchdown_speed_bound", "validated_start_problem"]


@dataclasses.dataclass(frozen=True)
class StartProblem:
    """Everything a start needs; picklable, so that it can go to a worker process."""

    node_counts: tuple
    constraints: str
    target: tuple
    initial_state: tuple
    params: model.CableParams
    ipopt_options: tuple  # (key, value) pairs, user options over the defaults
    safety_margin: float = DEFAULT_SAFETY_MARGIN
    initial_time: float = 0.0
    wind: GustSchedule | None = None
    guess: RendezvousSolution | None = None
    touchdown: str = "fly-through"
    max_touchdown_speed: float | None = None  # the bound the NLP gets: the limit minus the margin


def validated_common_arguments(constraints, target, initial_state, params, ipopt_options, safety_margin,
                               initial_time, guess):
    """The arguments every solve takes, checked: ``(constraints, target, initial_state, params, ipopt_options)``
    with the target and initial state as float arrays, ``params=None`` as the model's defaults and
    ``ipopt_options=None`` as no options."""
    if constraints not in CONSTRAINT_SETS:
        raise ValueError(f"constraints must be one of {CONSTRAINT_SETS}, got {constraints!r}")
    target = np.asarray(target, dtype=float)
    if target.shape != (2,) or not np.all(np.isfinite(target)):
        raise ValueError(f"target must be a finite (x, y) pair in m, got {target!r}")
    initial_state = np.asarray(initial_state, dtype=float)
    if initial_state.shape != (model.STATE_DIM,) or not np.all(np.isfinite(initial_state)):
        raise ValueError(f"initial_state must be 10 finite numbers (docs/model.md's state), got {initial_state!r}")
    if params is None:
        params = model.DEFAULT_PARAMS
    elif not isinstance(params, model.CableParams):
        raise ValueError(f"params must be a towcable_env.model.CableParams or None, got {params!r}")
    if ipopt_options is None:
        ipopt_options = {}
    elif not isinstance(ipopt_options, dict) or not all(isinstance(k, str) for k in ipopt_options):
        raise ValueError(f"ipopt_options must be a dict of IPOPT option names to values, got {ipopt_options!r}")
    real_number(safety_margin, "safety_margin (m)", minimum=0.0)
    real_number(initial_time, "initial_time (s)", minimum=0.0)
    if guess is not None and not isinstance(guess, RendezvousSolution):
        raise ValueError(f"guess must be a RendezvousSolution (a previous plan) or None, got {type(guess).__name__}")
    return constraints, target, initial_state, params, ipopt_options


def touchdown_speed_bound(touchdown, max_touchdown_speed, speed_margin) -> float | None:
    """The NLP's bound on the tip's speed at t_f (m/s; inf: unbounded), or None for the paper's fly-through."""
    if touchdown not in TOUCHDOWNS:
        raise ValueError(f"touchdown must be one of {TOUCHDOWNS}, got {touchdown!r}")
    if touchdown == "fly-through":
        if max_touchdown_speed is not None:
            raise ValueError(f"max_touchdown_speed applies to touchdown='soft' only, got {max_touchdown_speed!r} "
                             "with touchdown='fly-through'")
        return None
    if max_touchdown_speed is None:
        max_touchdown_speed = DEFAULT_MAX_TOUCHDOWN_SPEED
    if isinstance(max_touchdown_speed, (int, float)) and max_touchdown_speed == math.inf:
        return math.inf  # the rates free, the speed too: the environment's own ending
    limit = real_number(max_touchdown_speed, "max_touchdown_speed (m/s, or math.inf)", above=0.0)
    margin = real_number(speed_margin, "speed_margin (m/s)", minimum=0.0)
    if margin >= limit:
        raise ValueError(f"speed_margin must be below max_touchdown_speed ({limit:g} m/s), got {margin!r}")
    return limit - margin


def validated_start_problem(node_counts, constraints, target, initial_state, final_time_guesses, params, processes,
                            progress, ipopt_options, safety_margin, initial_time, wind, guess,
                            touchdown="fly-through", max_touchdown_speed=None, speed_margin=0.0):
    """:func:`~baselines.pseudospectral.solve_rendezvous`'s arguments, checked: the :class:`StartProblem`
    every start solves and the final-time guesses (s) to start from (the first alone with a ``guess``)."""
    try:
        counts = tuple(node_counts)
    except TypeError:
        counts = None
    if (not counts or any(isinstance(c, bool) or not isinstance(c, (int, np.integer)) or c < 3 for c in counts)
            or any(b <= a for a, b in zip(counts, counts[1:]))):
        raise ValueError(f"node_counts must be a non-empty increasing sequence of integers >= 3, got {node_counts!r}")
    constraints, target, initial_state, params, ipopt_options = validated_common_arguments(
        constraints, target, initial_state, params, ipopt_options, safety_margin, initial_time, guess)
    try:
        guesses = tuple(float(g) for g in final_time_guesses)
    except (TypeError, ValueError):
        guesses = ()
    low, high = FINAL_TIME_RANGE
    if not guesses or not all(math.isfinite(g) and low <= g <= high for g in guesses):
        raise ValueError(f"final_time_guesses must be a non-empty sequence of seconds in [{low:g}, {high:g}], got "
                         f"{final_time_guesses!r}")
    if processes is not None and (isinstance(processes, bool) or not isinstance(processes, int) or processes < 1):
        raise ValueError(f"processes must be None or an integer >= 1, got {processes!r}")
    if not isinstance(progress, bool):
        raise ValueError(f"progress must be True or False, got {progress!r}")
    if wind is not None and not isinstance(wind, GustSchedule):
        raise ValueError(f"wind must be a towcable_env.gusts.GustSchedule or None, got {type(wind).__name__}")
    if wind is not None and not wind.gusts:
        wind = None  # calm air: the paper's one-segment mesh
    problem = StartProblem(
        node_counts=tuple(int(c) for c in counts), constraints=constraints, target=tuple(target.tolist()),
        initial_state=tuple(initial_state.tolist()), params=params,
        ipopt_options=tuple(sorted(ipopt_options.items())), safety_margin=float(safety_margin),
        initial_time=float(initial_time), wind=wind, guess=guess, touchdown=touchdown,
        max_touchdown_speed=touchdown_speed_bound(touchdown, max_touchdown_speed, speed_margin),
    )
    return problem, (guesses[0],) if guess is not None else guesses
