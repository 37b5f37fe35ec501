"""The clairvoyant optimum with the environment's own ending: the bound on every policy's J.

:mod:`baselines.clairvoyant` solves docs/model.md's problem as the paper states it: the
tip on the target with the link and reel rates zero at t_f (the tip crosses the ground
at the aircraft's speed). The environment asks for less. ``CableRendezvous-v0`` counts
a touchdown a success when the tip is within the capture radius and the aircraft can
still pull out above the floor; it checks neither the rates nor the tip's speed. A
policy may therefore land with the reel still running and the links still swinging.
Such a policy can beat the paper's J*. On seeds 3000-3149 of the calm air without model
error, 6 of the open loop's 48 landings were cheaper than the paper replay's J by more
than 1e-3, and one of the adaptive NMPC's 150 was too. So the paper's J* does not bound
what the environment accepts.

This module drops the rates from the ending: the tip on the target at t_f, its speed
unbounded (``touchdown="soft"``, ``max_touchdown_speed=math.inf`` in
:func:`~baselines.pseudospectral.solve_rendezvous`), with everything else as the
clairvoyant optimum has it: the wind-split mesh, the true parameters, the realization.
It starts warm from the paper's optimum (:func:`baselines.clairvoyant.clairvoyant_optimum`),
solved or read; with turbulence, first from this ending's optimum of the same gusts without the
turbulence (48 IPOPT iterations against 117 from the paper's, to the same J, in moderate air).
An optimum counts only if it re-integrates
(:func:`~baselines.clairvoyant.reintegration_check`, the check the paper's optimum now passes
too). Where the paper has no sound optimum the next start is warm from the default start's
calm-air optimum. With turbulence a last start, tried only where those three fail, is the first one
again with :data:`TURBULENT_FALLBACK_ITERATIONS` IPOPT iterations instead of 300: on seed 3094 of
severe air (no model error) every start ran out of its 300 and the episode flew zero control;
warm from the gusts' own optimum with 1500 the flown plan converged (J 2.7003) and re-integrates
to 0.28 % and 0.011 m. Warm from the paper's unsound optimum of seed 3096 (calm, model error: it
whips the upper link round between nodes), this ending did not re-integrate either (85 %),
and from the default start's optimum it re-integrates to 0.0009 % and lands.
On calm seeds 3000-3003 and 3020 it is 0.104-0.117 cheaper than the
paper's optimum. It lands about 3 s sooner, still reeling the upper link in at about 12 m/s,
and ends with it on its 10 m shortest (the operational bound). A flown plan that ends on that
bound can cross it just before touchdown, where the environment ends the episode
(``cable_too_short``): the 1 m margin of the flown plan keeps it from the floors, not from
this bound.

Refined 1.5x (135 nodes, a turbulent edge every 2 s) warm from it, J* moved by 5e-5 (moderate
turbulence, seed 3002). The ending has local optima. On that fine mesh, started from the
paper's optimum instead, IPOPT stopped 0.046 higher, with t_f 40.05 s against 37.30 s. So J*
is the best this start finds, not a proven global bound. The study checks it against every
landing (:mod:`agents.robustness`' bound columns), and a policy that beat it would show there.

The target is still a point. The environment accepts any touchdown within its 5 m
capture radius, but moving the target 5 m either way changed J by 2e-4 (seed 3020),
below the bound's 1e-3 tolerance. So the point target is kept rather than add a
disc-shaped ending to the transcription.

:class:`EnvEndingClairvoyantPolicy` flies this optimum 1 m above the floors, as
:class:`~baselines.clairvoyant.ClairvoyantPolicy` flies the paper's. It is the study's
``clairvoyant-env`` row. Its J is the bound the study checks every policy against
(:mod:`agents.robustness`).

    >>> env = gym.make("CableRendezvous-v0"); env.reset(seed=3000)       # doctest: +SKIP
    >>> env_ending_optimum(env.unwrapped.scenario).cost                  # doctest: +SKIP
"""
from __future__ import annotations

import dataclasses
import functools
import math

from baselines.clairvoyant import (DEFAULT_FLOWN_MARGIN, DEFAULT_NODE_COUNT, DEFAULT_SEGMENT_SPACING,
                                   REINTEGRATION_ERROR_PERCENT, REINTEGRATION_RTOL, REINTEGRATION_TIP_MISS,
                                   TURBULENT_IPOPT_OPTIONS, ClairvoyantPolicy, checked_scenario,
                                   checked_segment_spacing, clairvoyant_candidate, clairvoyant_key,
                                   clairvoyant_optimum, reintegration_check)
from baselines.known_wind import KnownWind
from baselines.nlp_solve import SolverError
from baselines.optimum_cache import kept_optimum, nominal_key, nominal_optimum, solution_key, solve_key
from baselines.solution import RendezvousSolution
from baselines.solver_defaults import BUDGET_OPTION
from towcable_env.scenario import Scenario
from towcable_env.validation import integer, real_number

__all__ = ["env_ending_optimum", "env_ending_key", "env_ending_plan", "EnvEndingClairvoyantPolicy", "ENV_ENDING",
           "KIND", "PAPER_SLACK", "NO_ACCEPTED_OPTIMUM", "TURBULENT_FALLBACK_ITERATIONS"]

#: The ending the environment checks: the tip on the target at t_f, the rates and the tip's speed free.
ENV_ENDING = {"touchdown": "soft", "max_touchdown_speed": math.inf, "speed_margin": 0.0}
#: The kept optima's kind (:mod:`baselines.optimum_cache`).
KIND = "clairvoyant-env-ending"
#: How far above the paper's J* (margin 0) an optimum of this ending may cost: the flown plan's 1 m margin costs
#: about 5e-4.
PAPER_SLACK = 0.01
#: The status of the :class:`~baselines.nlp_solve.SolverError` raised where no start gave an optimum that both
#: re-integrates and costs at most the paper's J* + :data:`PAPER_SLACK`.
NO_ACCEPTED_OPTIMUM = "No_Accepted_Optimum"
#: IPOPT's iterations in the last start of a turbulent scenario, tried only where the others fail (the solver's
#: default budget is 300: :data:`baselines.solver_defaults.BASE_IPOPT_OPTIONS`).
TURBULENT_FALLBACK_ITERATIONS = 1500


def _checked(scenario, node_count, safety_margin, segment_spacing) -> tuple:
    return (checked_scenario(scenario), integer(node_count, "node_count", minimum=3),
            real_number(safety_margin, "safety_margin (m)", minimum=0.0), checked_segment_spacing(segment_spacing))


def _request(scenario: Scenario, node_count: int, safety_margin: float, segment_spacing: float) -> tuple:
    """The starts, in the order tried, and the common arguments, each start at ``node_count`` nodes on the
    clairvoyant mesh. With turbulence, first warm from this ending's optimum of the scenario's gusts alone (the
    calm cell's episode of the same seed, at the same margin). Then warm from the paper's optimum (margin 0),
    then from the default start's calm-air optimum with the model's own parameters
    (:func:`~baselines.optimum_cache.nominal_optimum`, margin 0). With turbulence, last, the first start again
    with :data:`TURBULENT_FALLBACK_ITERATIONS` IPOPT iterations."""
    wind = scenario.gusts if scenario.turbulence is None else KnownWind.of(scenario, segment_spacing)
    paper = clairvoyant_key(scenario, node_count=node_count, segment_spacing=segment_spacing)
    shipped = nominal_key(safety_margin=0.0)
    options = {"ipopt_options": dict(TURBULENT_IPOPT_OPTIONS)} if scenario.turbulence is not None else {}
    guesses = {paper: functools.partial(clairvoyant_candidate, scenario, node_count=node_count,
                                        segment_spacing=segment_spacing),
               shipped: functools.partial(nominal_optimum, safety_margin=0.0)}
    starts = [dict(guess=paper, node_counts=(node_count,), **options),
              dict(guess=shipped, node_counts=(node_count,), **options)]
    if scenario.turbulence is not None:
        # From the paper's optimum the turbulent solve took 117 IPOPT iterations; from the gusts' own optimum
        # with this ending, 48 to the same J (moderate, seed 3002), and the paper's turbulent solve is not needed.
        gusts_only = dataclasses.replace(scenario, turbulence=None)
        calm = env_ending_key(gusts_only, node_count=node_count, safety_margin=safety_margin,
                              segment_spacing=segment_spacing)  # names the optimum returned, not a start's
        guesses[calm] = functools.partial(env_ending_optimum, gusts_only, node_count=node_count,
                                          safety_margin=safety_margin, segment_spacing=segment_spacing)
        starts.insert(0, dict(guess=calm, node_counts=(node_count,), **options))
        # Last, only where the three fail: the first start with a longer budget. A turbulent solve that ran out of
        # its 300 iterations from every start converged in more (seed 3094, severe); a start appended keeps the
        # others' keys, and so their kept optima.
        starts.append(dict(guess=calm, node_counts=(node_count,),
                           ipopt_options={**TURBULENT_IPOPT_OPTIONS, BUDGET_OPTION: TURBULENT_FALLBACK_ITERATIONS}))
    common = dict(initial_state=scenario.initial_state, target=scenario.target, params=scenario.params, wind=wind,
                  progress=False, safety_margin=safety_margin, **ENV_ENDING)
    return starts, guesses, common


def env_ending_key(scenario: Scenario, *, node_count: int = DEFAULT_NODE_COUNT, safety_margin: float = 0.0,
                   segment_spacing: float = DEFAULT_SEGMENT_SPACING) -> str:
    """The name of :func:`env_ending_optimum`'s result (nothing is solved): what decides which start's optimum
    it returns, each start's key, the paper's optimum's and the checks' settings. A start warm from it names it
    so; it is not kept under it (each start's optimum is kept under its own key)."""
    scenario, node_count, safety_margin, segment_spacing = _checked(scenario, node_count, safety_margin,
                                                                    segment_spacing)
    starts, _, common = _request(scenario, node_count, safety_margin, segment_spacing)
    paper = clairvoyant_key(scenario, node_count=node_count, segment_spacing=segment_spacing)
    return solution_key(KIND + "-accepted", starts=[solve_key(KIND, [start], **common) for start in starts],
                        paper=paper, paper_slack=PAPER_SLACK, rtol=REINTEGRATION_RTOL,
                        max_error_percent=REINTEGRATION_ERROR_PERCENT, tip_miss=REINTEGRATION_TIP_MISS)


def env_ending_optimum(scenario: Scenario, *, node_count: int = DEFAULT_NODE_COUNT, safety_margin: float = 0.0,
                       segment_spacing: float = DEFAULT_SEGMENT_SPACING, cache: bool = True) -> RendezvousSolution:
    """The optimum of ``scenario`` with its wind and parameters known and the environment's ending
    (:data:`ENV_ENDING`); ``.cost`` is J*, the bound on any policy's J in this episode.

    At ``node_count`` nodes on :func:`~baselines.clairvoyant.clairvoyant_optimum`'s mesh. With turbulence,
    first warm from this ending's optimum of the scenario's gusts alone; then (and without turbulence,
    first) warm from the paper's optimum (solved or read); where IPOPT fails, or its optimum does not
    re-integrate (:func:`~baselines.clairvoyant.reintegration_check`), or costs more than the paper's J* +
    :data:`PAPER_SLACK` (where the paper has a sound optimum), the next start: last, warm from the default
    start's calm-air optimum. The first optimum that passes both is returned. ``safety_margin`` (m) raises the
    floors as there. ``cache``: keep each start's result and reuse a kept one (:mod:`baselines.optimum_cache`).
    Raises :class:`~baselines.nlp_solve.SolverError` (status :data:`NO_ACCEPTED_OPTIMUM`) if no start gives
    one.
    """
    scenario, node_count, safety_margin, segment_spacing = _checked(scenario, node_count, safety_margin,
                                                                    segment_spacing)
    starts, guesses, common = _request(scenario, node_count, safety_margin, segment_spacing)
    # The paper's optimum meets this ending too (its rates are zero), so a sound optimum of this ending costs no
    # more than it, up to the margin's few 1e-4: one that does is a poorer local optimum (seed 3084: J 3.486, t_f
    # 46.4 s, against the paper's 2.987). The check holds only where the paper has a sound optimum.
    try:
        paper = clairvoyant_optimum(scenario, node_count=node_count, segment_spacing=segment_spacing)
        most, paper_text = paper.cost + PAPER_SLACK, f"the paper's {paper.cost:.4f}"
    except SolverError as error:
        most, paper_text = math.inf, f"the paper's optimum: {error.status}"
    outcomes = []
    for start in starts:
        try:
            solution = kept_optimum(KIND, [start], guesses=guesses, cache=cache, **common)
        except SolverError as error:
            outcomes.append(f"{start['guess'][:12]}: {error.status}")
            continue
        check = reintegration_check(solution)
        if check["passed"] and solution.cost <= most:
            return solution
        outcomes.append(f"{start['guess'][:12]}: J {solution.cost:.4f} ({paper_text}), re-integrates "
                        f"to {check['max_error_percent']:.3g} % and {check['tip_miss']:.3g} m")
    raise SolverError(f"no start gave an optimum with the environment's ending that re-integrates within "
                      f"{REINTEGRATION_ERROR_PERCENT:g} % and {REINTEGRATION_TIP_MISS:g} m and costs at most the "
                      f"paper's J* + {PAPER_SLACK:g} ({'; '.join(outcomes)})", status=NO_ACCEPTED_OPTIMUM,
                      stage=node_count)


def env_ending_plan(scenario: Scenario, *, safety_margin: float = DEFAULT_FLOWN_MARGIN,
                    node_count: int = DEFAULT_NODE_COUNT, segment_spacing: float = DEFAULT_SEGMENT_SPACING,
                    cache: bool = True) -> RendezvousSolution:
    """The plan :class:`EnvEndingClairvoyantPolicy` flies: :func:`env_ending_optimum` ``safety_margin`` m
    (default 1) above the floors, solved from the same starts as J*'s rather than from J*: on a turbulent mesh
    that second solve took as long as the first."""
    return env_ending_optimum(scenario, node_count=node_count, safety_margin=safety_margin,
                              segment_spacing=segment_spacing, cache=cache)


class EnvEndingClairvoyantPolicy(ClairvoyantPolicy):
    """Each episode's clairvoyant optimum with the environment's own ending (:func:`env_ending_plan`), flown.

    Everything else is :class:`~baselines.clairvoyant.ClairvoyantPolicy`'s: privileged (told the scenario),
    the plan ``safety_margin`` m above the floors, flown open loop or with LQR (``tracking``), and a failed
    solve recorded or raised (``on_failure``).
    """

    def plan(self, scenario: Scenario) -> RendezvousSolution:
        """The plan this policy flies in ``scenario`` (:func:`env_ending_plan` at its margin, kept)."""
        return env_ending_plan(scenario, node_count=self.node_count, safety_margin=self.safety_margin,
                               segment_spacing=self.segment_spacing)

    def __repr__(self) -> str:
        return "EnvEnding" + super().__repr__()
