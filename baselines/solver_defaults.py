"""The pseudospectral solver's own settings: IPOPT's options per stage, the mesh rules, the margins.

Every solve shares them beyond its arguments (:func:`baselines.pseudospectral.solve_rendezvous`,
:class:`baselines.rendezvous_problem.RendezvousProblem`); :func:`solver_settings` lists the ones
a kept optimum's key must hold (:mod:`baselines.optimum_cache`).
"""
from __future__ import annotations

from baselines.transcription import TOUCHDOWNS, free_fractions
from towcable_env.delivery_env import DELIVERY_SPEED_LIMIT

__all__ = ["DEFAULT_SAFETY_MARGIN", "BUDGET_OPTION", "DEFAULT_RESOLVE_ITERATIONS", "TIMEOUT_STATUS", "MIN_SEGMENT_NODES", "MAX_RESPLITS", "DEFAULT_SPEED_MARGIN",
           "DEFAULT_MAX_TOUCHDOWN_SPEED", "SUCCESS_STATUSES", "BASE_IPOPT_OPTIONS", "WARM_IPOPT_OPTIONS",
           "FIRST_STAGE_FALLBACK", "solver_settings"]

# The optimum rides the pull-out bound at t_f, and the environment checks it exactly at
# touchdown: a solution on the bound to IPOPT's tolerance (99.99998 m) replayed there
# (0.1 s holds, gusts) fails the check half the time. The aircraft's bounds are
# tightened by this much (m) unless solve_rendezvous is told otherwise.
DEFAULT_SAFETY_MARGIN = 1.0
# A segment of a wind-split mesh gets nodes in proportion to its share of the flight,
# but at least this many: on the paper's gusts 10 or 14 nodes in the first 2.5 s (the hanging
# cable's fast start) end in other, worse optima (J 3.173, 2.991); 20 and more agree to 1e-10.
MIN_SEGMENT_NODES = 20
# How often a wind-split mesh is re-split when the optimum's final time moves past a gust edge.
MAX_RESPLITS = 4

# A soft touchdown's speed bound is tightened by this much (m/s) unless told otherwise:
# the optimum rides it, and the environment checks the limit exactly at the crossing.
DEFAULT_SPEED_MARGIN = 0.5
# The delivery's limit (m/s) when touchdown="soft" is asked without one: CableDelivery-v0's.
DEFAULT_MAX_TOUCHDOWN_SPEED = DELIVERY_SPEED_LIMIT

SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
# A receding-horizon re-solve is bounded by IPOPT iterations, not seconds, so that an episode is the same
# on any machine under any load. With max_wall_time NMPC's study episodes moved with the load (calm air,
# physics randomized: of 200 flown beside other heavy jobs, 32 ended elsewhere than flown quietly, 8 changed
# success; seed 3154 missed by 5.9 m against 1.9 m); with max_cpu_time still 4 of 1,125 (solves ending near
# the 1 s budget timed out or not by jitter). 50 iterations fit the 1 s re-solve period here: re-solves in
# the light and severe cells (839 of NMPC, 455 of the adaptive NMPC, physics randomized) took 0.011-0.022
# processor s per iteration, and succeeded within 40 iterations but for 3 (45, 67, 90).
#: The IPOPT option that bounds a receding-horizon re-solve (its budget, iterations).
BUDGET_OPTION = "max_iter"
#: The iterations a receding-horizon re-solve may take (about 0.5-1 s of one core of the reference machine).
DEFAULT_RESOLVE_ITERATIONS = 50
#: IPOPT's status of a solve that ran past :data:`BUDGET_OPTION`.
TIMEOUT_STATUS = "Maximum_Iterations_Exceeded"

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
