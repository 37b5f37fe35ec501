"""The clairvoyant optimum: the best flight of one episode, its whole wind known in advance.

No policy that sees only the present can do better than the optimum that knows the
episode's whole wind and its physics beforehand, so its cost ``J*`` is a per-episode
reference (regret ``J - J*`` says how far a policy is from the best flight of that very
episode, where the success rate cannot tell policies apart) and its replay's success is
the ceiling of any policy.

``scenario`` is what the environment exposes as ``env.unwrapped.scenario`` (the vector
env: ``envs.scenarios[i]``): a :class:`towcable_env.scenario.Scenario` with the initial
state, the target, the gust schedule, the physical parameters (randomized physics
included: the optimum plans with the true ones) and the turbulence realization. The
optimum is :func:`baselines.pseudospectral.solve_rendezvous`:

* without turbulence, ``wind=scenario.gusts``: the mesh split into LGL segments at the
  gusts' onsets and ends (one polynomial across a gust's kink misses by metres when
  replayed), started from the episode's calm-air optimum;
* with turbulence, ``wind=KnownWind.of(scenario)`` (:mod:`baselines.known_wind`): also an
  edge every ``segment_spacing`` (3) s, each segment seeing the realization projected onto
  its polynomials, started from the optimum of the episode's gusts alone. Refined 1.5x
  (2 s, 135 nodes), J* moved by 1e-5 to 7e-4 in light and moderate turbulence (seeds
  3000-3002, physics off and on) and by 1e-3 to 6e-3 in severe (tested on two light and
  moderate episodes). One core, one episode (nominal, gust-only and turbulent solves): a
  median of 5-21 s, a mean of 6-26 s, at most 128 s, per study cell (seeds 3000-3019).

An optimum counts only if it re-integrates (:func:`sound_optimum`): DOP853 under its controls stays
within 10 % of its nodes and ends within 0.5 m of the target. IPOPT converges on optima that do
not: on 3 of the 200 calm episodes with model error the best start whips the upper link round
between nodes, and its replay ended 158 m from the target. There the next start's optimum is taken.

By default it is docs/model.md's problem exactly (``safety_margin=0``: the 100 m floors
themselves, the paper's terminal rates), so that ``J*`` bounds the policies the
environment counts as flying legally; its replay rides the pull-out bound and fails that
check (a touchdown 0.02 m from the target, failed: seed 3001, moderate). The replay
(:class:`ClairvoyantPolicy`) flies :func:`clairvoyant_plan`, the optimum 1 m above the
floors (5e-4 more J), warm from J*'s.

    >>> env = gym.make("CableRendezvous-v0"); env.reset(seed=1000)      # doctest: +SKIP
    >>> best = clairvoyant_optimum(env.unwrapped.scenario)              # doctest: +SKIP
    >>> best.cost                                                        # doctest: +SKIP
"""
from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import multiprocessing
import os
import warnings

import numpy as np
from tqdm.auto import tqdm

from baselines.episodic import EpisodicPolicy
from baselines.known_wind import DEFAULT_SEGMENT_SPACING, MIN_SEGMENT_SPACING, KnownWind
from baselines.nlp_solve import SolverError
from baselines.lqr import LQRTracker
from baselines.optimum_cache import kept_optimum, nominal_key, nominal_optimum, solve_key
from baselines.policies import held_control
from baselines.solution import RendezvousSolution
from baselines.worker_processes import worker_initializer
from towcable_env import model
from towcable_env.scenario import Scenario
from towcable_env.validation import integer, real_number

__all__ = ["clairvoyant_optimum", "clairvoyant_key", "clairvoyant_plan", "clairvoyant_costs", "ClairvoyantPolicy",
           "ClairvoyantController", "DEFAULT_NODE_COUNT", "DEFAULT_SEGMENT_SPACING", "DEFAULT_FLOWN_MARGIN", "TURBULENT_IPOPT_OPTIONS",
           "TRACKINGS", "clairvoyant_candidate", "checked_scenario", "checked_segment_spacing", "reintegration_check", "sound_optimum",
           "REINTEGRATION_ERROR_PERCENT", "REINTEGRATION_TIP_MISS", "REINTEGRATION_RTOL", "NOT_REINTEGRATED"]

#: Nodes of the wind-split mesh (each segment at least 20): J* moved by less than 1e-5
#: from 90 to 135 nodes on the random-gust seeds 1000-1005.
DEFAULT_NODE_COUNT = 90
#: The coarser meshes of the continuation start (then ``node_count``).
CONTINUATION_NODE_COUNTS = (30, 60)
#: IPOPT's options on a turbulent mesh (over the solver's defaults): MUMPS with the QAMD ordering, where
#: the default AMD took 168 iterations and 67 s on a 462-node mesh, QAMD 57 iterations and 10 s.
TURBULENT_IPOPT_OPTIONS = {"mumps_pivot_order": 6}
#: An optimum counts only if DOP853 under its controls stays within this of its nodes (percent of each state's
#: range; the paper reports 1.04 %) and ends this close to the target (m; the capture radius is 5 m). Sound
#: optima re-integrated to 0.0009 % (calm), 0.14 % and 6 mm (moderate) and 1.03 % and 7 mm (severe turbulence,
#: seed 3001: the mesh does not resolve all of the realization); the unsound ones found were off by 63-85 %.
REINTEGRATION_ERROR_PERCENT = 10.0
REINTEGRATION_TIP_MISS = 0.5
#: DOP853's relative tolerance in the check (the paper's).
REINTEGRATION_RTOL = 1e-8
#: The status of the :class:`~baselines.nlp_solve.SolverError` raised where IPOPT converged but no optimum
#: re-integrates.
NOT_REINTEGRATED = "Not_Reintegrated"


def checked_scenario(scenario) -> Scenario:
    """``scenario`` if it is a :class:`~towcable_env.scenario.Scenario`; otherwise a ``ValueError`` naming it."""
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a towcable_env.scenario.Scenario (env.unwrapped.scenario), got "
                         f"{type(scenario).__name__}")
    return scenario


def checked_segment_spacing(value) -> float:
    """``value`` (s, between the turbulent mesh's regular edges) as a float of at least
    :data:`~baselines.known_wind.MIN_SEGMENT_SPACING`; otherwise a ``ValueError`` naming it."""
    return real_number(value, "segment_spacing (s, between the turbulent mesh's regular edges)",
                       minimum=MIN_SEGMENT_SPACING)


def reintegration_check(solution: RendezvousSolution) -> dict:
    """``solution.verify`` at DOP853's relative tolerance :data:`REINTEGRATION_RTOL` (the paper's check), with
    ``"passed"``: its largest state error within :data:`REINTEGRATION_ERROR_PERCENT` and its tip within
    :data:`REINTEGRATION_TIP_MISS` of the target."""
    check = solution.verify(rtol=REINTEGRATION_RTOL)
    passed = check["max_error_percent"] <= REINTEGRATION_ERROR_PERCENT and check["tip_miss"] <= REINTEGRATION_TIP_MISS
    return {"max_error_percent": float(check["max_error_percent"]), "tip_miss": float(check["tip_miss"]),
            "passed": bool(passed)}


def _reintegration_text(solution: RendezvousSolution, check: dict) -> str:
    return (f"J {solution.cost:.4f} re-integrates to {check['max_error_percent']:.3g} % and "
            f"{check['tip_miss']:.3g} m")


def sound_optimum(kind: str, starts, *, guesses: dict, cache: bool = True, **common) -> RendezvousSolution:
    """:func:`~baselines.optimum_cache.kept_optimum` ``(kind, starts, ...)``, the best of the starts, if it
    re-integrates (:func:`reintegration_check`); otherwise the cheapest of the starts, each solved (or read)
    alone, whose optimum does. A converged optimum need not re-integrate: on 3 of the 200 calm episodes with
    model error (seeds 3071, 3096 and 3178) the best of the paper's starts reels the upper link in to 13 m and
    whips it round past 4.8 rad between nodes that do not resolve the whip, and DOP853 under its controls is
    63 % off and ends 158 m from the target. Raises :class:`~baselines.nlp_solve.SolverError` (status
    :data:`NOT_REINTEGRATED`) where no start's optimum re-integrates, and IPOPT's own where every start fails."""
    best = kept_optimum(kind, starts, guesses=guesses, cache=cache, **common)
    check = reintegration_check(best)
    if check["passed"]:
        return best
    outcomes, sound = [f"the best of the starts: {_reintegration_text(best, check)}"], []
    for start in starts if len(starts) > 1 else ():
        try:
            solution = kept_optimum(kind, [start], guesses=guesses, cache=cache, **common)
        except SolverError as error:
            outcomes.append(f"warm from {str(start.get('guess'))[:12]} at {start['node_counts']}: {error.status}")
            continue
        check = reintegration_check(solution)
        if check["passed"]:
            sound.append(solution)
        else:
            outcomes.append(f"warm from {str(start.get('guess'))[:12]} at {start['node_counts']}: "
                            f"{_reintegration_text(solution, check)}")
    if sound:
        return min(sound, key=lambda solution: solution.cost)
    raise SolverError(f"no optimum of {kind!r} re-integrates within {REINTEGRATION_ERROR_PERCENT:g} % and "
                      f"{REINTEGRATION_TIP_MISS:g} m ({'; '.join(outcomes)})", status=NOT_REINTEGRATED,
                      stage=int(best.nodes.size))


def _gust_request(scenario: Scenario, node_count: int, safety_margin: float) -> tuple[list, dict, dict]:
    """How the optimum of a scenario without turbulence is solved: its starts, the functions that give the
    optima they start from (by key), and the arguments common to the starts."""
    # The starts name their calm-air optima by key (kept_optimum solves those on a miss only).
    nominal = nominal_key(scenario.initial_state, scenario.target, scenario.params, safety_margin=safety_margin)
    default = nominal_key(params=scenario.params, safety_margin=safety_margin)
    shipped = nominal_key(safety_margin=safety_margin)  # the default start's, with the model's own parameters
    starts = [dict(guess=nominal, node_counts=(int(node_count),))]
    if node_count > CONTINUATION_NODE_COUNTS[-1]:
        starts.append(dict(guess=nominal, node_counts=CONTINUATION_NODE_COUNTS + (int(node_count),)))
    if default != nominal:
        starts.append(dict(guess=default, node_counts=(int(node_count),)))
    if shipped not in (nominal, default):
        starts.append(dict(guess=shipped, node_counts=(int(node_count),)))
    guesses = {nominal: functools.partial(nominal_optimum, scenario.initial_state, scenario.target, scenario.params,
                                          safety_margin=safety_margin),
               default: functools.partial(nominal_optimum, params=scenario.params, safety_margin=safety_margin),
               shipped: functools.partial(nominal_optimum, safety_margin=safety_margin)}
    common = dict(initial_state=scenario.initial_state, target=scenario.target, params=scenario.params,
                  wind=scenario.gusts, progress=False, safety_margin=float(safety_margin))
    return starts, guesses, common


def _request(scenario: Scenario, node_count: int, safety_margin: float,
             segment_spacing: float) -> tuple[list, dict, dict]:
    """How :func:`clairvoyant_optimum` solves ``scenario``: with turbulence, one start warm from the optimum of
    its gusts alone (the same scenario without turbulence), on the turbulent mesh."""
    if scenario.turbulence is None:
        return _gust_request(scenario, node_count, safety_margin)
    gusts_only = dataclasses.replace(scenario, turbulence=None)
    starts, _, common = _gust_request(gusts_only, node_count, safety_margin)
    calm_key = solve_key("clairvoyant", starts, **common)
    # The key names the best of the gusts' starts as IPOPT ends them, so that is the guess (not the start
    # that re-integrates, where it does not): a key holds every input of what it keeps.
    guesses = {calm_key: functools.partial(clairvoyant_candidate, gusts_only, node_count=node_count,
                                           safety_margin=safety_margin, segment_spacing=segment_spacing)}
    starts = [dict(guess=calm_key, node_counts=(int(node_count),), ipopt_options=dict(TURBULENT_IPOPT_OPTIONS))]
    common = {**common, "wind": KnownWind.of(scenario, segment_spacing)}
    return starts, guesses, common


def clairvoyant_key(scenario: Scenario, *, node_count: int = DEFAULT_NODE_COUNT, safety_margin: float = 0.0,
                    segment_spacing: float = DEFAULT_SEGMENT_SPACING) -> str:
    """The key :func:`clairvoyant_candidate` keeps the best of the starts under (nothing is solved): a warm
    start from it names it so."""
    starts, _, common = _request(checked_scenario(scenario), integer(node_count, "node_count", minimum=3),
                                 safety_margin, checked_segment_spacing(segment_spacing))
    return solve_key("clairvoyant", starts, **common)


def clairvoyant_candidate(scenario: Scenario, *, node_count: int = DEFAULT_NODE_COUNT, safety_margin: float = 0.0,
                          segment_spacing: float = DEFAULT_SEGMENT_SPACING, cache: bool = True) -> RendezvousSolution:
    """The best of :func:`clairvoyant_optimum`'s starts as IPOPT ends them, before the re-integration check:
    the optimum kept under :func:`clairvoyant_key`, and the guess of a start warm from it. Raises IPOPT's
    :class:`~baselines.nlp_solve.SolverError` when every start fails."""
    scenario = checked_scenario(scenario)
    node_count = integer(node_count, "node_count", minimum=3)
    real_number(safety_margin, "safety_margin (m)", minimum=0.0)
    starts, guesses, common = _request(scenario, node_count, safety_margin, checked_segment_spacing(segment_spacing))
    return kept_optimum("clairvoyant", starts, guesses=guesses, cache=cache, **common)


def clairvoyant_optimum(scenario: Scenario, *, node_count: int = DEFAULT_NODE_COUNT, safety_margin: float = 0.0,
                        cache: bool = True, segment_spacing: float = DEFAULT_SEGMENT_SPACING) -> RendezvousSolution:
    """The optimum of ``scenario`` with its gusts, turbulence and parameters known; ``.cost`` is J*.

    Without turbulence, the best of several starts, each warm from a calm-air optimum
    (solved with the scenario's parameters): ``node_count`` nodes from the optimum of the
    same start and target; the continuation 30 -> 60 -> ``node_count`` from it; and, for a
    start other than the default one, ``node_count`` nodes from the default start's
    optimum. The wind-split problem has local optima: on the random start of seed 2022
    these three ended at J 3.148, 2.952 and 3.000, while NMPC flew it for 3.039.

    With turbulence, the mesh of :class:`~baselines.known_wind.KnownWind` (an edge every
    ``segment_spacing`` s besides the gusts', each segment ``MIN_SEGMENT_NODES`` nodes or its
    share of ``node_count``, the turbulence projected onto each segment's polynomials), one
    start warm from the optimum of the scenario's gusts alone, IPOPT with
    :data:`TURBULENT_IPOPT_OPTIONS`. ``solution.wind`` is that KnownWind. ``cache``: keep the
    result (in memory and on disk, :mod:`baselines.optimum_cache`) and reuse a kept one.
    The result re-integrates (:func:`sound_optimum`: otherwise the cheapest start whose optimum does).
    Raises :class:`~baselines.nlp_solve.SolverError` when every start fails, or (status
    :data:`NOT_REINTEGRATED`) when no start's optimum re-integrates.
    """
    scenario = checked_scenario(scenario)
    node_count = integer(node_count, "node_count", minimum=3)
    real_number(safety_margin, "safety_margin (m)", minimum=0.0)
    starts, guesses, common = _request(scenario, node_count, safety_margin, checked_segment_spacing(segment_spacing))
    return sound_optimum("clairvoyant", starts, guesses=guesses, cache=cache, **common)


def clairvoyant_plan(scenario: Scenario, *, safety_margin: float = 1.0, node_count: int = DEFAULT_NODE_COUNT,
                     segment_spacing: float = DEFAULT_SEGMENT_SPACING, cache: bool = True) -> RendezvousSolution:
    """The plan :class:`ClairvoyantPolicy` flies: the clairvoyant optimum ``safety_margin`` m (default 1) above
    the floors, warm from J*'s (:func:`clairvoyant_candidate` at margin 0, solved or read), on its mesh; if that
    start fails or its plan does not re-integrate, :func:`clairvoyant_optimum`'s own starts at this margin.
    Kept like the optimum."""
    scenario = checked_scenario(scenario)
    node_count = integer(node_count, "node_count", minimum=3)
    margin = real_number(safety_margin, "safety_margin (m)", minimum=0.0)
    spacing = checked_segment_spacing(segment_spacing)
    if margin == 0.0:
        return clairvoyant_optimum(scenario, node_count=node_count, segment_spacing=spacing, cache=cache)
    bound = clairvoyant_key(scenario, node_count=node_count, segment_spacing=spacing)
    _, _, common = _request(scenario, node_count, margin, spacing)
    options = {"ipopt_options": dict(TURBULENT_IPOPT_OPTIONS)} if scenario.turbulence is not None else {}
    guesses = {bound: functools.partial(clairvoyant_candidate, scenario, node_count=node_count,
                                        segment_spacing=spacing)}
    try:
        return sound_optimum("clairvoyant-plan", [dict(guess=bound, node_counts=(node_count,), **options)],
                             guesses=guesses, cache=cache, **common)
    except SolverError:  # IPOPT's failure, J*'s, or a plan that does not re-integrate: this margin's own starts
        return clairvoyant_optimum(scenario, node_count=node_count, safety_margin=margin, segment_spacing=spacing,
                                   cache=cache)


def _cost_of(scenario: Scenario, node_count: int, safety_margin: float) -> dict:
    """One worker's job: J* and how it was found (a failure recorded, not raised)."""
    try:
        solution = clairvoyant_optimum(scenario, node_count=node_count, safety_margin=safety_margin)
    except SolverError as error:
        return {"cost": float("nan"), "final_time": float("nan"), "status": error.status}
    return {"cost": solution.cost, "final_time": solution.final_time, "status": solution.stages[-1]["status"]}


def clairvoyant_costs(scenarios, *, processes: int | None = None, progress: bool = True,
                      node_count: int = DEFAULT_NODE_COUNT, safety_margin: float = 0.0) -> list[dict]:
    """J* of every scenario (``{"cost", "final_time", "status"}`` each, NaN cost where IPOPT failed).

    Solved in ``processes`` worker processes (default: the CPU count; 1: here), each
    result kept on disk, so a second call reads them back; a progress bar counts them.
    """
    scenarios = [checked_scenario(s) for s in scenarios]
    processes = (os.cpu_count() or 1) if processes is None else int(processes)
    results: list[dict | None] = [None] * len(scenarios)
    with tqdm(total=len(scenarios), desc="clairvoyant optima", unit="ep", disable=not progress) as bar:
        if processes <= 1 or len(scenarios) <= 1:
            for i, scenario in enumerate(scenarios):
                results[i] = _cost_of(scenario, node_count, safety_margin)
                bar.update(1)
        else:
            context = multiprocessing.get_context("spawn")  # no fork of a threaded process
            with concurrent.futures.ProcessPoolExecutor(max_workers=processes, mp_context=context,
                                                        initializer=worker_initializer) as pool:
                futures = {pool.submit(_cost_of, scenario, node_count, safety_margin): i
                           for i, scenario in enumerate(scenarios)}
                for future in concurrent.futures.as_completed(futures):
                    results[futures[future]] = future.result()
                    bar.update(1)
    return results


# ---------------------------------------------------------------------------
# The replay: the ceiling of every policy


#: How :class:`ClairvoyantPolicy` flies its plan.
TRACKINGS = ("open-loop", "lqr")
#: The flown plan's margin (m) above docs/model.md's 100 m floors (J* itself is the optimum at 0).
DEFAULT_FLOWN_MARGIN = 1.0
#: How close (in units of each state's scale, docs/model.md) the first observation must be to the scenario's
#: initial state (the observation is float32), and the target to the scenario's.
START_TOLERANCE = 1e-5


@dataclasses.dataclass
class ClairvoyantController:
    """One episode's plan (None where its solve failed: then ``status`` says why), and its tracker."""

    plan: RendezvousSolution | None
    tracker: object = None
    status: str = "Solve_Succeeded"


class ClairvoyantPolicy(EpisodicPolicy):
    """Each episode's clairvoyant optimum, flown: the ceiling of any policy (privileged: told the scenario).

    At an episode's start it solves (or reads the kept) :func:`clairvoyant_optimum` of the
    scenario it is given, at ``safety_margin`` (m, default :data:`DEFAULT_FLOWN_MARGIN`) above the
    floors, and flies it: ``tracking="open-loop"`` (default) holds the plan's mean control over
    each control period (:func:`baselines.policies.held_control`), ``"lqr"`` adds the paper's LQR
    feedback about the plan (:class:`baselines.lqr.LQRTracker`, the true parameters; its
    linearization is the calm-air one). The plan knows the whole wind, so open loop it lands where
    the optimizer said, up to the wind its mesh does not resolve (:mod:`baselines.known_wind`).

    Why a margin: J* (``safety_margin=0``, :func:`clairvoyant_costs`) is the optimum of
    docs/model.md's problem with the 100 m floors themselves, so its plan ends on the pull-out bound
    to IPOPT's tolerance and its replay fails the environment's exact check about half the time;
    the flown plan keeps 1 m from it, which costs about 5e-4 of J.

    Where a solve fails the episode is not flown with anything else: ``on_failure="record"``
    (default) flies zero control (the episode fails), warns, and appends ``{"status", "message",
    "scenario"}`` to :attr:`failures`; ``"raise"`` raises the
    :class:`~baselines.pseudospectral.SolverError`. A first observation that is not the scenario's
    initial state at 0 s (or whose target is not the scenario's) is a ``ValueError``.
    """

    privileged = True

    def __init__(self, control_period: float = 0.1, *, safety_margin: float = DEFAULT_FLOWN_MARGIN,
                 tracking: str = "open-loop", node_count: int = DEFAULT_NODE_COUNT,
                 segment_spacing: float = DEFAULT_SEGMENT_SPACING, on_failure: str = "record"):
        if tracking not in TRACKINGS:
            raise ValueError(f"tracking must be one of {TRACKINGS}, got {tracking!r}")
        if on_failure not in ("record", "raise"):
            raise ValueError(f"on_failure must be 'record' or 'raise', got {on_failure!r}")
        self.safety_margin = real_number(safety_margin, "safety_margin (m)", minimum=0.0)
        self.tracking = tracking
        self.node_count = integer(node_count, "node_count", minimum=3)
        self.segment_spacing = checked_segment_spacing(segment_spacing)
        self.on_failure = on_failure
        self.failures: list[dict] = []
        super().__init__(control_period)

    def plan(self, scenario: Scenario) -> RendezvousSolution:
        """The plan this policy flies in ``scenario`` (:func:`clairvoyant_plan` at its margin, kept)."""
        return clairvoyant_plan(scenario, node_count=self.node_count, safety_margin=self.safety_margin,
                                segment_spacing=self.segment_spacing)

    def start(self, state, time, target, scenario=None) -> ClairvoyantController:
        scenario = checked_scenario(scenario)
        if abs(time) > 1e-9 or np.any(np.abs(state - scenario.initial_state) > START_TOLERANCE * model.STATE_SCALE):
            raise ValueError(f"the clairvoyant replay flies an episode from its start: the first observation (t = "
                             f"{time:g} s) must be the scenario's initial state {scenario.initial_state.tolist()}, "
                             f"got {np.asarray(state).tolist()}")
        if np.any(np.abs(target - scenario.target) > START_TOLERANCE * model.LENGTH_SCALE):
            raise ValueError(f"the observed target {np.asarray(target).tolist()} is not the scenario's "
                             f"{scenario.target.tolist()}")
        try:
            plan = self.plan(scenario)
        except SolverError as error:
            if self.on_failure == "raise":
                raise
            self.failures.append({"status": error.status, "message": str(error), "scenario": scenario})
            warnings.warn(f"the clairvoyant optimum failed ({error}); this episode flies zero control",
                          RuntimeWarning, stacklevel=2)
            return ClairvoyantController(None, status=error.status)
        tracker = LQRTracker(plan) if self.tracking == "lqr" else None
        return ClairvoyantController(plan, tracker)

    def act(self, controller: ClairvoyantController, state, time, target) -> np.ndarray:
        if controller.plan is None:
            return np.zeros(model.CONTROL_DIM)
        nominal = held_control(controller.plan, time, self.control_period)
        if controller.tracker is None:
            return nominal
        return controller.tracker.control(state, time, nominal_control=nominal)

    def __repr__(self) -> str:
        return (f"ClairvoyantPolicy(safety_margin={self.safety_margin:g}, tracking={self.tracking!r}, "
                f"node_count={self.node_count}, segment_spacing={self.segment_spacing:g}, "
                f"control_period={self.control_period:g}, on_failure={self.on_failure!r})")
