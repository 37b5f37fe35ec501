"""The clairvoyant optimum with the environment's own ending (``baselines/env_ending.py``): the bound on J."""
import dataclasses
import math

import gymnasium as gym
import pytest

import towcable_env  # noqa: F401
from agents.robustness import cell_kwargs
from baselines import clairvoyant
from baselines.clairvoyant import (TURBULENT_IPOPT_OPTIONS, clairvoyant_key, clairvoyant_optimum, clairvoyant_plan,
                                   reintegration_check)
from baselines.env_ending import (ENV_ENDING, NO_ACCEPTED_OPTIMUM, EnvEndingClairvoyantPolicy, env_ending_key,
                                  env_ending_optimum, env_ending_plan)
from baselines.known_wind import KnownWind
from baselines.nlp_solve import SolverError
from baselines.pseudospectral import solve_rendezvous
from baselines.scenario_policies import ScenarioPolicy
from checks import fly_episode

# The study's first calm seed without model error; its open loop lands 0.0044 below the paper replay's J.
CALM_SEED = 3020
# Moderate turbulence. Not the clairvoyant tests' seed 3002: there the first start of its gusts' own optimum ran
# about 9 minutes without an optimum before the next start solved it in 9 s (this test: 485 s in the CI; on seed
# 3000, 91 s in a fresh-cache run of the whole suite).
TURBULENT_SEED = 3000


def _fly(policy, seed):
    return fly_episode(policy, seed, tell_scenario=True, **cell_kwargs("none", "off"))


@pytest.fixture(scope="module")
def calm():
    env = gym.make("CableRendezvous-v0", **cell_kwargs("none", "off"))
    env.reset(seed=CALM_SEED)
    scenario = env.unwrapped.scenario
    return scenario, env_ending_optimum(scenario)


def test_the_env_ending_frees_the_rates_and_costs_less(calm):
    scenario, best = calm
    paper = clairvoyant_optimum(scenario)
    assert ENV_ENDING["max_touchdown_speed"] == math.inf
    # 2.8678 against 2.9847, 38.1 against 41.4 s reached: the paper's zero rates cost 0.117 of J.
    assert paper.cost - 0.2 < best.cost < paper.cost - 0.05 and best.final_time < paper.final_time - 1.0
    final = best.states[-1]
    # The reel still reels in at touchdown (-12.1 m/s reached), the upper link on its 10 m shortest.
    assert final[9] < -5.0 and abs(final[4] - 10.0) < 1e-3


def test_the_env_ending_is_mesh_converged(calm):
    scenario, best = calm
    fine = env_ending_optimum(scenario, node_count=135, cache=False)
    assert abs(fine.cost - best.cost) < 1e-4  # 90 -> 135 nodes


def test_the_env_ending_bounds_a_landing_the_papers_does_not(calm):
    scenario, best = calm
    info = _fly(ScenarioPolicy("open-loop"), CALM_SEED)
    assert info["is_success"]
    replay = _fly(clairvoyant.ClairvoyantPolicy(), CALM_SEED)
    assert replay["is_success"] and info["cost_J"] < replay["cost_J"] - 1e-3  # below the paper's replay
    assert info["cost_J"] > best.cost + 0.05  # above the env's ending's J*


def test_the_env_ending_replay_lands_and_costs_its_plan(calm):
    scenario, best = calm
    policy = EnvEndingClairvoyantPolicy()
    info = _fly(policy, CALM_SEED)
    plan = env_ending_plan(scenario)
    assert info["is_success"] and info["miss_distance"] < 0.1  # 0.044 m reached
    assert best.cost < plan.cost < best.cost + 2e-3  # 1 m above the floors: 4.8e-4 more reached
    assert abs(info["cost_J"] - plan.cost) < 0.01  # the env charges the whole last 0.1 s step: 0.0058 reached
    assert not policy.failures and repr(policy).startswith("EnvEndingClairvoyantPolicy(")


def test_the_turbulent_env_ending_is_mesh_converged():
    env = gym.make("CableRendezvous-v0", **cell_kwargs("moderate", "off"))
    env.reset(seed=TURBULENT_SEED)
    scenario = env.unwrapped.scenario
    coarse = env_ending_optimum(scenario)
    assert coarse.cost < clairvoyant_optimum(scenario).cost - 0.05
    # Refined, warm from the coarse optimum: segments of 1.5 s for 3 s, 180 nodes for 90 (on seed 3002's fine mesh,
    # from the paper's optimum, IPOPT stopped at a local optimum 0.046 higher: the module's docstring says so).
    fine = solve_rendezvous(guess=coarse, node_counts=(180,), wind=KnownWind.of(scenario, 1.5),
                            initial_state=scenario.initial_state, target=scenario.target, params=scenario.params,
                            safety_margin=0.0, progress=False, ipopt_options=dict(TURBULENT_IPOPT_OPTIONS),
                            **ENV_ENDING)
    assert fine.nodes.size > 1.4 * coarse.nodes.size  # 798 against 546
    # 5.2e-4 reached, upward: the finer segments resolve more of the turbulence (2 s segments: 1.3e-4).
    assert 0.0 < fine.cost - coarse.cost < 1e-3


def test_the_env_ending_has_keys_of_its_own(calm):
    scenario, _ = calm
    key = env_ending_key(scenario)
    assert key != clairvoyant_key(scenario) and key == env_ending_key(dataclasses.replace(scenario))
    assert env_ending_key(scenario, safety_margin=1.0) != key
    assert env_ending_plan(scenario).cost != clairvoyant_plan(scenario).cost


def test_an_optimum_dearer_than_the_papers_is_not_returned(calm, monkeypatch):
    scenario, best = calm
    from baselines import env_ending

    monkeypatch.setattr(env_ending, "PAPER_SLACK", -1.0)  # every optimum of this ending is then too dear
    with pytest.raises(SolverError, match="costs at most the paper's") as error:
        env_ending_optimum(scenario)
    assert error.value.status == NO_ACCEPTED_OPTIMUM


def test_the_env_ending_rejects_bad_input(calm):
    scenario, _ = calm
    with pytest.raises(ValueError, match="Scenario"):
        env_ending_optimum({"gusts": "paper"})
    with pytest.raises(ValueError, match="node_count"):
        env_ending_optimum(scenario, node_count=2)
    with pytest.raises(ValueError, match="safety_margin"):
        env_ending_plan(scenario, safety_margin=-1.0)


def test_an_optimum_that_does_not_reintegrate_is_not_returned(calm, monkeypatch):
    scenario, best = calm
    assert reintegration_check(best)["passed"]
    from baselines import env_ending

    checked = []

    def first_fails(solution):
        checked.append(solution.cost)
        return {"max_error_percent": 60.0, "tip_miss": 150.0, "passed": len(checked) > 1}

    monkeypatch.setattr(env_ending, "reintegration_check", first_fails)  # the paper's optimum is checked there
    fallback = env_ending_optimum(scenario)  # the default start's optimum warms the second start
    assert checked[0] == best.cost and fallback.cost == checked[1] and abs(fallback.cost - best.cost) < 1e-3
    monkeypatch.setattr(env_ending, "reintegration_check",
                        lambda solution: {"max_error_percent": 60.0, "tip_miss": 150.0, "passed": False})
    with pytest.raises(SolverError, match="re-integrates") as error:
        env_ending_optimum(scenario)
    assert error.value.status == NO_ACCEPTED_OPTIMUM


def test_without_a_sound_paper_optimum_there_is_no_cost_check(calm, monkeypatch):
    scenario, best = calm
    from baselines import env_ending

    def unsound(*args, **kwargs):
        raise SolverError("no optimum of 'clairvoyant' re-integrates", status="Not_Reintegrated")

    monkeypatch.setattr(env_ending, "clairvoyant_optimum", unsound)
    monkeypatch.setattr(env_ending, "PAPER_SLACK", -1.0)  # would reject every optimum, had the paper one
    assert env_ending_optimum(scenario).cost == best.cost  # kept: the paper's start is not solved again


def test_a_turbulent_optimum_that_runs_out_of_iterations_everywhere_gets_a_longer_budget(monkeypatch):
    """Where every start runs out of IPOPT's 300 iterations (seed 3094 of severe air, once), a last start, the
    first one with TURBULENT_FALLBACK_ITERATIONS, is tried; calm air has no such start. The solves are stubbed."""
    from types import SimpleNamespace

    from baselines import env_ending
    from baselines.solver_defaults import TIMEOUT_STATUS

    tried = []

    def stubbed(kind, starts, **kwargs):
        (start,) = starts
        tried.append(start)
        if start.get("ipopt_options", {}).get("max_iter") == env_ending.TURBULENT_FALLBACK_ITERATIONS:
            return SimpleNamespace(cost=2.7)
        raise SolverError("stubbed", status=TIMEOUT_STATUS)

    def no_paper_optimum(*args, **kwargs):
        raise SolverError("stubbed", status=TIMEOUT_STATUS)

    monkeypatch.setattr(env_ending, "kept_optimum", stubbed)
    monkeypatch.setattr(env_ending, "clairvoyant_optimum", no_paper_optimum)
    monkeypatch.setattr(env_ending, "reintegration_check", lambda solution: {"passed": True})
    env = gym.make("CableRendezvous-v0", **cell_kwargs("severe", "off"))
    env.reset(seed=3094)
    turbulent = env.unwrapped.scenario
    assert env_ending_plan(turbulent).cost == 2.7
    assert len(tried) == 4
    assert tried[-1]["guess"] == tried[0]["guess"] and tried[-1]["node_counts"] == tried[0]["node_counts"]
    assert tried[-1]["ipopt_options"] == {**TURBULENT_IPOPT_OPTIONS, "max_iter": 1500}
    assert all("max_iter" not in start["ipopt_options"] for start in tried[:-1])
    tried.clear()
    with pytest.raises(SolverError) as error:
        env_ending_plan(dataclasses.replace(turbulent, turbulence=None))
    assert error.value.status == NO_ACCEPTED_OPTIMUM and "Maximum_Iterations_Exceeded" in str(error.value)
    assert len(tried) == 2 and all("max_iter" not in start.get("ipopt_options", {}) for start in tried)
