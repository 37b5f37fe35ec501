"""The baselines re-planned on N links: the N-link optimum replayed and tracked on the full observation."""
import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from agents.compare import MARGIN_LQR, TIP_WEIGHT_LQR
from agents.fidelity import COUNTERPARTS
from agents.robustness import OPTIONAL_ROWS
from baselines.chain_optimum import ChainSolution, chain_state_scale
from baselines.chain_policies import ChainOptimumPolicy, ChainTracker, chain_optimum, tip_jacobian
from baselines.lqr import LQRTracker
from baselines.optimum_cache import nominal_optimum
from checks import fly_episode
from towcable_env import model
from towcable_env.chain import chain_tip_position



def test_the_three_link_optimum_replayed_on_three_links_lands_on_the_target():
    info = fly_episode(ChainOptimumPolicy("open-loop"), 0, cable_links=3, observation="full", gusts="none")
    assert info["is_success"] and info["miss_distance"] < 0.03  # 26 mm reached (0.1 s holds of the optimum)
    info = fly_episode(ChainOptimumPolicy("lqr"), 0, cable_links=3, observation="full", gusts="none")
    assert info["is_success"] and info["miss_distance"] < 0.05  # 19 mm reached


def test_the_tip_weighted_tracker_aims_the_tip_at_the_target():
    # The two-link study's tuned tracker on three links, about the three-link optimum with its 30 m margin.
    policy = ChainOptimumPolicy("lqr", safety_margin=MARGIN_LQR, terminal_tip_weight=TIP_WEIGHT_LQR)
    info = fly_episode(policy, 0, cable_links=3, observation="full", gusts="none")
    assert info["is_success"] and info["miss_distance"] < 2e-3  # 0.8 mm reached (19 mm without the tip weight)


def test_on_two_links_the_discrete_tracker_is_the_continuous_one_discretized():
    # About the kept two-link optimum the gains every 0.1 s are the continuous tracker's (baselines.lqr) to the
    # zero-order hold's O(h) difference; its terminal weight started at S instead of S / h was off by 98 % at the end.
    kept = nominal_optimum(safety_margin=MARGIN_LQR)
    solution = ChainSolution(**{f.name: getattr(kept, f.name) for f in dataclasses.fields(kept)}, links=2)
    for weight in (0.0, TIP_WEIGHT_LQR):
        discrete = ChainTracker(solution, 0.1, terminal_tip_weight=weight)
        continuous = LQRTracker(kept, terminal_tip_weight=weight)
        for t in (0.0, 10.0, 20.0, 30.0, 38.0, 40.0, 41.0):
            gain = np.asarray(continuous.gain(t))
            assert np.linalg.norm(discrete.gains[round(t / 0.1)] - gain) < 0.3 * np.linalg.norm(gain)  # 0.21 reached


def test_the_tip_jacobian_is_the_tip_positions_derivative():
    solution = chain_optimum(3)
    scale = chain_state_scale(3)
    state_nd = solution.state_at(np.array([30.0]))[0] / scale
    jacobian = np.asarray(tip_jacobian(3, solution.params)(state_nd))
    step = 1e-6
    columns = [(chain_tip_position((state_nd + step * e) * scale, 3, solution.params)
                - chain_tip_position((state_nd - step * e) * scale, 3, solution.params)) / (2 * step * model.LENGTH_SCALE)
               for e in np.eye(state_nd.size)]
    np.testing.assert_allclose(jacobian, np.stack(columns, axis=1), atol=1e-8)  # 1e-10 reached (central differences)


def test_the_tuned_rows_label_and_settings_are_the_two_link_tuned_trackers():
    label, policy = OPTIONAL_ROWS["chain-lqr-tuned"]()
    assert COUNTERPARTS[label] == f"LQR ({MARGIN_LQR:g} m margin, tip weight {TIP_WEIGHT_LQR:g})"
    assert (policy.safety_margin, policy.terminal_tip_weight) == (MARGIN_LQR, TIP_WEIGHT_LQR)
    assert repr(policy) == "ChainOptimumPolicy(kind='lqr', control_period=0.1, safety_margin=30, terminal_tip_weight=1e+06)"
    with pytest.raises(ValueError, match="terminal_tip_weight .* needs kind 'lqr'"):
        ChainOptimumPolicy("open-loop", terminal_tip_weight=1.0)
    with pytest.raises(ValueError, match="terminal_tip_weight"):
        ChainTracker(chain_optimum(3), terminal_tip_weight=-1.0)


def test_the_tracker_has_no_feedback_on_the_plan_and_corrects_a_deviation():
    solution = chain_optimum(3)
    tracker = ChainTracker(solution)
    at = np.array([0.0, 10.0, 20.0])
    states = solution.state_at(at)
    np.testing.assert_allclose(tracker.control(states, at), tracker.controls[[0, 100, 200]], atol=1e-12)
    pushed = states.copy()
    pushed[:, 1] -= 20.0  # the aircraft 20 m low: it is told to climb (u2 up)
    assert np.all(tracker.control(pushed, at)[:, 1] > tracker.controls[[0, 100, 200], 1])


def test_the_policy_reads_the_link_count_off_the_full_observation():
    policy = ChainOptimumPolicy("open-loop")
    assert repr(policy) == "ChainOptimumPolicy(kind='open-loop', control_period=0.1)"
    assert ChainOptimumPolicy.env_kwargs == {"observation": "full"}
    with pytest.raises(ValueError, match="full observation"):
        policy.predict(np.zeros(17, dtype=np.float32))
    with pytest.raises(ValueError, match="kind must be one of"):
        ChainOptimumPolicy("mpc")
    env = gym.make("CableRendezvous-v0", cable_links=3, observation="full")
    observation, _ = env.reset(seed=0)
    single, _ = policy.predict(observation)
    batch, _ = policy.predict(np.stack([observation, observation]))
    assert single.shape == (3,) and batch.shape == (2, 3) and np.array_equal(batch[0], single)
