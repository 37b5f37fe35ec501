"""The rendezvous optimum by the Legendre-Gauss-Lobatto pseudospectral method.

The optimal-control problem of ``docs/model.md`` ("The rendezvous scenario"),
transcribed as the paper did (Sgarioto and Trivailo, IFAC 2005; the NLP in
:mod:`baselines.transcription`): states and controls at the N+1 LGL nodes, the
dynamics collocated with the LGL differentiation matrix, the cost integrated by LGL
quadrature, a free final time, mesh continuation N = 30 -> 50 -> 70 -> 90 and several
final-time guesses.

Beyond the paper's one problem, any start: an initial state at an ``initial_time``
(solution times are absolute, so a plan solved mid-flight replays from there), any
target, a known ``wind`` (the mesh split at the gusts' edges) and a ``guess`` (a
previous solution, shifted onto the new mesh, solved with IPOPT's warm-start options).
:class:`RendezvousProblem` is one NLP built once and re-solved for new starts, what a
receding-horizon controller needs.

    >>> solution = solve_rendezvous()                      # doctest: +SKIP
    >>> solution.final_time, solution.cost, solution.verify()["max_error_percent"]
"""
from __future__ import annotations

import collections
import concurrent.futures
import dataclasses
import functools
import math
import multiprocessing
import os
import time
from collections.abc import Sequence
from typing import Any

import casadi
import numpy as np
import threadpoolctl
from scipy.integrate import solve_ivp
from tqdm.auto import tqdm

from baselines.solution import RendezvousSolution
from baselines.transcription import (
    CABLE_LENGTH_RANGE,
    CONSTRAINT_SETS,
    FINAL_TIME_RANGE,
    MIN_ALTITUDE,
    MIN_CABLE_LENGTH_PAPER,
    PULL_OUT_ACCELERATION,
    SPEED_RANGE,
    TOUCHDOWNS,
    free_fractions,
    Transcription,
    WindLayout,
    nondimensional_dynamics,
    transcribe,
)
from towcable_env import model
from towcable_env.delivery_env import DELIVERY_SPEED_LIMIT
from towcable_env.gusts import GustSchedule
from towcable_env.validation import integer, real_number

__all__ = ["SolverError", "RendezvousSolution", "RendezvousProblem", "solve_rendezvous", "CONSTRAINT_SETS",
           "nondimensional_dynamics", "solver_settings", "worker_initializer"]

# Re-exported for the users of this module's names (the transcription defines them).
_ = (CABLE_LENGTH_RANGE, MIN_ALTITUDE, MIN_CABLE_LENGTH_PAPER, PULL_OUT_ACCELERATION, SPEED_RANGE)

# The optimum rides the pull-out bound at t_f, and the environment checks it exactly at
# touchdown: a solution on the bound to IPOPT's tolerance (99.99998 m) replayed there
# (0.1 s holds, gusts) fails the check half the time. The aircraft's bounds are
# tightened by this much (m) unless solve_rendezvous is told otherwise.
DEFAULT_SAFETY_MARGIN = 1.0
# A segment of a wind-split mesh gets nodes in proportion to its share of the flight,
# but at least this many: on the paper's gusts 10 or 14 nodes in the first 2.5 s (the hanging
# cable's fast start) end in other, worse optima (J 3.173, 2.991); 20 and more agree to 1e-10.
MIN_SEGMENT_NODES = 20
# A re-solve's soft mesh (RendezvousProblem) gives each part of the free segment at least
# this many nodes: warm from a plan, 6 per part re-solved the 5 m/s optimum from 10-50 s
# in 0.15-0.3 s, within 0.008 % on re-integration (20 per part: 1.4-4 s).
MIN_RESOLVE_PART_NODES = 6
# How often a wind-split mesh is re-split when the optimum's final time moves past a gust edge.
MAX_RESPLITS = 4

# A soft touchdown's speed bound is tightened by this much (m/s) unless told otherwise:
# the optimum rides it, and the environment checks the limit exactly at the crossing.
DEFAULT_SPEED_MARGIN = 0.5
# The delivery's limit (m/s) when touchdown="soft" is asked without one: CableDelivery-v0's.
DEFAULT_MAX_TOUCHDOWN_SPEED = DELIVERY_SPEED_LIMIT

SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
# The thread-count variables a worker process sets (worker_initializer).
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

# IPOPT, every stage: quiet, MUMPS with approximate minimum degree ordering
# (measured 2.7x faster per factorization than MUMPS' automatic choice on the
# nearly dense N = 90 KKT system), exact Hessian.
BASE_IPOPT_OPTIONS = {
    "print_level": 0,
    "sb": "yes",
    "linear_solver": "mumps",
    "mumps_pivot_order": 0,
    "hessian_approximation": "exact",
    "tol": 1e-8,
    "max_iter": 300,  # successful stages took at most ~100; a failing one then retries
}
# Stages after the first (and any solve from a guess) start near the optimum: a small
# initial barrier and no push away from the bounds keep IPOPT there (6 iterations at
# N = 90 instead of 66). Without them a primal guess alone saves little.
WARM_IPOPT_OPTIONS = {
    "warm_start_init_point": "yes",
    "mu_init": 1e-5,
    "warm_start_bound_push": 1e-9,
    "warm_start_bound_frac": 1e-9,
    "warm_start_slack_bound_push": 1e-9,
    "warm_start_slack_bound_frac": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
}
# A first stage that fails is retried with the adaptive barrier update; over final-
# time guesses 25..45 s it solved every start where the monotone update ran out of
# iterations (it is not the default: from some guesses it ends in worse optima).
FIRST_STAGE_FALLBACK = {"mu_strategy": "adaptive"}


def solver_settings() -> dict:
    """This module's settings that shape every solve beyond its arguments (IPOPT's options per stage,
    the mesh rules, the default speed limit), as they are now: what a kept optimum's key must hold
    (:func:`baselines.optimum_cache.solve_key`)."""
    return {"base_ipopt_options": BASE_IPOPT_OPTIONS, "warm_ipopt_options": WARM_IPOPT_OPTIONS,
            "first_stage_fallback": FIRST_STAGE_FALLBACK, "success_statuses": SUCCESS_STATUSES,
            "min_segment_nodes": MIN_SEGMENT_NODES, "max_resplits": MAX_RESPLITS,
            "default_max_touchdown_speed": DEFAULT_MAX_TOUCHDOWN_SPEED,
            "free_fractions": {touchdown: free_fractions(touchdown) for touchdown in TOUCHDOWNS}}


class SolverError(RuntimeError):
    """IPOPT did not solve a stage (or no start solved the problem).

    ``status`` is IPOPT's return status string, ``stage`` the node count N of the
    stage that failed, ``starts`` the record of every start when all of them failed.
    """

    def __init__(self, message: str, *, status: str, stage: int | None = None, starts: list | None = None):
        super().__init__(message)
        self.status = status
        self.stage = stage
        self.starts = starts or []



# ---------------------------------------------------------------------------
# Built NLPs, per process, with the seconds each took to build: a multi-start and a
# receding-horizon controller reuse them (target and initial state are only bounds).

_TRANSCRIPTIONS: collections.OrderedDict = collections.OrderedDict()
_TRANSCRIPTION_CACHE_SIZE = 64  # wind-split meshes are built per gust schedule


def _transcription(segment_node_counts, constraints, params, ipopt_options, wind=None,
                   touchdown="fly-through") -> tuple[Transcription, float]:
    """The NLP on these segments and the time its build took (when it was built)."""
    key = (tuple(segment_node_counts), constraints, params, repr(sorted(ipopt_options.items())), wind, touchdown)
    if key in _TRANSCRIPTIONS:
        _TRANSCRIPTIONS.move_to_end(key)
    else:
        start = time.perf_counter()
        transcription = transcribe(segment_node_counts, constraints, params, ipopt_options, wind, touchdown)
        _TRANSCRIPTIONS[key] = transcription, time.perf_counter() - start
        while len(_TRANSCRIPTIONS) > _TRANSCRIPTION_CACHE_SIZE:
            _TRANSCRIPTIONS.popitem(last=False)
    return _TRANSCRIPTIONS[key]


def _segment_node_counts(layout: WindLayout | None, node_count: int, duration: float,
                         touchdown: str = "fly-through", minimum: int = MIN_SEGMENT_NODES) -> tuple:
    """``node_count`` shared among the segments in proportion to their durations (at least
    ``minimum`` each where there is more than one): those of ``layout`` and the parts
    of the free one."""
    fractions = free_fractions(touchdown)
    if (layout is None or not layout.edges) and len(fractions) == 1:
        return (node_count,)
    start = 0.0 if layout is None else layout.initial_time
    edges = [] if layout is None else list(layout.edges)
    bounds = [start, *edges]
    end = max(start + duration, bounds[-1] + 1.0)
    lengths = [*np.diff(bounds), *(fraction * (end - bounds[-1]) for fraction in fractions)]
    total = sum(lengths)
    return tuple(max(minimum, int(round(node_count * length / total))) for length in lengths)


# ---------------------------------------------------------------------------
# One NLP, solved from any start


def _zero_control_guess(times, initial_time, initial_state, params, wind):
    """The paper's initial guess: the dynamics under zero control (in the known wind), sampled at ``times``."""

    def rhs(t, state):
        if wind is None:
            return model.state_derivative(state, np.zeros(3), params=params)
        return model.state_derivative(state, np.zeros(3), wind.wind(t), wind.aircraft_acceleration(t), params=params)

    # In a wind, steps short enough not to jump a gust.
    distinct, where = np.unique(times, return_inverse=True)  # segment edges appear twice
    result = solve_ivp(rhs, (initial_time, times[-1]), initial_state, t_eval=distinct, rtol=1e-8,
                       atol=1e-8 * model.STATE_SCALE, max_step=np.inf if wind is None else 0.5)
    if not result.success:
        raise RuntimeError(f"initial guess integration failed: {result.message}")
    return result.y.T[where] / model.STATE_SCALE, np.zeros((times.size, 3))


def _guess_on(transcription: Transcription, initial_time: float, initial_state, guess, duration: float, wind):
    """The starting point ``z0`` on ``transcription``'s nodes for a flight of ``duration`` s: ``guess``
    (a solution) evaluated at the new node times, or, without one, the zero-control flight."""
    times = initial_time + transcription.local_times(duration)
    if guess is None:
        states_nd, controls_nd = _zero_control_guess(times, initial_time, initial_state, transcription.params, wind)
    else:
        states_nd = guess.state_at(times) / model.STATE_SCALE
        controls_nd = guess.control_at(times) / model.ACCELERATION_SCALE
        states_nd[0] = np.asarray(initial_state) / model.STATE_SCALE
    return transcription.pack(states_nd, controls_nd, duration / model.TIME_SCALE)


def _solve_stage(transcription, bounds, z0):
    start = time.perf_counter()
    result = transcription.solver(x0=z0, **bounds)
    stats = transcription.solver.stats()
    return result, stats, time.perf_counter() - start


def _solution_from(transcription: Transcription, result, *, initial_time, initial_state, target, stages, starts,
                   wind, max_touchdown_speed=None) -> RendezvousSolution:
    """The SI solution of a solved stage."""
    states_nd, controls_nd, duration_nd = transcription.unpack(result["x"])
    cost_time, cost_effort = transcription.costs(controls_nd, duration_nd)
    duration = duration_nd * model.TIME_SCALE
    return RendezvousSolution(
        nodes=transcription.nodes.copy(),
        times=initial_time + transcription.local_times(duration),
        states=states_nd * model.STATE_SCALE,
        controls=controls_nd * model.ACCELERATION_SCALE,
        final_time=initial_time + duration,
        cost=float(result["f"]),
        cost_time=cost_time,
        cost_effort=cost_effort,
        stages=stages,
        starts=starts,
        constraints=transcription.constraints,
        target=np.array(target, dtype=float),
        initial_state=np.array(initial_state, dtype=float),
        params=transcription.params,
        initial_time=float(initial_time),
        segment_starts=transcription.segment_starts,
        wind=wind,
        touchdown=transcription.touchdown,
        max_touchdown_speed=max_touchdown_speed,
    )


def _guess_duration(guess, initial_time: float, final_time_guess: float) -> float:
    """The time to go (s) to start from: the guess's own, or ``final_time_guess``; at least 1 s."""
    duration = final_time_guess if guess is None else guess.final_time - initial_time
    return max(float(duration), FINAL_TIME_RANGE[0])


@dataclasses.dataclass(frozen=True)
class _Problem:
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


def _stage(problem: _Problem, node_count: int, start_from, duration: float, first: bool):
    """Solve one mesh from ``start_from`` (a solution, or None: zero control), re-splitting a
    wind mesh until the optimum's final time leaves its gust edges where they were."""
    user = dict(problem.ipopt_options)
    cold = first and start_from is None
    options = {**BASE_IPOPT_OPTIONS, **({} if cold else WARM_IPOPT_OPTIONS), **user}
    record = {"node_count": node_count, "status": None, "iterations": 0, "build_time": 0.0, "solve_time": 0.0}
    for _ in range(MAX_RESPLITS + 1):
        layout = None
        if problem.wind is not None:
            layout = WindLayout.of(problem.wind, problem.initial_time, problem.initial_time + duration)
        counts = _segment_node_counts(layout, node_count, duration, problem.touchdown)
        transcription, build_time = _transcription(counts, problem.constraints, problem.params, options, layout,
                                                   problem.touchdown)
        bounds = transcription.bounds(problem.initial_state, problem.target, problem.safety_margin,
                                      problem.max_touchdown_speed)
        duration = max(duration, sum(transcription.fixed_durations) + 0.5)
        z0 = _guess_on(transcription, problem.initial_time, problem.initial_state, start_from, duration, problem.wind)
        result, stats, solve_time = _solve_stage(transcription, bounds, z0)
        status = stats["return_status"]
        record.update(iterations=record["iterations"] + int(stats["iter_count"]),
                      build_time=record["build_time"] + build_time, solve_time=record["solve_time"] + solve_time)
        if status not in SUCCESS_STATUSES:
            # One retry from the same guess: a cold start with the adaptive barrier
            # update, a warm one that went astray as IPOPT starts by default.
            fallback = {**BASE_IPOPT_OPTIONS, **(FIRST_STAGE_FALLBACK if cold else {}), **user}
            transcription, extra_build = _transcription(counts, problem.constraints, problem.params, fallback, layout,
                                                        problem.touchdown)
            result, stats, extra_solve = _solve_stage(transcription, bounds, z0)
            record.update(first_status=status, iterations=record["iterations"] + int(stats["iter_count"]),
                          build_time=record["build_time"] + extra_build,
                          solve_time=record["solve_time"] + extra_solve)
            status = stats["return_status"]
        record["status"] = status
        if status not in SUCCESS_STATUSES:
            raise SolverError(f"IPOPT failed at N={node_count}: {status}", status=status, stage=node_count)
        solution = _solution_from(transcription, result, initial_time=problem.initial_time,
                                  initial_state=problem.initial_state, target=problem.target, stages=[], starts=[],
                                  wind=problem.wind, max_touchdown_speed=problem.max_touchdown_speed)
        if layout is None or layout.matches(problem.wind, solution.final_time):
            if layout is not None:
                record["segment_node_counts"] = list(counts)
            return solution, record
        start_from, duration = solution, solution.final_time - problem.initial_time
    raise SolverError(f"the optimum's final time kept crossing gust edges at N={node_count} "
                      f"({MAX_RESPLITS} re-splits)", status="Mesh_Not_Settled", stage=node_count)


def _continuation(problem: _Problem, final_time_guess: float, on_stage=None):
    """Solve on each mesh in turn, the first from the guess (or zero control), each later one
    from the previous optimum. Returns the last solution and the stage records; raises
    :class:`SolverError` if a stage fails."""
    stages, solution = [], problem.guess
    duration = _guess_duration(problem.guess, problem.initial_time, final_time_guess)
    for index, node_count in enumerate(problem.node_counts):
        try:
            solution, record = _stage(problem, node_count, solution, duration, first=index == 0)
        except SolverError as error:
            raise SolverError(f"{error} (final-time guess {final_time_guess} s)", status=error.status,
                              stage=error.stage) from None
        stages.append(record)
        if on_stage is not None:
            on_stage()
        duration = solution.final_time - problem.initial_time
    return solution, stages


def _run_start(problem: _Problem, final_time_guess: float, on_stage=None) -> dict:
    """One start; a failure is recorded, not raised (the multi-start decides)."""
    record = {"final_time_guess": _guess_duration(problem.guess, problem.initial_time, final_time_guess),
              "from_guess": problem.guess is not None}
    started = time.perf_counter()
    try:
        solution, stages = _continuation(problem, final_time_guess, on_stage)
    except SolverError as error:
        record.update(success=False, status=error.status, stage=error.stage,
                      final_time=None, cost=None, wall_time=time.perf_counter() - started)
        return {"record": record, "solution": None}
    record.update(success=True, status=stages[-1]["status"], stage=None, final_time=solution.final_time,
                  cost=solution.cost, wall_time=time.perf_counter() - started)
    solution.stages = stages
    return {"record": record, "solution": solution}


class _CasadiOpenBLASController(threadpoolctl.OpenBLASController):
    """CasADi's own OpenBLAS (IPOPT's MUMPS calls it), which threadpoolctl does not know by its file name."""

    filename_prefixes = ("libcasadi-tp-openblas",)


@functools.cache
def _register_casadi_blas() -> None:
    threadpoolctl.register(_CasadiOpenBLASController)  # once: a second registration would list it twice


def worker_initializer() -> None:
    """A solver worker process's start: one thread in every BLAS and OpenMP runtime, so that each worker
    takes one core.

    NumPy's and SciPy's OpenBLAS were loaded (and read their variables) when this module was
    imported, so setting ``OPENBLAS_NUM_THREADS`` now would limit neither: threadpoolctl sets
    the running libraries' pools. IPOPT's plugin, with CasADi's OpenBLAS, is loaded first, so
    that it is among them. The variables are set too, for libraries loaded later and for the
    worker's own children.
    """
    for name in THREAD_VARIABLES:
        os.environ[name] = "1"
    casadi.load_nlpsol("ipopt")
    _register_casadi_blas()
    threadpoolctl.threadpool_limits(1)


# ---------------------------------------------------------------------------
# The public entry points


def _validated_common(constraints, target, initial_state, params, ipopt_options, safety_margin, initial_time, guess):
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


def _touchdown_bound(touchdown, max_touchdown_speed, speed_margin) -> float | None:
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


def _validated(node_counts, constraints, target, initial_state, final_time_guesses, params, processes, progress,
               ipopt_options, safety_margin, initial_time, wind, guess, touchdown="fly-through",
               max_touchdown_speed=None, speed_margin=0.0):
    try:
        counts = tuple(node_counts)
    except TypeError:
        counts = None
    if (not counts or any(isinstance(c, bool) or not isinstance(c, (int, np.integer)) or c < 3 for c in counts)
            or any(b <= a for a, b in zip(counts, counts[1:]))):
        raise ValueError(f"node_counts must be a non-empty increasing sequence of integers >= 3, got {node_counts!r}")
    constraints, target, initial_state, params, ipopt_options = _validated_common(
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
    problem = _Problem(
        node_counts=tuple(int(c) for c in counts), constraints=constraints, target=tuple(target.tolist()),
        initial_state=tuple(initial_state.tolist()), params=params,
        ipopt_options=tuple(sorted(ipopt_options.items())), safety_margin=float(safety_margin),
        initial_time=float(initial_time), wind=wind, guess=guess, touchdown=touchdown,
        max_touchdown_speed=_touchdown_bound(touchdown, max_touchdown_speed, speed_margin),
    )
    return problem, (guesses[0],) if guess is not None else guesses


def solve_rendezvous(
    *,
    node_counts: Sequence[int] = (30, 50, 70, 90),
    constraints: str = "operational",
    target=model.TARGET_POSITION,
    initial_state=model.INITIAL_STATE,
    final_time_guesses: Sequence[float] = (25.0, 30.0, 35.0, 40.0, 45.0),
    params: model.CableParams | None = None,
    processes: int | None = None,
    progress: bool = True,
    ipopt_options: dict[str, Any] | None = None,
    safety_margin: float = DEFAULT_SAFETY_MARGIN,
    initial_time: float = 0.0,
    wind: GustSchedule | None = None,
    guess: RendezvousSolution | None = None,
    touchdown: str = "fly-through",
    max_touchdown_speed: float | None = None,
    speed_margin: float = DEFAULT_SPEED_MARGIN,
) -> RendezvousSolution:
    """Solve the rendezvous problem (docs/model.md) by LGL pseudospectral collocation.

    For each final-time guess (s, the time to go): the dynamics under zero control
    give the first guess at ``node_counts[0]`` nodes, and each later mesh starts from
    the previous optimum. The best successful start is returned; every start is
    recorded in ``solution.starts``.

    ``constraints="operational"`` (default) adds docs/model.md's operational
    constraints to the paper's control bounds; ``"paper"`` is the paper's bare
    problem. ``processes`` > 1 runs the starts in that many worker processes
    (``spawn``ed: a script calling this needs the ``if __name__ == "__main__":``
    guard). The default, None, runs them here one after another: on the shared
    2-core development machine two workers were no faster (multi-start 20.5 s in
    one process, 19.1 to 23.1 s in two; two continuations run at once each took
    twice as long), see ``benchmarks/bench_pseudospectral.py``. ``ipopt_options`` (names without
    the ``ipopt.`` prefix) override the defaults of every stage. ``safety_margin``
    (m, default 1) raises the operational altitude and pull-out floors above
    docs/model.md's 100 m, so that the optimum, which rides the pull-out bound, still
    meets the environment's exact check when replayed; 0 gives docs/model.md's problem.

    ``initial_time`` (s): the clock at ``initial_state`` (a flight already under way);
    the solution's times are absolute. ``wind``: a gust schedule known in advance; the
    mesh is split into LGL segments at the gusts' onsets and ends inside the flight,
    N shared among them by duration, states continuous across the edges (re-split and
    re-solved when the optimum's final time moves past an edge). ``guess``: a previous
    solution; it replaces the multi-start (``final_time_guesses`` is then not used), is
    evaluated at the new nodes (shifted to ``initial_time``) and solved with IPOPT's
    warm-start options.

    ``touchdown="soft"`` (a delivery, the paper's future work) replaces the paper's
    terminal rates (theta1d = theta2d = ld = 0) by a bound on the tip's ground-frame
    speed at t_f, ``max_touchdown_speed`` (m/s) less ``speed_margin`` (m/s, default 0.5:
    the bound is met by a replay in 0.1 s holds too); ``"fly-through"`` (default) is the
    paper's problem.

    Raises :class:`SolverError` if no start succeeds; ``ValueError`` for invalid
    arguments.
    """
    problem, guesses = _validated(node_counts, constraints, target, initial_state, final_time_guesses, params,
                                  processes, progress, ipopt_options, safety_margin, initial_time, wind, guess,
                                  touchdown, max_touchdown_speed, speed_margin)
    processes = 1 if processes is None else min(processes, len(guesses))
    bar = tqdm(total=len(guesses) * len(problem.node_counts), desc="rendezvous stages", disable=not progress)
    try:
        if processes == 1:
            outcomes = [_run_start(problem, g, on_stage=lambda: bar.update(1)) for g in guesses]
        else:
            context = multiprocessing.get_context("spawn")  # no fork of a threaded process
            with concurrent.futures.ProcessPoolExecutor(
                    max_workers=processes, mp_context=context, initializer=worker_initializer) as pool:
                futures = [pool.submit(_run_start, problem, g) for g in guesses]
                for future in concurrent.futures.as_completed(futures):
                    bar.update(len(problem.node_counts))
                outcomes = [future.result() for future in futures]
    finally:
        bar.close()

    starts = [outcome["record"] for outcome in outcomes]
    successful = [outcome["solution"] for outcome in outcomes if outcome["record"]["success"]]
    if not successful:
        statuses = ", ".join(f"{s['final_time_guess']:g} s: {s['status']} at N={s['stage']}" for s in starts)
        raise SolverError(f"no start solved the {problem.constraints} rendezvous problem ({statuses})",
                          status=starts[0]["status"], stage=starts[0]["stage"], starts=starts)
    best = min(successful, key=lambda solution: solution.cost)
    best.starts = starts
    return best


class RendezvousProblem:
    """One rendezvous NLP, built once, re-solved from any initial state, time and target.

    What a receding-horizon controller needs: the transcription at ``node_count``
    (one segment, no wind) is built at construction (``build_time``, s; a second
    solver with IPOPT's warm-start options is built at the first solve from a guess)
    and each :meth:`solve` only changes bounds and the starting point.

        >>> problem = RendezvousProblem(30)                                  # doctest: +SKIP
        >>> plan = problem.solve(state, initial_time=12.0, guess=previous)   # doctest: +SKIP
        >>> plan.stages[0]["iterations"], plan.stages[0]["solve_time"]       # doctest: +SKIP

    ``ipopt_options`` override the defaults (e.g. ``{"max_wall_time": 0.5}``: a solve
    that runs past it fails with status ``Maximum_WallTime_Exceeded``). ``touchdown``,
    ``max_touchdown_speed`` and ``speed_margin`` as :func:`solve_rendezvous`'s (a soft
    touchdown's mesh: the free segment in its parts, ``node_count`` shared among them,
    at least ``MIN_RESOLVE_PART_NODES`` each).
    """

    def __init__(self, node_count: int = 30, *, constraints: str = "operational",
                 params: model.CableParams | None = None, safety_margin: float = DEFAULT_SAFETY_MARGIN,
                 ipopt_options: dict[str, Any] | None = None, touchdown: str = "fly-through",
                 max_touchdown_speed: float | None = None, speed_margin: float = DEFAULT_SPEED_MARGIN):
        node_count = integer(node_count, "node_count", minimum=3)
        constraints, _, _, params, ipopt_options = _validated_common(
            constraints, model.TARGET_POSITION, model.INITIAL_STATE, params, ipopt_options, safety_margin, 0.0, None)
        self.speed_bound = _touchdown_bound(touchdown, max_touchdown_speed, speed_margin)
        self.touchdown = touchdown
        self.segment_node_counts = _segment_node_counts(None, int(node_count), 1.0, touchdown,
                                                        minimum=MIN_RESOLVE_PART_NODES)
        self.node_count = int(node_count)
        self.constraints = constraints
        self.params = params
        self.safety_margin = float(safety_margin)
        self.ipopt_options = dict(ipopt_options)
        _, self.build_time = self._transcription(warm=False)

    def _transcription(self, warm: bool) -> tuple[Transcription, float]:
        options = {**BASE_IPOPT_OPTIONS, **(WARM_IPOPT_OPTIONS if warm else {}), **self.ipopt_options}
        return _transcription(self.segment_node_counts, self.constraints, self.params, options,
                              touchdown=self.touchdown)

    def solve(self, initial_state, *, target=model.TARGET_POSITION, initial_time: float = 0.0,
              guess: RendezvousSolution | None = None, final_time_guess: float = 35.0) -> RendezvousSolution:
        """The optimum from ``initial_state`` at ``initial_time`` (s) to ``target``.

        From ``guess`` (a previous solution, e.g. the last plan: shifted onto this mesh,
        warm-start options) or, without one, from zero control for ``final_time_guess``
        s to go. One attempt, no fallback: a failure raises :class:`SolverError` (its
        ``status`` says why) and the caller decides. ``solution.stages[0]`` reports
        ``iterations``, ``solve_time`` (s, wall) and ``build_time`` (s, this NLP's).
        """
        _, target, initial_state, _, _ = _validated_common(
            self.constraints, target, initial_state, self.params, None, self.safety_margin, initial_time, guess)
        real_number(final_time_guess, "final_time_guess (s)", minimum=FINAL_TIME_RANGE[0], maximum=FINAL_TIME_RANGE[1])
        transcription, build_time = self._transcription(warm=guess is not None)
        duration = _guess_duration(guess, float(initial_time), final_time_guess)
        z0 = _guess_on(transcription, float(initial_time), initial_state, guess, duration, None)
        bounds = transcription.bounds(initial_state, target, self.safety_margin, self.speed_bound)
        result, stats, solve_time = _solve_stage(transcription, bounds, z0)
        status = stats["return_status"]
        record = {"node_count": self.node_count, "status": status, "iterations": int(stats["iter_count"]),
                  "build_time": build_time, "solve_time": solve_time}
        if status not in SUCCESS_STATUSES:
            raise SolverError(f"IPOPT failed at N={self.node_count} from t = {float(initial_time):g} s: {status}",
                              status=status, stage=self.node_count)
        return _solution_from(transcription, result, initial_time=float(initial_time), initial_state=initial_state,
                              target=target, stages=[record], starts=[], wind=None,
                              max_touchdown_speed=self.speed_bound)

    def __repr__(self) -> str:
        soft = "" if self.touchdown == "fly-through" else f", touchdown='soft', speed bound {self.speed_bound:g} m/s"
        return (f"RendezvousProblem(node_count={self.node_count}, constraints={self.constraints!r}, "
                f"safety_margin={self.safety_margin:g}{soft})")
