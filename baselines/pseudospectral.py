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

The parts, each in its module: the solver's settings (:mod:`baselines.solver_defaults`), the
argument checks (:mod:`baselines.solve_validation`), the meshes and their NLPs kept per process
(:mod:`baselines.transcription_cache`), one NLP solved from a start (:mod:`baselines.nlp_solve`),
the worker processes (:mod:`baselines.worker_processes`) and the re-solved problem
(:mod:`baselines.rendezvous_problem`); here the stages, the continuation and the multi-start.

    >>> solution = solve_rendezvous()                      # doctest: +SKIP
    >>> solution.final_time, solution.cost, solution.verify()["max_error_percent"]
"""
from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

from tqdm.auto import tqdm

from baselines.known_wind import KnownWind
from baselines.nlp_solve import SolverError, guess_duration, solution_from, solve_transcription, starting_point
from baselines.rendezvous_problem import RendezvousProblem
from baselines.solution import RendezvousSolution
from baselines.solve_validation import StartProblem, validated_start_problem
from baselines.solver_defaults import (
    BASE_IPOPT_OPTIONS,
    DEFAULT_MAX_TOUCHDOWN_SPEED,
    DEFAULT_SAFETY_MARGIN,
    DEFAULT_SPEED_MARGIN,
    FIRST_STAGE_FALLBACK,
    MAX_RESPLITS,
    SUCCESS_STATUSES,
    WARM_IPOPT_OPTIONS,
    solver_settings,
)
from baselines.transcription import (
    CABLE_LENGTH_RANGE,
    CONSTRAINT_SETS,
    MIN_ALTITUDE,
    MIN_CABLE_LENGTH_PAPER,
    PULL_OUT_ACCELERATION,
    SPEED_RANGE,
    WindLayout,
    nondimensional_dynamics,
)
from baselines.transcription_cache import cached_transcription, segment_node_counts
from baselines.worker_processes import run_in_worker_processes, worker_initializer
from towcable_env import model
from towcable_env.gusts import GustSchedule

__all__ = ["SolverError", "RendezvousSolution", "RendezvousProblem", "solve_rendezvous", "CONSTRAINT_SETS",
           "nondimensional_dynamics", "solver_settings", "worker_initializer", "DEFAULT_SAFETY_MARGIN",
           "DEFAULT_SPEED_MARGIN", "DEFAULT_MAX_TOUCHDOWN_SPEED"]

# Re-exported for the users of this module's names (the transcription defines them).
_ = (CABLE_LENGTH_RANGE, MIN_ALTITUDE, MIN_CABLE_LENGTH_PAPER, PULL_OUT_ACCELERATION, SPEED_RANGE)


# ---------------------------------------------------------------------------
# A start: the stages of the continuation, each re-split where the wind needs it


def _stage(problem: StartProblem, node_count: int, start_from, duration: float, first: bool):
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
        counts = segment_node_counts(layout, node_count, duration, problem.touchdown)
        transcription, build_time = cached_transcription(counts, problem.constraints, problem.params, options,
                                                         layout, problem.touchdown)
        bounds = transcription.bounds(problem.initial_state, problem.target, problem.safety_margin,
                                      problem.max_touchdown_speed)
        duration = max(duration, sum(transcription.fixed_durations) + 0.5)
        z0 = starting_point(transcription, problem.initial_time, problem.initial_state, start_from, duration,
                            problem.wind)
        result, stats, solve_time = solve_transcription(transcription, bounds, z0)
        status = stats["return_status"]
        record.update(iterations=record["iterations"] + int(stats["iter_count"]),
                      build_time=record["build_time"] + build_time, solve_time=record["solve_time"] + solve_time)
        if status not in SUCCESS_STATUSES:
            # One retry from the same guess: a cold start with the adaptive barrier
            # update, a warm one that went astray as IPOPT starts by default.
            fallback = {**BASE_IPOPT_OPTIONS, **(FIRST_STAGE_FALLBACK if cold else {}), **user}
            transcription, extra_build = cached_transcription(counts, problem.constraints, problem.params, fallback,
                                                              layout, problem.touchdown)
            result, stats, extra_solve = solve_transcription(transcription, bounds, z0)
            record.update(first_status=status, iterations=record["iterations"] + int(stats["iter_count"]),
                          build_time=record["build_time"] + extra_build,
                          solve_time=record["solve_time"] + extra_solve)
            status = stats["return_status"]
        record["status"] = status
        if status not in SUCCESS_STATUSES:
            raise SolverError(f"IPOPT failed at N={node_count}: {status}", status=status, stage=node_count)
        solution = solution_from(transcription, result, initial_time=problem.initial_time,
                                 initial_state=problem.initial_state, target=problem.target, stages=[], starts=[],
                                 wind=problem.wind, max_touchdown_speed=problem.max_touchdown_speed)
        if layout is None or layout.matches(problem.wind, solution.final_time):
            if layout is not None:
                record["segment_node_counts"] = list(counts)
            return solution, record
        start_from, duration = solution, solution.final_time - problem.initial_time
    raise SolverError(f"the optimum's final time kept crossing gust edges at N={node_count} "
                      f"({MAX_RESPLITS} re-splits)", status="Mesh_Not_Settled", stage=node_count)


def _continuation(problem: StartProblem, final_time_guess: float, on_stage=None):
    """Solve on each mesh in turn, the first from the guess (or zero control), each later one
    from the previous optimum. Returns the last solution and the stage records; raises
    :class:`SolverError` if a stage fails."""
    stages, solution = [], problem.guess
    duration = guess_duration(problem.guess, problem.initial_time, final_time_guess)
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


def _run_start(problem: StartProblem, final_time_guess: float, on_stage=None) -> dict:
    """One start; a failure is recorded, not raised (the multi-start decides)."""
    record = {"final_time_guess": guess_duration(problem.guess, problem.initial_time, final_time_guess),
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


# ---------------------------------------------------------------------------
# The public entry point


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
    wind: GustSchedule | KnownWind | None = None,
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
    re-solved when the optimum's final time moves past an edge). A
    :class:`~baselines.known_wind.KnownWind` adds a turbulence realization: the mesh is also
    split every ``wind.segment_spacing`` s (:class:`~baselines.transcription.WindLayout`). ``guess``: a previous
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
    turbulent = None
    if isinstance(wind, KnownWind):  # gusts and turbulence; without turbulence, its gusts alone
        turbulent, wind = (wind, None) if wind.turbulence is not None else (None, wind.gusts)
    problem, guesses = validated_start_problem(node_counts, constraints, target, initial_state, final_time_guesses,
                                               params, processes, progress, ipopt_options, safety_margin,
                                               initial_time, wind, guess, touchdown, max_touchdown_speed,
                                               speed_margin)
    if turbulent is not None:
        problem = dataclasses.replace(problem, wind=turbulent)
    processes = 1 if processes is None else min(processes, len(guesses))
    bar = tqdm(total=len(guesses) * len(problem.node_counts), desc="rendezvous stages", disable=not progress)
    try:
        if processes == 1:
            outcomes = [_run_start(problem, g, on_stage=lambda: bar.update(1)) for g in guesses]
        else:
            outcomes = run_in_worker_processes(_run_start, [(problem, g) for g in guesses], processes,
                                               on_done=lambda: bar.update(len(problem.node_counts)))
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
