"""The clairvoyant optimum: the best flight of one episode, its gusts known in advance.

No policy that sees only the present can do better than the optimum that knows the
episode's whole wind beforehand, so its cost ``J*`` is a per-episode lower bound and
``J - J*`` (regret) says how far a policy is from the best flight of that very episode,
where the success rate cannot tell policies apart.

``scenario`` is what the environment exposes as ``env.unwrapped.scenario`` (the vector
env: ``envs.scenarios[i]``): a :class:`towcable_env.scenario.Scenario` with the initial
state, the target, the gust schedule and the physical parameters. The optimum is
:func:`baselines.pseudospectral.solve_rendezvous` with ``wind=scenario.gusts``: the mesh
split into LGL segments at the gusts' onsets and ends (one polynomial across a gust's
kink misses by metres when replayed), started from the episode's calm-air optimum.

By default it is docs/model.md's problem exactly (``safety_margin=0``: the 100 m floors
themselves), so that ``J*`` is a true lower bound for any policy the environment counts
as flying legally; its replay rides the pull-out bound and may fail that check while
still touching the target.

    >>> env = gym.make("CableRendezvous-v0"); env.reset(seed=1000)      # doctest: +SKIP
    >>> best = clairvoyant_optimum(env.unwrapped.scenario)              # doctest: +SKIP
    >>> best.cost                                                        # doctest: +SKIP
"""
from __future__ import annotations

import concurrent.futures
import functools
import multiprocessing
import os

from tqdm.auto import tqdm

from baselines.nlp_solve import SolverError
from baselines.optimum_cache import kept_optimum, nominal_key, nominal_optimum
from baselines.solution import RendezvousSolution
from baselines.worker_processes import worker_initializer
from towcable_env.scenario import Scenario
from towcable_env.validation import integer

__all__ = ["clairvoyant_optimum", "clairvoyant_costs", "DEFAULT_NODE_COUNT"]

#: Nodes of the wind-split mesh (each segment at least 20): J* moved by less than 1e-5
#: from 90 to 135 nodes on the random-gust seeds 1000-1005.
DEFAULT_NODE_COUNT = 90
#: The coarser meshes of the continuation start (then ``node_count``).
CONTINUATION_NODE_COUNTS = (30, 60)


def _check_scenario(scenario) -> Scenario:
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a towcable_env.scenario.Scenario (env.unwrapped.scenario), got "
                         f"{type(scenario).__name__}")
    if scenario.turbulence is not None:
        raise ValueError("the clairvoyant optimum knows the gusts, not turbulence: this scenario has a Dryden "
                         "realization (make the env without turbulence)")
    return scenario


def clairvoyant_optimum(scenario: Scenario, *, node_count: int = DEFAULT_NODE_COUNT, safety_margin: float = 0.0,
                        cache: bool = True) -> RendezvousSolution:
    """The optimum of ``scenario`` with its gusts and parameters known; ``.cost`` is J*.

    The best of several starts, each warm from a calm-air optimum (solved with the
    scenario's parameters): ``node_count`` nodes from the optimum of the same start and
    target; the continuation 30 -> 60 -> ``node_count`` from it; and, for a start other
    than the default one, ``node_count`` nodes from the default start's optimum. The
    wind-split problem has local optima: on the random start of seed 2022 these three
    ended at J 3.148, 2.952 and 3.000, while NMPC flew it for 3.039. ``cache``: keep
    the result (in memory and on disk, :mod:`baselines.optimum_cache`) and reuse a kept
    one. Raises :class:`~baselines.pseudospectral.SolverError` when every start fails.
    """
    scenario = _check_scenario(scenario)
    node_count = integer(node_count, "node_count", minimum=3)
    # The starts name their calm-air optima by key (kept_optimum solves those on a miss only).
    nominal = nominal_key(scenario.initial_state, scenario.target, scenario.params, safety_margin=safety_margin)
    default = nominal_key(params=scenario.params, safety_margin=safety_margin)
    starts = [dict(guess=nominal, node_counts=(int(node_count),))]
    if node_count > CONTINUATION_NODE_COUNTS[-1]:
        starts.append(dict(guess=nominal, node_counts=CONTINUATION_NODE_COUNTS + (int(node_count),)))
    if default != nominal:
        starts.append(dict(guess=default, node_counts=(int(node_count),)))
    guesses = {nominal: functools.partial(nominal_optimum, scenario.initial_state, scenario.target, scenario.params,
                                          safety_margin=safety_margin),
               default: functools.partial(nominal_optimum, params=scenario.params, safety_margin=safety_margin)}
    return kept_optimum("clairvoyant", starts, guesses=guesses, cache=cache, initial_state=scenario.initial_state,
                        target=scenario.target, params=scenario.params, wind=scenario.gusts, progress=False,
                        safety_margin=float(safety_margin))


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
    scenarios = [_check_scenario(s) for s in scenarios]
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
