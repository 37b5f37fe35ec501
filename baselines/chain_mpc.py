"""NMPC re-planned on an N-link cable: :class:`baselines.mpc.NMPCPolicy`'s receding horizon on the chain's NLP.

The two-link NMPC re-solves the rendezvous every second from the observed state, on the two-link model. Flown on
a bending cable it misreads its state and its plans (docs/studies/fidelity.md). :class:`ChainNMPCPolicy` is the
same controller designed on the cable it flies: it reads the full observation (``observation="full"``: every
link's angle and rate), and re-solves the N-link rendezvous (:func:`baselines.chain_optimum.transcribe_chain`)
on one LGL segment of ``node_count`` nodes, warm from its previous plan, every ``resolve_period`` seconds; between
re-solves it holds the plan's mean control over each control period (:func:`baselines.policies.held_control`).

* **The first plan** is the N-link calm-air optimum of the episode's start and target
  (:func:`baselines.chain_optimum.solve_chain_rendezvous`, on its own fine mesh, solved once per process and
  start), as the two-link NMPC's first plan is the kept two-link optimum. An episode must start at 0 s.
* **A re-solve** has ``max_iterations`` of IPOPT (a budget in iterations, as the two-link NMPC's) and the chain's
  acceptable-level ending; one that fails keeps the previous plan, and is counted
  (:meth:`ChainNMPCPolicy.solve_statistics`). Within ``min_horizon`` of touchdown it flies the last plan out.
* Its plans end as the optimum's: the tip on the target, every link's rate and the reel's zero (the paper's
  terminal conditions), the floors ``safety_margin`` above the model's.

It knows the wind only as it shows in the state, as the two-link NMPC does.
"""
from __future__ import annotations

import dataclasses
import functools
import time as clock

import numpy as np

from baselines.chain_optimum import ChainSolution, guess_point, solve_chain_rendezvous, transcribe_chain
from baselines.chain_policies import chain_optimum, full_observation_batch
from baselines.episodic import EpisodeRows
from baselines.policies import held_control
from baselines.solver_defaults import BUDGET_OPTION, DEFAULT_RESOLVE_ITERATIONS, DEFAULT_SAFETY_MARGIN, \
    SUCCESS_STATUSES, TIMEOUT_STATUS
from towcable_env import model
from towcable_env.chain import chain_state_from_two_link
from towcable_env.observation import state_from_observation
from towcable_env.validation import integer, real_number

__all__ = ["ChainNMPCPolicy", "ChainNMPCController"]


@functools.lru_cache(maxsize=None)
def _first_plan(links: int, start: tuple, target: tuple, safety_margin: float) -> ChainSolution:
    """The N-link optimum from ``start`` to ``target``, solved once per process and arguments."""
    return solve_chain_rendezvous(links, initial_state=np.array(start), target=np.array(target),
                                  safety_margin=safety_margin, progress=False)


@dataclasses.dataclass
class ChainNMPCController:
    """One episode's controller: its plan, target, and when it last solved (s)."""

    plan: ChainSolution
    target: np.ndarray
    last_solve_time: float
    failures: int = 0


class ChainNMPCPolicy:
    """Shrinking-horizon NMPC on the N-link model, flying the full observation of any cable (the module's
    docstring); SB3's recurrent ``predict`` call (one controller per episode, as
    :class:`~baselines.episodic.EpisodicPolicy`'s). ``env_id`` and ``env_kwargs`` say what it flies."""

    env_id = "CableRendezvous-v0"
    env_kwargs = {"observation": "full"}

    def __init__(self, node_count: int = 30, *, resolve_period: float = 1.0,
                 max_iterations: int = DEFAULT_RESOLVE_ITERATIONS, safety_margin: float = DEFAULT_SAFETY_MARGIN,
                 min_horizon: float = 0.5, control_period: float = 0.1):
        self.node_count = integer(node_count, "node_count", minimum=3)
        self.resolve_period = real_number(resolve_period, "resolve_period (s)", above=0.0)
        self.max_iterations = integer(max_iterations, "max_iterations", minimum=1)
        self.safety_margin = real_number(safety_margin, "safety_margin (m)", minimum=0.0)
        self.min_horizon = real_number(min_horizon, "min_horizon (s)", above=0.0)
        self.control_period = real_number(control_period, "control_period (s)", above=0.0)
        self.reset()

    def reset(self) -> None:
        """Forget every episode's controller and the solve statistics."""
        self.controllers: dict[int, ChainNMPCController] = {}
        self.rows = EpisodeRows("controller id")
        self.solve_times: list[float] = []
        self.iterations: list[int] = []
        self.failed: list[str] = []

    def problem(self, links: int):
        """The re-solves' NLP on ``links`` links: one segment of ``node_count`` nodes (built once per process)."""
        return transcribe_chain(links, ((1.0, self.node_count),), warm=True, ending="acceptable",
                                ipopt_options=((BUDGET_OPTION, self.max_iterations),))

    # -- the plans ----------------------------------------------------------------------------------------------

    def start(self, state, time: float, target) -> ChainNMPCController:
        """A controller from an episode's first observation (at 0 s: ``ValueError`` otherwise)."""
        if time != 0.0:
            raise ValueError(f"{self!r} starts an episode at 0 s (its first plan is the optimum from the start), "
                             f"got an episode first observed at {time:g} s")
        links = (len(state) - 6) // 2
        start = np.asarray(state, dtype=float)
        default = chain_state_from_two_link(model.INITIAL_STATE, links)
        # The float32 observation rounds the start; the paper's start is solved as itself (one optimum per process).
        if np.allclose(start, default, rtol=0.0, atol=1e-4) and np.allclose(target, model.TARGET_POSITION,
                                                                            rtol=0.0, atol=1e-2):
            start, target = default, np.asarray(model.TARGET_POSITION, dtype=float)
        if start is default and self.safety_margin == DEFAULT_SAFETY_MARGIN:
            plan = chain_optimum(links)  # the re-planned trackers' optimum, kept per process
        else:
            plan = _first_plan(links, tuple(start), tuple(np.asarray(target, dtype=float)), self.safety_margin)
        return ChainNMPCController(plan, np.array(target, dtype=float), time)

    def _resolve(self, plan: ChainSolution, state, time: float, target) -> ChainSolution:
        """The plan from ``state`` at ``time``, warm from ``plan`` shifted there; None where IPOPT fails (its
        status counted)."""
        transcription = self.problem(plan.links)
        z0 = guess_point(transcription, plan, state, start_time=time)
        began = clock.perf_counter()
        result = transcription.solver(x0=z0, **transcription.bounds(state, target, self.safety_margin))
        stats = transcription.solver.stats()
        self.solve_times.append(clock.perf_counter() - began)
        self.iterations.append(int(stats["iter_count"]))
        if stats["return_status"] not in SUCCESS_STATUSES:
            self.failed.append(stats["return_status"])
            return None
        stage = {"status": stats["return_status"], "iterations": int(stats["iter_count"])}
        return transcription.solution(result, state, target, [stage], initial_time=time)

    def act(self, controller: ChainNMPCController, state, time: float) -> np.ndarray:
        """The control (m/s^2, (3,)) held from ``time``: re-solved first where due."""
        due = time >= controller.last_solve_time + self.resolve_period - 1e-9
        if due and controller.plan.final_time - time > self.min_horizon:
            controller.last_solve_time = time
            plan = self._resolve(controller.plan, state, time, controller.target)
            if plan is None:  # keep flying the previous plan, and count it
                controller.failures += 1
            else:
                controller.plan = plan
        return held_control(controller.plan, time, self.control_period)

    # -- SB3's predict ------------------------------------------------------------------------------------------

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Action(s) for full observation(s) ``(17 + 2 N,)`` or ``(n, 17 + 2 N)``; returns ``(action, state)``,
        ``state`` the controller ids (SB3's recurrent convention, :class:`~baselines.episodic.EpisodeRows`)."""
        observation = np.asarray(observation, dtype=float)
        batch, links = full_observation_batch(observation, self)
        states, times, targets = state_from_observation(batch, links=links)
        ids, new, ended = self.rows.assign(times, state, episode_start)
        for identifier in ended:
            del self.controllers[identifier]
        controls = np.empty((batch.shape[0], 3))
        for i in range(batch.shape[0]):
            if new[i]:
                self.controllers[int(ids[i])] = self.start(states[i], float(times[i]), targets[i])
            controls[i] = self.act(self.controllers[int(ids[i])], states[i], float(times[i]))
        action = np.clip(controls / model.CONTROL_BOUNDS, -1.0, 1.0).astype(np.float32)
        return (action if observation.ndim == 2 else action[0]), ids

    # -- reporting ----------------------------------------------------------------------------------------------

    def solve_statistics(self) -> dict:
        """Re-solves since the last reset: count, failures, timeouts, wall time per solve (median, p95, max; s)."""
        times = np.array(self.solve_times) if self.solve_times else np.array([np.nan])
        return {"solves": len(self.solve_times), "failures": len(self.failed),
                "timeouts": sum(status == TIMEOUT_STATUS for status in self.failed),
                "median_solve_s": float(np.median(times)), "p95_solve_s": float(np.percentile(times, 95)),
                "max_solve_s": float(np.max(times)),
                "median_iterations": float(np.median(self.iterations)) if self.iterations else float("nan")}

    def __repr__(self) -> str:
        return (f"ChainNMPCPolicy(node_count={self.node_count}, resolve_period={self.resolve_period:g}, "
                f"max_iterations={self.max_iterations}, safety_margin={self.safety_margin:g}, "
                f"min_horizon={self.min_horizon:g}, control_period={self.control_period:g})")
