"""Optima solved once per problem and kept: in memory per process, and on disk as ``.npz``.

The nominal optimum (calm air) of an episode's own start and target is what the
trackers follow and what the receding-horizon controller and the clairvoyant optimum
start from; solving it takes 1-8 s, so every process keeps the ones it solved, and a
directory keeps them across processes (``TOWCABLE_CACHE_DIR``, else
``$XDG_CACHE_HOME/towcable`` or ``~/.cache/towcable``; ``optima/`` inside).

A file is named by its key (:func:`solve_key`): the SHA-256 of every input of the solve.
That is each start's arguments of :func:`~baselines.pseudospectral.solve_rendezvous`
with its defaults filled in (the continuation's node counts, the final-time guesses, the
constraints, initial state and time, target, parameters, wind (a turbulence realization by
the SHA-256 of its knots with their shape, spacing and lags, :meth:`~baselines.known_wind.KnownWind.key_fields`),
touchdown, speed limit
and margin, safety margin and IPOPT options; a start warm from another kept optimum
enters by that optimum's key), whether the first success or the cheapest start is kept,
the solver's own settings (:func:`~baselines.solver_defaults.solver_settings`: IPOPT's
options per stage, the mesh rules), :data:`CACHE_FORMAT_VERSION`, and a fingerprint of
the code that solves (:func:`code_fingerprint`: the files of :data:`SOLVER_MODULES` and
CasADi's version), so that a changed model or transcription is a miss, not a stale
hit. Not in it: how many processes solve the starts and whether a progress bar shows
(the same starts give the same best).

Files are written atomically (:func:`towcable_env.files.write_atomically`: a temporary
file in the same directory, then ``os.replace``) and read with ``allow_pickle=False``;
one that cannot be read is a miss with a warning, solved again and rewritten.
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib
import inspect
import json
import warnings
from pathlib import Path

import casadi
import numpy as np

from baselines.known_wind import KnownWind
from baselines.nlp_solve import SolverError
from baselines.pseudospectral import solve_rendezvous
from baselines.solution import RendezvousSolution
from baselines.solver_defaults import DEFAULT_MAX_TOUCHDOWN_SPEED, DEFAULT_SAFETY_MARGIN, solver_settings
from towcable_env import model
from towcable_env.files import cache_root, write_atomically

__all__ = ["CACHE_FORMAT_VERSION", "SOLVER_MODULES", "cache_directory", "code_fingerprint", "solution_key",
           "solve_key", "cached_solution", "store_solution", "best_of_starts", "kept_optimum", "nominal_key",
           "nominal_optimum"]

#: The version of the keys and files: raised when either changes meaning, so that older files are misses.
CACHE_FORMAT_VERSION = 2
#: The modules whose code runs in a solve (a module the solver comes to use belongs here).
SOLVER_MODULES = ("towcable_env.model", "towcable_env.gusts", "towcable_env.turbulence", "towcable_env.jit",
                  "baselines.lgl", "baselines.known_wind",
                  "baselines.transcription", "baselines.pseudospectral", "baselines.solution",
                  "baselines.solver_defaults", "baselines.solve_validation", "baselines.transcription_cache",
                  "baselines.nlp_solve", "baselines.worker_processes")
# solve_rendezvous's arguments that say how to solve, not what: left out of a key.
_HOW_NOT_WHAT = ("processes", "progress")

#: Final-time guesses (s) of a nominal solve: the first alone usually suffices, the rest if it fails.
NOMINAL_GUESSES = ((35.0,), (25.0, 30.0, 40.0, 45.0))
NOMINAL_NODE_COUNTS = (30, 50, 70, 90)
#: A soft touchdown's final-time guesses (s), all solved: its local optima lie far apart (J 4.22 and 4.35 at 5 m/s).
SOFT_GUESSES = (25.0, 30.0, 35.0, 40.0, 45.0)

_MEMORY: dict[str, RendezvousSolution] = {}


def cache_directory() -> Path:
    """Where optima are kept on disk (created on first write): ``optima/`` in :func:`towcable_env.files.cache_root`."""
    return cache_root() / "optima"


@functools.cache
def code_fingerprint() -> str:
    """The SHA-256 of the files of :data:`SOLVER_MODULES` (as loaded in this process) and of CasADi's
    version (it brings IPOPT and MUMPS)."""
    digest = hashlib.sha256(casadi.__version__.encode())
    for name in SOLVER_MODULES:
        digest.update(name.encode())
        digest.update(Path(importlib.import_module(name).__file__).read_bytes())
    return digest.hexdigest()[:16]


def _plain(value):
    """``value`` as JSON values: floats with all their digits (``repr``), dataclasses as their fields."""
    if isinstance(value, RendezvousSolution):
        raise ValueError("a solution enters a key by its own key (a str), not by its values")
    if isinstance(value, KnownWind):  # its realization by the SHA-256 of its knots, with their spacing and lags
        return _plain({"known_wind": value.key_fields()})
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _plain(dataclasses.asdict(value))
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, (int, np.integer)):
        return int(value)
    if value is None or isinstance(value, str):
        return value
    raise ValueError(f"a key holds numbers, strings, arrays, dicts and dataclasses, got {type(value).__name__}")


def solution_key(kind: str, **fields) -> str:
    """A stable name for a solution: the SHA-256 of ``kind``, the JSON of ``fields``,
    :data:`CACHE_FORMAT_VERSION` and :func:`code_fingerprint`.

    Arrays and floats enter with all their digits (``repr`` of each float), parameter
    sets and gust schedules as their dataclass fields.
    """
    text = json.dumps({"kind": kind, "format": CACHE_FORMAT_VERSION, "code": code_fingerprint(),
                       "fields": _plain(fields)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def solve_key(kind: str, attempts, *, stop_at_first: bool = False, **common) -> str:
    """The key of :func:`best_of_starts` ``(attempts, stop_at_first=stop_at_first, **common)``.

    Each start enters as every argument :func:`~baselines.pseudospectral.solve_rendezvous`
    would see (``common``, the attempt's, the function's defaults), less ``processes`` and
    ``progress``; a warm start's ``guess`` as the key of the optimum it starts from (a str,
    :func:`kept_optimum` resolves it); with the solver's settings
    (:func:`~baselines.solver_defaults.solver_settings`).
    """
    parameters = inspect.signature(solve_rendezvous).parameters
    defaults = {name: parameter.default for name, parameter in parameters.items() if name not in _HOW_NOT_WHAT}
    starts = []
    for attempt in attempts:
        arguments = {**common, **attempt}
        unknown = sorted(set(arguments) - set(parameters))
        if unknown:
            raise ValueError(f"{unknown} are not arguments of solve_rendezvous")
        start = {**defaults, **{name: value for name, value in arguments.items() if name not in _HOW_NOT_WHAT}}
        if start["guess"] is not None and not isinstance(start["guess"], str):
            raise ValueError(f"a start's guess enters a key as the key (a str) of the kept optimum it starts from, "
                             f"got {type(start['guess']).__name__}")
        starts.append(start)
    return solution_key(kind, starts=starts, stop_at_first=bool(stop_at_first), solver=solver_settings())


def cached_solution(key: str) -> RendezvousSolution | None:
    """The solution stored under ``key`` (this process's, else the disk's), or None (also, with a
    ``RuntimeWarning`` naming the file and why, for a file that cannot be read as a solution)."""
    if key in _MEMORY:
        return _MEMORY[key]
    path = cache_directory() / f"{key}.npz"
    if not path.exists():
        return None
    try:
        solution = RendezvousSolution.load(path)
    except (OSError, ValueError) as error:  # truncated, another program's, unreadable: solve it again
        warnings.warn(f"the kept optimum {path} cannot be used ({error}); it is solved again and rewritten",
                      RuntimeWarning, stacklevel=2)
        return None
    _MEMORY[key] = solution
    return solution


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


def kept_optimum(kind: str, attempts, *, stop_at_first: bool = False, guesses: dict | None = None,
                 cache: bool = True, **common) -> RendezvousSolution:
    """:func:`best_of_starts` ``(attempts, stop_at_first=stop_at_first, **common)``, solved once and kept
    under its :func:`solve_key`.

    A start warm from another kept optimum names it by its key (``guess=key``); ``guesses``
    maps each such key to a function that returns that optimum, called on a miss only.
    ``cache=False``: solved, neither looked up nor kept.
    """
    attempts = [dict(attempt) for attempt in attempts]
    key = solve_key(kind, attempts, stop_at_first=stop_at_first, **common) if cache else None
    if cache:
        solution = cached_solution(key)
        if solution is not None:
            return solution
    guesses, found = guesses or {}, {}
    for attempt in attempts:
        name = attempt.get("guess")
        if isinstance(name, str):
            if name not in guesses:
                raise ValueError(f"a start's guess names the optimum {name!r}, which guesses ({sorted(guesses)}) "
                                 "does not give")
            if name not in found:
                found[name] = guesses[name]()
            attempt["guess"] = found[name]
    solution = best_of_starts(attempts, stop_at_first=stop_at_first, **common)
    if cache:
        store_solution(key, solution)
    return solution


def _nominal_starts(initial_state, target, params, safety_margin, touchdown, max_touchdown_speed, processes):
    """How :func:`nominal_optimum` solves: its attempts, ``stop_at_first``, the optima its warm starts
    name (key -> function) and the arguments common to the attempts."""
    params = model.DEFAULT_PARAMS if params is None else params
    initial_state = np.asarray(initial_state, dtype=float)
    target = np.asarray(target, dtype=float)
    default = np.array_equal(initial_state, model.INITIAL_STATE) and np.array_equal(target, model.TARGET_POSITION)
    if touchdown == "soft" and max_touchdown_speed is None:
        max_touchdown_speed = DEFAULT_MAX_TOUCHDOWN_SPEED
    common = dict(initial_state=initial_state, target=target, params=params, progress=False,
                  safety_margin=float(safety_margin), touchdown=touchdown, max_touchdown_speed=max_touchdown_speed)
    if touchdown == "soft":
        return ([dict(node_counts=NOMINAL_NODE_COUNTS, final_time_guesses=SOFT_GUESSES, processes=processes)],
                False, {}, common)
    if default:
        return ([dict(node_counts=NOMINAL_NODE_COUNTS, final_time_guesses=guesses) for guesses in NOMINAL_GUESSES],
                True, {}, common)
    neighbour = nominal_key(params=params, safety_margin=safety_margin)
    attempts = [dict(node_counts=(NOMINAL_NODE_COUNTS[-1],), guess=neighbour),
                dict(node_counts=NOMINAL_NODE_COUNTS, guess=neighbour),
                dict(node_counts=NOMINAL_NODE_COUNTS, final_time_guesses=NOMINAL_GUESSES[0])]
    guesses = {neighbour: functools.partial(nominal_optimum, params=params, safety_margin=safety_margin)}
    return attempts, False, guesses, common


def nominal_key(initial_state=model.INITIAL_STATE, target=model.TARGET_POSITION,
                params: model.CableParams | None = None, safety_margin: float = DEFAULT_SAFETY_MARGIN, *,
                touchdown: str = "fly-through", max_touchdown_speed: float | None = None) -> str:
    """The key :func:`nominal_optimum` keeps this optimum under (nothing is solved)."""
    attempts, stop_at_first, _, common = _nominal_starts(initial_state, target, params, safety_margin, touchdown,
                                                         max_touchdown_speed, None)
    return solve_key("nominal", attempts, stop_at_first=stop_at_first, **common)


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
    attempts, stop_at_first, guesses, common = _nominal_starts(initial_state, target, params, safety_margin,
                                                               touchdown, max_touchdown_speed, processes)
    return kept_optimum("nominal", attempts, stop_at_first=stop_at_first, guesses=guesses, **common)
