"""The rendezvous NLP built once and re-solved for new starts: what a receding-horizon controller needs.

:class:`RendezvousProblem` is one transcription (one segment, no wind) whose each
:meth:`~RendezvousProblem.solve` only changes the bounds (initial state, time, target) and
the starting point (:mod:`baselines.mpc`'s NMPC re-plans with it every few control steps).
"""
from __future__ import annotations

from typing import Any

from baselines.nlp_solve import SolverError, guess_duration, solution_from, solve_transcription, starting_point
from baselines.solution import RendezvousSolution
from baselines.solve_validation import touchdown_speed_bound, validated_common_arguments
from baselines.solver_defaults import (
    BASE_IPOPT_OPTIONS,
    DEFAULT_SAFETY_MARGIN,
    DEFAULT_SPEED_MARGIN,
    SUCCESS_STATUSES,
    WARM_IPOPT_OPTIONS,
)
from baselines.transcription import DEFAULT_TERMINAL_WEIGHTS, FINAL_TIME_RANGE, Transcription
from baselines.transcription_cache import cached_transcription, segment_node_counts
from towcable_env import model
from towcable_env.validation import integer, real_number

__all__ = ["RendezvousProblem", "MIN_RESOLVE_PART_NODES"]

# A re-solve's soft mesh (RendezvousProblem) gives each part of the free segment at least
# this many nodes: warm from a plan, 6 per part re-solved the 5 m/s optimum from 10-50 s
# in 0.15-0.3 s, within 0.008 % on re-integration (20 per part: 1.4-4 s).
MIN_RESOLVE_PART_NODES = 6


class RendezvousProblem:
    """One rendezvous NLP, built once, re-solved from any initial state, time and target.

    What a receding-horizon controller needs: the transcription at ``node_count``
    (one segment, no wind) is built at construction (``build_time``, s; a second
    solver with IPOPT's warm-start options is built at the first solve from a guess)
    and each :meth:`solve` only changes bounds and the starting point.

        >>> problem = RendezvousProblem(30)                                  # doctest: +SKIP
        >>> plan = problem.solve(state, initial_time=12.0, guess=previous)   # doctest: +SKIP
        >>> plan.stages[0]["iterations"], plan.stages[0]["solve_time"]       # doctest: +SKIP

    ``ipopt_options`` override the defaults (e.g. ``{"max_iter": 50}``: a solve
    that runs past it fails with status ``Maximum_Iterations_Exceeded``). ``touchdown``,
    ``max_touchdown_speed`` and ``speed_margin`` as :func:`~baselines.pseudospectral.solve_rendezvous`'s
    (a soft touchdown's mesh: the free segment in its parts, ``node_count`` shared among them,
    at least ``MIN_RESOLVE_PART_NODES`` each). ``parametric``: the NLP takes the payload-mass and
    drag scales, the wind now and the aircraft's lagged wind (held over the horizon, the aircraft pushed
    through ``aircraft_lag``) at each :meth:`solve` (:mod:`baselines.transcription`); ``terminal``:
    ``"hard"`` or ``"penalty"`` (parametric: the terminal conditions as ``terminal_weights``' penalty).
    """

    def __init__(self, node_count: int = 30, *, constraints: str = "operational",
                 params: model.CableParams | None = None, safety_margin: float = DEFAULT_SAFETY_MARGIN,
                 ipopt_options: dict[str, Any] | None = None, touchdown: str = "fly-through",
                 max_touchdown_speed: float | None = None, speed_margin: float = DEFAULT_SPEED_MARGIN,
                 parametric: bool = False, terminal: str = "hard", aircraft_lag=(0.0, 0.0),
                 terminal_weights=DEFAULT_TERMINAL_WEIGHTS):
        node_count = integer(node_count, "node_count", minimum=3)
        self.parametric_options = ({"parametric": True, "terminal": terminal, "aircraft_lag": tuple(aircraft_lag),
                                    "terminal_weights": tuple(terminal_weights)} if parametric else {})
        if not parametric and terminal != "hard":
            raise ValueError(f"terminal={terminal!r} needs parametric=True (the target is then a parameter)")
        self.parametric = bool(parametric)
        self.terminal = terminal
        constraints, _, _, params, ipopt_options = validated_common_arguments(
            constraints, model.TARGET_POSITION, model.INITIAL_STATE, params, ipopt_options, safety_margin, 0.0, None)
        self.speed_bound = touchdown_speed_bound(touchdown, max_touchdown_speed, speed_margin)
        self.touchdown = touchdown
        self.segment_node_counts = segment_node_counts(None, int(node_count), 1.0, touchdown,
                                                       minimum=MIN_RESOLVE_PART_NODES)
        self.node_count = int(node_count)
        self.constraints = constraints
        self.params = params
        self.safety_margin = float(safety_margin)
        self.ipopt_options = dict(ipopt_options)
        _, self.build_time = self._transcription(warm=False)

    def _transcription(self, warm: bool) -> tuple[Transcription, float]:
        options = {**BASE_IPOPT_OPTIONS, **(WARM_IPOPT_OPTIONS if warm else {}), **self.ipopt_options}
        return cached_transcription(self.segment_node_counts, self.constraints, self.params, options,
                                    touchdown=self.touchdown, **self.parametric_options)

    def solve(self, initial_state, *, target=model.TARGET_POSITION, initial_time: float = 0.0,
              guess: RendezvousSolution | None = None, final_time_guess: float = 35.0,
              payload_mass_scale: float = 1.0, drag_scale: float = 1.0, wind=(0.0, 0.0), aircraft_wind=(0.0, 0.0),
              safety_margin: float | None = None) -> RendezvousSolution:
        """The optimum from ``initial_state`` at ``initial_time`` (s) to ``target``.

        A parametric problem's model: the scales, the wind and the aircraft's lagged wind now (m/s, held over
        the horizon); ``safety_margin`` (m, default the problem's) of this solve's floors (a back-off).

        From ``guess`` (a previous solution, e.g. the last plan: shifted onto this mesh,
        warm-start options) or, without one, from zero control for ``final_time_guess``
        s to go. One attempt, no fallback: a failure raises :class:`SolverError` (its
        ``status`` says why) and the caller decides. ``solution.stages[0]`` reports
        ``iterations``, ``solve_time`` (s, wall) and ``build_time`` (s, this NLP's).
        """
        margin = self.safety_margin if safety_margin is None else real_number(safety_margin, "safety_margin (m)",
                                                                             minimum=0.0)
        _, target, initial_state, _, _ = validated_common_arguments(
            self.constraints, target, initial_state, self.params, None, margin, initial_time, guess)
        defaults = (payload_mass_scale, drag_scale, tuple(wind), tuple(aircraft_wind)) == (1.0, 1.0, (0.0, 0.0),
                                                                                             (0.0, 0.0))
        if not self.parametric and not defaults:
            raise ValueError("scales and wind are a parametric problem's (RendezvousProblem(parametric=True))")
        real_number(final_time_guess, "final_time_guess (s)", minimum=FINAL_TIME_RANGE[0], maximum=FINAL_TIME_RANGE[1])
        transcription, build_time = self._transcription(warm=guess is not None)
        duration = guess_duration(guess, float(initial_time), final_time_guess)
        z0 = starting_point(transcription, float(initial_time), initial_state, guess, duration, None)
        bounds = transcription.bounds(initial_state, target, margin, self.speed_bound)
        parameters = (transcription.parameters(target, payload_mass_scale, drag_scale, wind, aircraft_wind)
                      if self.parametric else None)
        result, stats, solve_time = solve_transcription(transcription, bounds, z0, parameters)
        status = stats["return_status"]
        record = {"node_count": self.node_count, "status": status, "iterations": int(stats["iter_count"]),
                  "build_time": build_time, "solve_time": solve_time}
        if status not in SUCCESS_STATUSES:
            raise SolverError(f"IPOPT failed at N={self.node_count} from t = {float(initial_time):g} s: {status}",
                              status=status, stage=self.node_count)
        return solution_from(transcription, result, initial_time=float(initial_time), initial_state=initial_state,
                             target=target, stages=[record], starts=[], wind=None,
                             max_touchdown_speed=self.speed_bound)

    def __repr__(self) -> str:
        soft = "" if self.touchdown == "fly-through" else f", touchdown='soft', speed bound {self.speed_bound:g} m/s"
        parametric = "".join(f", {k}={v!r}" for k, v in self.parametric_options.items())
        return (f"RendezvousProblem(node_count={self.node_count}, constraints={self.constraints!r}, "
                f"safety_margin={self.safety_margin:g}{soft}{parametric})")
