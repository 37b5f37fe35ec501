"""One built rendezvous NLP solved from a start: its starting point, IPOPT's run, the SI solution.

The starting point is a previous solution evaluated at the NLP's node times, or, without
one, the paper's initial guess (the flight under zero control); the solved point becomes a
:class:`~baselines.solution.RendezvousSolution`. :class:`SolverError` is what the solvers
raise when IPOPT fails (:func:`baselines.pseudospectral.solve_rendezvous`,
:class:`baselines.rendezvous_problem.RendezvousProblem`).
"""
from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from baselines.solution import RendezvousSolution
from baselines.transcription import FINAL_TIME_RANGE, Transcription
from towcable_env import model

__all__ = ["SolverError", "starting_point", "solve_transcription", "solution_from", "guess_duration"]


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


def starting_point(transcription: Transcription, initial_time: float, initial_state, guess, duration: float, wind):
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


def solve_transcription(transcription: Transcription, bounds: dict, z0, parameters=None):
    """IPOPT on ``transcription`` from ``z0`` within ``bounds`` (:meth:`Transcription.bounds`), a parametric
    NLP's ``parameters`` (:meth:`Transcription.parameters`): its result, its statistics (``return_status``,
    ``iter_count``, ...) and the solve's wall time (s)."""
    if transcription.parametric == (parameters is None):
        raise ValueError("a parametric NLP is solved with its parameters, another without: got "
                         f"parametric={transcription.parametric}, parameters={parameters!r}")
    extra = {} if parameters is None else {"p": parameters}
    start = time.perf_counter()
    result = transcription.solver(x0=z0, **bounds, **extra)
    stats = transcription.solver.stats()
    return result, stats, time.perf_counter() - start


def solution_from(transcription: Transcription, result, *, initial_time, initial_state, target, stages, starts,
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


def guess_duration(guess, initial_time: float, final_time_guess: float) -> float:
    """The time to go (s) to start from: the guess's own, or ``final_time_guess``; at least 1 s."""
    duration = final_time_guess if guess is None else guess.final_time - initial_time
    return max(float(duration), FINAL_TIME_RANGE[0])
