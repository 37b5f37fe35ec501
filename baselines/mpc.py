"""Shrinking-horizon nonlinear MPC: the optimum re-solved from the observed state as the flight goes.

The paper closes: "The use of receding horizon control with a final state penalty term
in the cost function should reduce this error even further." :class:`NMPCPolicy`
re-solves the remaining rendezvous problem (the same LGL transcription as the optimum,
:class:`baselines.rendezvous_problem.RendezvousProblem`, at ``node_count`` nodes) every
``resolve_period`` seconds from the observed state, warm from the shifted previous plan,
and holds the plan's mean control over each control period
(:func:`baselines.policies.held_control`). The horizon shrinks: every plan ends at
touchdown. It knows nothing of the gusts ahead; it corrects for them as they show in
the state.

* **The first plan** is the calm-air optimum of the episode's own start and target
  (:func:`baselines.optimum_cache.nominal_optimum`: continuation N = 30 -> 90, solved
  once per start and kept on disk). Not a re-solve at ``node_count``: over the whole
  41-s flight N = 30 warm from that optimum ends in a worse local optimum (J 3.120
  against 2.981, touching down 1.1 s early and 5 m short); over the shrinking horizon
  later it does not. A controller first called mid-flight solves cold (final-time
  guesses 35, 25, 45 s to go).
* **A re-solve that fails** (IPOPT's status) **or runs past** ``max_iterations`` (IPOPT's
  ``max_iter``, default 50, about 0.5-1 s of one core here: a budget in iterations, not seconds, so that
  an episode is the same on any machine under any load) keeps the previous plan; both are counted
  (:meth:`NMPCPolicy.solve_statistics`). Within ``min_horizon`` of the plan's touchdown
  it stops re-solving (a plan needs at least 1 s to go) and flies the last plan out.

Acts on observations alone, one controller per running episode
(:class:`baselines.episodic.EpisodicPolicy`: SB3's recurrent ``predict`` convention).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from baselines.episodic import EpisodicPolicy
from baselines.nlp_solve import SolverError
from baselines.optimum_cache import nominal_optimum
from baselines.policies import held_control
from baselines.rendezvous_problem import RendezvousProblem
from baselines.scenario_policies import snap_to_default_start
from baselines.solution import RendezvousSolution
from baselines.solver_defaults import BUDGET_OPTION, DEFAULT_RESOLVE_ITERATIONS, DEFAULT_SAFETY_MARGIN, TIMEOUT_STATUS
from towcable_env.validation import integer, real_number

__all__ = ["NMPCPolicy", "NMPCController", "COLD_FINAL_TIME_GUESSES"]

#: Final-time guesses (s to go) of a first plan solved cold, tried in turn.
COLD_FINAL_TIME_GUESSES = (35.0, 25.0, 45.0)


@dataclasses.dataclass
class NMPCController:
    """One episode's controller: its current plan, its target and when it last solved (s)."""

    plan: RendezvousSolution
    target: np.ndarray
    last_solve_time: float
    failures: int = 0


class NMPCPolicy(EpisodicPolicy):
    """Shrinking-horizon NMPC on the rendezvous optimum.

    ``node_count`` (default 30) of each plan; ``resolve_period`` (s, default 1) between
    re-solves; ``max_iterations`` (default 50) of IPOPT a re-solve may take;
    ``safety_margin`` (m) of the plans' altitude and pull-out floors (as
    :func:`~baselines.pseudospectral.solve_rendezvous`'s); ``min_horizon`` (s, default
    0.5): no re-solve closer than this to the plan's touchdown; ``control_period``: the
    environment's (s). ``touchdown="soft"`` with ``max_touchdown_speed`` (m/s, default 5):
    the delivery of ``CableDelivery-v0``, every plan ending with the tip's speed bounded
    (:func:`~baselines.pseudospectral.solve_rendezvous`'s arguments). ``nominal``: a solved
    optimum to take as the first plan of every episode that starts from its initial state
    and target (else :func:`~baselines.optimum_cache.nominal_optimum` solves one), e.g. the
    shipped 5 m/s optimum, whose solve takes minutes; it must be an optimum of the plans' own
    problem (touchdown, speed bound, constraints, parameters), else ``ValueError``.
    """

    def __init__(self, node_count: int = 30, *, resolve_period: float = 1.0,
                 max_iterations: int = DEFAULT_RESOLVE_ITERATIONS,
                 safety_margin: float = DEFAULT_SAFETY_MARGIN, min_horizon: float = 0.5,
                 control_period: float = 0.1, touchdown: str = "fly-through",
                 max_touchdown_speed: float | None = None, nominal: RendezvousSolution | None = None):
        self.resolve_period = real_number(resolve_period, "resolve_period (s)", above=0.0)
        self.max_iterations = integer(max_iterations, "max_iterations", minimum=1)
        self.min_horizon = real_number(min_horizon, "min_horizon (s)", above=0.0)
        self.safety_margin = float(safety_margin)
        self.problem = RendezvousProblem(node_count, safety_margin=safety_margin,
                                         ipopt_options={BUDGET_OPTION: self.max_iterations}, touchdown=touchdown,
                                         max_touchdown_speed=max_touchdown_speed)
        self.touchdown = touchdown
        self.max_touchdown_speed = max_touchdown_speed
        if nominal is not None:
            if not isinstance(nominal, RendezvousSolution) or nominal.initial_time != 0.0:
                raise ValueError(f"nominal must be a RendezvousSolution from 0 s, got {nominal!r}")
            if nominal.touchdown != touchdown:
                raise ValueError(f"nominal is a {nominal.touchdown!r} optimum, this NMPC's touchdown is {touchdown!r}")
            # A solution keeps the bound it met: the limit less the speed margin, as this NMPC's plans do.
            if nominal.max_touchdown_speed != self.problem.speed_bound:
                raise ValueError(f"nominal was solved to a touchdown speed bound of {nominal.max_touchdown_speed!r} "
                                 f"m/s, this NMPC's plans to {self.problem.speed_bound!r} m/s (max_touchdown_speed="
                                 f"{max_touchdown_speed!r} less the speed margin)")
            for name, theirs, ours in (("constraints", nominal.constraints, self.problem.constraints),
                                       ("params", nominal.params, self.problem.params)):
                if theirs != ours:
                    raise ValueError(f"nominal's {name} are {theirs!r}, this NMPC's are {ours!r}")
        self.nominal = nominal
        super().__init__(control_period)

    def reset(self) -> None:
        """Forget every episode's controller and the solve statistics."""
        super().reset()
        self.solve_times: list[float] = []
        self.iterations: list[int] = []
        self.failed: list[str] = []  # IPOPT statuses of the re-solves that failed

    # -- the plans --------------------------------------------------------------

    def _first_plan(self, state, time, target) -> RendezvousSolution:
        """At an episode's start: the calm-air optimum of that start and target (continuation to
        N = 90, solved once and kept); later (a controller started mid-flight): one cold solve."""
        if time == 0.0:
            start, goal = snap_to_default_start(state, target)
            if (self.nominal is not None and np.array_equal(start, self.nominal.initial_state)
                    and np.array_equal(goal, self.nominal.target)):
                return self.nominal
            return nominal_optimum(start, goal, safety_margin=self.safety_margin, touchdown=self.touchdown,
                                   max_touchdown_speed=self.max_touchdown_speed)
        statuses = []
        for final_time_guess in COLD_FINAL_TIME_GUESSES:
            try:
                return self._solve(state, time, target, None, final_time_guess)
            except SolverError as error:
                statuses.append(error.status)
        raise SolverError(f"no first plan from t = {time:g} s (statuses {statuses})", status=statuses[-1])

    def _solve(self, state, time, target, guess, final_time_guess) -> RendezvousSolution:
        plan = self.problem.solve(state, target=target, initial_time=time, guess=guess,
                                  final_time_guess=final_time_guess)
        self.solve_times.append(plan.stages[0]["solve_time"])
        self.iterations.append(plan.stages[0]["iterations"])
        return plan

    def start(self, state, time, target) -> NMPCController:
        return NMPCController(self._first_plan(state, time, target), np.array(target, dtype=float), time)

    def act(self, controller: NMPCController, state, time, target) -> np.ndarray:
        due = time >= controller.last_solve_time + self.resolve_period - 1e-9
        if due and controller.plan.final_time - time > self.min_horizon:
            controller.last_solve_time = time
            try:
                controller.plan = self._solve(state, time, controller.target, controller.plan, 35.0)
            except SolverError as error:  # keep flying the previous plan, and count it
                controller.failures += 1
                self.failed.append(error.status)
        return held_control(controller.plan, time, self.control_period)

    # -- reporting ----------------------------------------------------------------

    def solve_statistics(self) -> dict:
        """Solves since the last reset: count, failures, timeouts, wall time per solve (median, p95, max; s)."""
        times = np.array(self.solve_times) if self.solve_times else np.array([np.nan])
        return {
            "solves": len(self.solve_times),
            "failures": len(self.failed),
            "timeouts": sum(status == TIMEOUT_STATUS for status in self.failed),
            "median_solve_s": float(np.median(times)),
            "p95_solve_s": float(np.percentile(times, 95)),
            "max_solve_s": float(np.max(times)),
            "median_iterations": float(np.median(self.iterations)) if self.iterations else float("nan"),
        }

    def __repr__(self) -> str:
        soft = "" if self.touchdown == "fly-through" else f", touchdown='soft', max_touchdown_speed={self.max_touchdown_speed}"
        return (f"NMPCPolicy(node_count={self.problem.node_count}, resolve_period={self.resolve_period:g}, "
                f"max_iterations={self.max_iterations}, safety_margin={self.safety_margin:g}, min_horizon={self.min_horizon:g}, "
                f"control_period={self.control_period:g}{soft})")
