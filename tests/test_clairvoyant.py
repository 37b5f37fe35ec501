"""The clairvoyant optimum of one episode (``baselines/clairvoyant.py``) and the public scenarios."""
import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import towcable_env  # noqa: F401
from baselines import clairvoyant
from baselines.clairvoyant import (ClairvoyantPolicy, clairvoyant_costs, clairvoyant_key, clairvoyant_optimum,
                                   clairvoyant_plan)
from baselines.known_wind import KnownWind
from baselines.nlp_solve import SolverError
from baselines.scenario_policies import ScenarioPolicy
from baselines.solution import RendezvousSolution
from towcable_env.gusts import GustSchedule
from towcable_env.vector_env import CableRendezvousVectorEnv
from checks import fly_episode

SEED = 1003  # one gust (0.5 s of solving)




@pytest.fixture(scope="module")
def scenario():
    env = gym.make("CableRendezvous-v0")
    env.reset(seed=SEED)
    return env.unwrapped.scenario


def test_vector_env_exposes_the_single_envs_scenarios(scenario):
    envs = CableRendezvousVectorEnv(num_envs=2)
    envs.reset(seed=[SEED, SEED + 1])
    first = envs.scenarios[0]
    assert first.gusts == scenario.gusts and first.params == scenario.params
    np.testing.assert_array_equal(first.initial_state, scenario.initial_state)
    np.testing.assert_array_equal(first.target, scenario.target)


def test_clairvoyant_replay_touches_down_on_the_target(scenario):
    best = clairvoyant_optimum(scenario)
    assert best.wind == scenario.gusts and len(best.segment_starts) > 1
    info = fly_episode(best.as_policy(), SEED)
    # 0.014 m reached; with docs/model.md's exact floors (no safety margin) the replay may fail the pull-out check.
    assert info["termination_reason"] == "touchdown" and info["miss_distance"] < 0.05


def test_clairvoyant_cost_is_mesh_converged(scenario):
    coarse = clairvoyant_optimum(scenario, cache=False)
    fine = clairvoyant_optimum(scenario, node_count=135, cache=False)
    assert abs(fine.cost - coarse.cost) < 1e-6  # 90 -> 135 nodes: 7e-8 reached (the bar: 1e-4)


def test_clairvoyant_cost_is_below_the_trackers(scenario):
    best = clairvoyant_optimum(scenario)
    info = fly_episode(ScenarioPolicy("lqr"), SEED)
    assert info["is_success"] and 0.0 < info["cost_J"] - best.cost < 0.03  # 0.0074 reached


def test_clairvoyant_costs_reads_the_kept_optimum_back(scenario):
    (entry,) = clairvoyant_costs([scenario], processes=1, progress=False)
    assert entry["cost"] == clairvoyant_optimum(scenario).cost and entry["status"] == "Solve_Succeeded"


def test_an_optimum_that_does_not_reintegrate_gives_way_to_a_start_that_does(scenario, monkeypatch):
    best = clairvoyant_optimum(scenario)
    assert clairvoyant.reintegration_check(best)["passed"]
    checked = []

    def best_fails(solution):  # the best of the starts fails; each start solved alone passes
        checked.append(solution.cost)
        return {"max_error_percent": 63.0, "tip_miss": 158.0, "passed": len(checked) > 1}

    monkeypatch.setattr(clairvoyant, "reintegration_check", best_fails)
    sound = clairvoyant_optimum(scenario, cache=False)  # kept, this call would not check again (0.5 s a solve)
    # The best, then each start alone: warm from the episode's calm-air optimum at 90 nodes and by 30 -> 60 -> 90.
    assert len(checked) == 3
    assert sound.cost == min(checked[1:]) and abs(sound.cost - best.cost) < 1e-6  # the same optimum, found alone


def test_the_papers_optimum_that_whipped_the_upper_link_now_reintegrates():
    from agents.robustness import cell_kwargs

    env = gym.make("CableRendezvous-v0", **cell_kwargs("none", "on"))
    env.reset(seed=3096)  # calm, model error: the best start's optimum is 63 % off and ends 158 m from the target
    scenario = env.unwrapped.scenario
    candidate = clairvoyant.clairvoyant_candidate(scenario)
    assert not clairvoyant.reintegration_check(candidate)["passed"]
    best = clairvoyant_optimum(scenario)
    check = clairvoyant.reintegration_check(best)
    assert check["max_error_percent"] < 0.01 and check["tip_miss"] < 1e-3  # 0.0012 % and 9e-5 m reached
    # Another start's optimum, alone: dearer, since the whip the nodes did not resolve was cheap (3.0660 against
    # 3.0157 reached, t_f 42.1 against 39.1 s).
    assert candidate.cost < best.cost < candidate.cost + 0.1 and best.final_time > candidate.final_time


def test_no_optimum_that_reintegrates_is_an_error(turbulent, monkeypatch):
    scenario, best = turbulent
    monkeypatch.setattr(clairvoyant, "reintegration_check",
                        lambda solution: {"max_error_percent": 63.0, "tip_miss": 158.0, "passed": False})
    with pytest.raises(SolverError, match="re-integrates within 10 % and 0.5 m .*63 % and 158 m") as error:
        clairvoyant_optimum(scenario, cache=False)  # one start (warm from the gusts' optimum): nothing else to try
    assert error.value.status == clairvoyant.NOT_REINTEGRATED


def test_clairvoyant_rejects_what_is_not_a_scenario():
    with pytest.raises(ValueError, match="Scenario"):
        clairvoyant_optimum({"gusts": "paper"})
    with pytest.raises(ValueError, match="node_count"):
        clairvoyant_optimum(_any_scenario(), node_count=2)


def _any_scenario():
    env = gym.make("CableRendezvous-v0")
    env.reset(seed=0)
    return env.unwrapped.scenario


def test_scenario_policy_flies_a_random_target_and_start():
    info = fly_episode(ScenarioPolicy("lqr"), 2001, randomize_target=True, randomize_initial_state=True, gusts="none")
    assert info["is_success"] and info["miss_distance"] < 0.05


# -- turbulence known in advance ---------------------------------------------------------

TURBULENT = {"light": 3001, "moderate": 3002}  # one gust each; J* in 2-4 s, its 1.5x refinement in 7-10 s


def _turbulent_scenario(level, seed=None):
    env = gym.make("CableRendezvous-v0", turbulence=level)
    env.reset(seed=TURBULENT[level] if seed is None else seed)
    return env.unwrapped.scenario


def _fly_scenario(policy, level, seed):
    return fly_episode(policy, seed, turbulence=level, tell_scenario=True)


@pytest.fixture(scope="module")
def turbulent():
    scenario = _turbulent_scenario("moderate")
    return scenario, clairvoyant_optimum(scenario)


def test_turbulent_optimum_reintegrates_to_its_nodes(turbulent):
    scenario, best = turbulent
    # Equal, not the same object: another test may have solved this realization first (the in-memory cache).
    assert isinstance(best.wind, KnownWind) and best.wind == KnownWind.of(scenario)
    assert len(best.segment_starts) >= 40.0 / best.wind.segment_spacing
    # DOP853 in the scenario's exact wind (gusts and the realization) under the plan's control.
    check = best.verify(rtol=1e-8)
    assert check["max_error_percent"] < 0.3 and check["tip_miss"] < 0.03  # 0.14 % and 0.0064 m reached


@pytest.mark.parametrize("level", sorted(TURBULENT))
def test_turbulent_optimum_is_mesh_converged(level):
    scenario = _turbulent_scenario(level)
    coarse = clairvoyant_optimum(scenario)
    fine = clairvoyant_optimum(scenario, node_count=135, segment_spacing=clairvoyant.DEFAULT_SEGMENT_SPACING / 1.5,
                               cache=False)
    assert fine.nodes.size > 1.3 * coarse.nodes.size
    assert abs(fine.cost - coarse.cost) < 3e-4  # 7.3e-5 (light) and 5.9e-5 (moderate) reached


def test_turbulent_cost_is_below_the_trackers(turbulent):
    scenario, best = turbulent
    info = _fly_scenario(ScenarioPolicy("lqr"), "moderate", TURBULENT["moderate"])
    assert info["is_success"] and 0.0 < info["cost_J"] - best.cost < 0.15  # 0.049 reached


def test_the_kept_optimum_is_the_realizations_own(turbulent, tmp_path):
    scenario, best = turbulent
    other = _turbulent_scenario("moderate", seed=TURBULENT["moderate"] + 1)
    assert other.turbulence.knots.shape == scenario.turbulence.knots.shape
    swapped = dataclasses.replace(scenario, turbulence=other.turbulence)  # the same gusts, another realization
    assert clairvoyant_key(swapped) != clairvoyant_key(scenario)
    assert clairvoyant_key(dataclasses.replace(scenario)) == clairvoyant_key(scenario)
    assert clairvoyant_key(scenario, segment_spacing=2.0) != clairvoyant_key(scenario)
    path = tmp_path / "turbulent.npz"
    best.save(path)
    back = RendezvousSolution.load(path)
    assert back.wind == best.wind and back.wind.turbulence.knots.tobytes() == best.wind.turbulence.knots.tobytes()
    assert back.wind != KnownWind.of(other)


def test_the_free_segments_interpolant_reproduces_the_realization():
    wind = KnownWind.of(_turbulent_scenario("severe", seed=3000))
    error = wind.interpolant_error()
    sigma = wind.turbulence.parameters.sigma_w
    assert np.all(error[:2] < 3e-4 * sigma) and np.all(error[2:] < 2e-3)  # 1.07e-3 m/s and m/s^2 at sigma 7.07 m/s


def test_clairvoyant_policy_flies_a_turbulent_episode(turbulent):
    scenario, best = turbulent
    policy = ClairvoyantPolicy()
    info = _fly_scenario(policy, "moderate", TURBULENT["moderate"])
    plan = clairvoyant_plan(scenario)
    assert info["is_success"] and info["miss_distance"] < 0.05  # 0.0095 m reached
    assert best.cost < plan.cost < best.cost + 2e-3  # the flown plan keeps 1 m from the floors: 6.2e-4 more
    assert abs(info["cost_J"] - plan.cost) < 0.0065 + 1e-3  # 0.0060: the env charges the whole last 0.1 s step
    assert not policy.failures


def test_clairvoyant_policy_records_a_failed_solve(monkeypatch):
    def fail(*args, **kwargs):
        raise SolverError("IPOPT failed at N=90: Maximum_Iterations_Exceeded", status="Maximum_Iterations_Exceeded")

    monkeypatch.setattr(clairvoyant, "clairvoyant_plan", fail)
    scenario = _turbulent_scenario("light")
    env = gym.make("CableRendezvous-v0", turbulence="light")
    observation, _ = env.reset(seed=TURBULENT["light"])
    policy = ClairvoyantPolicy()
    with pytest.warns(RuntimeWarning, match="zero control"):
        action, _ = policy.predict(observation, scenarios=scenario)
    assert np.all(action == 0.0) and policy.failures[0]["status"] == "Maximum_Iterations_Exceeded"
    with pytest.raises(SolverError):
        ClairvoyantPolicy(on_failure="raise").predict(observation, scenarios=scenario)


def test_clairvoyant_policy_rejects_bad_input():
    scenario = _turbulent_scenario("light")
    env = gym.make("CableRendezvous-v0", turbulence="light")
    observation, _ = env.reset(seed=TURBULENT["light"])
    with pytest.raises(ValueError, match="privileged"):
        ClairvoyantPolicy().predict(observation)
    with pytest.raises(ValueError, match="Scenario"):
        ClairvoyantPolicy().predict(observation, scenarios="paper")
    shifted = dataclasses.replace(scenario, target=scenario.target + np.array([50.0, 0.0]))
    with pytest.raises(ValueError, match="target"):
        ClairvoyantPolicy().predict(observation, scenarios=shifted)
    moved = dataclasses.replace(scenario, initial_state=scenario.initial_state + np.eye(10)[5])
    with pytest.raises(ValueError, match="initial state"):
        ClairvoyantPolicy().predict(observation, scenarios=moved)
    for bad, match in (({"tracking": "pid"}, "tracking"), ({"on_failure": "ignore"}, "on_failure"),
                       ({"safety_margin": -1.0}, "safety_margin"), ({"segment_spacing": 0.1}, "segment_spacing")):
        with pytest.raises(ValueError, match=match):
            ClairvoyantPolicy(**bad)
    with pytest.raises(ValueError, match="segment_spacing"):
        clairvoyant_optimum(scenario, segment_spacing=0.0)


def test_known_wind_rejects_bad_input():
    scenario = _turbulent_scenario("light")
    with pytest.raises(ValueError, match="GustSchedule"):
        KnownWind("paper", scenario.turbulence)
    with pytest.raises(ValueError, match="aircraft_lag"):
        KnownWind(GustSchedule(), scenario.turbulence)  # the gusts' instant push, the turbulence's lags
    with pytest.raises(ValueError, match="forcing"):
        KnownWind(scenario.gusts, scenario.turbulence, forcing="exact")
    with pytest.raises(ValueError, match="no turbulence"):
        KnownWind(scenario.gusts).turbulence_function()
