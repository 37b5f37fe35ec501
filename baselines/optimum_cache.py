"""Optima solved once per scenario and kept: in memory per process, and on disk as ``.npz``.

The nominal optimum (calm air) of an episode's own start and target is what the
trackers follow and what the receding-horizon controller and the clairvoyant optimum
start from; solving it takes 1-8 s, so every process keeps the ones it solved, and a
directory keeps them across processes (``TOWCABLE_CACHE_DIR``, else
``$XDG_CACHE_HOME/towcable`` or ``~/.cache/towcable``; ``optima/`` inside). A file is
named by the SHA-256 of everything that determines the solution, written atomically
(:func:`towcable_env.files.write_atomically`), and read with ``allow_pickle=False``.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import warnings
from pathlib import Path

import numpy as np

from baselines.pseudospectral import (
    DEFAULT_MAX_TOUCHDOWN_SPEED,
    DEFAULT_SAFETY_MARGIN,
    DEFAULT_SPEED_MARGIN,
    RendezvousSolution,
    SolverError,
    solve_rendezvous,
)
from towcable_env import model
from towcable_env.files import cache_root, write_atomically

__all__ = ["cache_directory", "solution_key", "cached_solution", "store_solution", "best_of_starts", "nominal_optimum"]

#: Final-time guesses (s) of a nominal solve: the first alone usually suffices, the rest if it fails.
NOMINAL_GUESSES = ((35.0,), (25.0, 30.0, 40.0, 45.0))
NOMINAL_NODE_COUNTS = (30, 50, 70, 90)
#: A soft touchdown's final-time guesses (s), all solved: its local optima lie far apart (J 4.22 and 4.35 at 5 m/s).
SOFT_GUESSES = (25.0, 30.0, 35.0, 40.0, 45.0)

_MEMORY: dict[str, RendezvousSolution] = {}


def cache_directory() -> Path:
    """Where optima are kept on disk (created on first write): ``optima/`` in :func:`towcable_env.files.cache_root`."""
    return cache_root() / "optima"


def solution_key(kind: str, **fields) -> str:
    """A stable name for a solution: the SHA-256 of ``kind`` and the JSON of ``fields``.

    Arrays and floats enter with all their digits (``repr`` of each float), parameter
    sets and gust schedules as their dataclass fields.
    """

    def plain(value):
        if dataclasses.is_dataclass(value):
            return plain(dataclasses.asdict(value))
        if isinstance(value, dict):
            return {str(k): plain(v) for k, v in sorted(value.items())}
        if isinstance(value, (list, tuple, np.ndarray)):
            return [plain(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
        if isinstance(value, (float, np.floating)):
            return repr(float(value))
        if isinstance(value, (np.integer,)):
            return int(value)
        return value

    text = json.dumps({"kind": kind, **plain(fields)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def cached_solution(key: str) -> RendezvousSolution | None:
    """The solution stored under ``key`` (this process's, else the disk's), or None."""
    if key in _MEMORY:
        return _MEMORY[key]
    path = cache_directory() / f"{key}.npz"
    if path.exists():
        solution = RendezvousSolution.load(path)
        _MEMORY[key] = solution
        return solution
    return None


def store_solution(key: str, solution: RendezvousSolution) -> None:
    """Keep ``solution`` under ``key``, in memory and on disk (atomically; an unwritable disk is skipped)."""
    _MEMORY[key] = solution
    try:
        write_atomically(cache_directory() / f"{key}.npz", solution.save)
    except OSError as error:  # a read-only cache only costs a re-solve in the next process: say so, go on
        warnings.warn(f"cannot keep an optimum in {cache_directory()} ({error}); set TOWCABLE_CACHE_DIR to a "
                      "writable directory", RuntimeWarning, stacklevel=2)


def best_of_starts(attempts, *, stop_at_first: bool = False, **common) -> RendezvousSolution:
    """The cheapest of :func:`~baselines.pseudospectral.solve_rendezvous` over ``attempts`` (each a dict of
    its arguments, over ``common``); with ``stop_at_first``, the first that succeeds. Raises the last
    :class:`~baselines.pseudospectral.SolverError` when every attempt fails."""
    found, error = [], None
    for attempt in attempts:
        try:
            found.append(solve_rendezvous(**common, **attempt))
        except SolverError as failure:
            error = failure
            continue
        if stop_at_first:
            break
    if not found:
        raise error
    return min(found, key=lambda candidate: candidate.cost)


def nominal_optimum(initial_state=model.INITIAL_STATE, target=model.TARGET_POSITION,
                    params: model.CableParams | None = None,
                    safety_margin: float = DEFAULT_SAFETY_MARGIN, *, touchdown: str = "fly-through",
                    max_touchdown_speed: float | None = None, processes: int | None = None) -> RendezvousSolution:
    """The calm-air optimum from ``initial_state`` (at 0 s) to ``target``, solved once and kept.

    The default start and target: continuation N = 30 -> 90 from a 35 s guess (the shipped
    optimum), from 25, 30, 40, 45 s if that fails. Any other start: the best of three starts,
    N = 90 warm from the default optimum, the continuation warm from it, and the 35 s
    zero-control continuation. A cold start alone lands in poor local optima for some
    starts (seed 2026 of the random starts: J 3.252, the upper link reeled in to its 10 m
    bound, against 3.061 from the default optimum).

    ``touchdown="soft"`` (with ``max_touchdown_speed``, m/s; default 5, ``math.inf``: the
    rates free and the speed too) is the delivery of docs/model.md: its local optima differ
    from the fly-through's, so it is solved from the five final-time guesses 25-45 s, cold
    (``processes`` solve them side by side). Raises
    :class:`~baselines.pseudospectral.SolverError` if every start fails.
    """
    params = model.DEFAULT_PARAMS if params is None else params
    initial_state = np.asarray(initial_state, dtype=float)
    target = np.asarray(target, dtype=float)
    default = np.array_equal(initial_state, model.INITIAL_STATE) and np.array_equal(target, model.TARGET_POSITION)
    soft = touchdown == "soft"
    if soft and max_touchdown_speed is None:
        max_touchdown_speed = DEFAULT_MAX_TOUCHDOWN_SPEED
    # The ending's arguments, none for the paper's (so that its keys and calls stay as they were).
    ending = ({} if touchdown == "fly-through" and max_touchdown_speed is None
              else dict(touchdown=touchdown, max_touchdown_speed=max_touchdown_speed))
    key = solution_key("nominal", initial_state=initial_state, target=target, params=params,
                       safety_margin=float(safety_margin), node_counts=NOMINAL_NODE_COUNTS,
                       method="cold" if default or soft else "best of three",
                       **({**ending, "speed_margin": DEFAULT_SPEED_MARGIN} if ending else {}))
    solution = cached_solution(key)
    if solution is not None:
        return solution
    common = dict(initial_state=initial_state, target=target, params=params, progress=False,
                  safety_margin=float(safety_margin), **ending)
    if soft:
        attempts = [dict(node_counts=NOMINAL_NODE_COUNTS, final_time_guesses=SOFT_GUESSES, processes=processes)]
    elif default:
        attempts = [dict(node_counts=NOMINAL_NODE_COUNTS, final_time_guesses=guesses) for guesses in NOMINAL_GUESSES]
    else:
        neighbour = nominal_optimum(params=params, safety_margin=safety_margin)
        attempts = [dict(node_counts=(NOMINAL_NODE_COUNTS[-1],), guess=neighbour),
                    dict(node_counts=NOMINAL_NODE_COUNTS, guess=neighbour),
                    dict(node_counts=NOMINAL_NODE_COUNTS, final_time_guesses=NOMINAL_GUESSES[0])]
    solution = best_of_starts(attempts, stop_at_first=default, **common)
    store_solution(key, solution)
    return solution
