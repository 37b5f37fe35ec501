"""The baselines as SB3-style policies (``baselines/policies.py``), flown in ``CableRendezvous-v0``.

One coarse solve (N = 30 -> 50, ~1 s) per session (conftest.py). The first environment step
compiles the Numba kernel (~15 s when no other test has yet); each episode then
takes ~0.4 s.
"""
import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import towcable_env  # noqa: F401  (registers the ids)
from baselines.lqr import LQRPolicy
from baselines.policies import BaselinePolicy, OpenLoopPolicy
from towcable_env import model
from towcable_env.observation import OBSERVATION_DIM, observation_from_state


def fly(policy, gusts: str) -> dict:
    """One episode of ``policy`` from the paper's start; the last ``info``."""
    env = gym.make("CableRendezvous-v0", gusts="none")
    observation, info = env.reset(seed=0, options={"gusts": gusts})
    while True:
        action, _ = policy.predict(observation, deterministic=True)
        observation, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            env.close()
            return info


def nominal_observation(solution, t):
    return observation_from_state(solution.state_at(t), t, solution.target, solution.params)


def test_replayed_optimum_touches_down_on_the_target_and_period_averaging_beats_sampling(solution):
    info = fly(OpenLoopPolicy(solution), "none")
    assert info["termination_reason"] == "touchdown"
    assert info["miss_distance"] < 0.05, info["miss_distance"]  # 0.015 m reached
    # A success: the optimum rides the pull-out bound 1 m above 100 m (its safety margin),
    # and the environment judges the pull-out where the tip crosses the ground.
    assert info["is_success"]
    assert abs(info["time"] - solution.final_time) <= 0.1 + 1e-9
    # Holding u(t) for each period instead of its period mean lands much farther off
    # (about 35 m on this mesh): the zero-order hold shifts the control by half a period.
    sampled = fly(OpenLoopPolicy(solution, nominal="point"), "none")
    assert sampled["termination_reason"] == "touchdown"
    assert sampled["miss_distance"] > 5 * info["miss_distance"]


def test_lqr_lands_closer_than_open_loop_under_the_paper_gusts(solution, tracker):
    """Paper: 8.63 m open loop, 1.82 m with LQR. This mesh: ~7.9 m and ~0.5 m (finite horizon).

    The frozen-time gains (infinite-horizon LQR at each node) keep the state near
    the nominal but, with no terminal weight, leave the aircraft ~2 m low at t_f,
    and the tip, descending steeply, lands ~8 m short: about as far off as open
    loop, so only a sanity bound is asserted for them.
    """
    open_loop = fly(OpenLoopPolicy(solution), "paper")
    finite = fly(LQRPolicy(tracker), "paper")
    frozen = fly(LQRPolicy(solution, mode="frozen-time"), "paper")
    print(f"\npaper gusts, miss distance: open loop {open_loop['miss_distance']:.3f} m, "
          f"LQR finite-horizon {finite['miss_distance']:.3f} m, LQR frozen-time {frozen['miss_distance']:.3f} m")
    for info in (open_loop, finite, frozen):
        assert info["termination_reason"] == "touchdown"
    assert open_loop["miss_distance"] > 3.0  # the gusts matter
    assert finite["miss_distance"] < 0.5 * open_loop["miss_distance"]
    assert finite["miss_distance"] < 1.0  # 0.53 m reached (this coarse N = 50 optimum)
    assert frozen["miss_distance"] < 1.5 * open_loop["miss_distance"]


@pytest.mark.parametrize("kind", ["open", "lqr"])
def test_predict_shapes_dtype_and_bounds(kind, solution, tracker):
    policy = OpenLoopPolicy(solution) if kind == "open" else LQRPolicy(tracker)
    times = np.array([0.0, 3.3, 17.0, 30.1, solution.final_time, solution.final_time + 2.0])
    observations = nominal_observation(solution, times)
    observations[2, 5] += 2.0  # 130 m/s off the nominal speed: saturates the feedback
    observations[3, 1] -= 0.05
    action, state = policy.predict(observations[1])
    assert action.shape == (3,) and action.dtype == np.float32 and state is None
    actions, state = policy.predict(observations, state="memory", episode_start=np.ones(6, bool))
    assert state == "memory"  # passed through, as SB3 does for non-recurrent policies
    assert actions.shape == (6, 3) and actions.dtype == np.float32
    if kind == "lqr":  # the feedback far off the nominal is saturated at the bounds, not beyond them
        assert np.max(np.abs(actions[2])) == 1.0
    for row, observation in zip(actions, observations):
        np.testing.assert_array_equal(policy.predict(observation)[0], row)
    assert policy.predict(observations[:1])[0].shape == (1, 3)
    for bad in (np.zeros(12), np.zeros((2, 3, 13)), np.zeros((4, 14)), np.float32(1.0)):
        with pytest.raises(ValueError, match="observation must have shape"):
            policy.predict(bad)
    with pytest.raises(ValueError, match="finite"):
        policy.predict(np.full(OBSERVATION_DIM, np.nan, dtype=np.float32))


def test_open_loop_action_is_the_period_mean_of_the_nominal_control(solution):
    policy = OpenLoopPolicy(solution, control_period=0.1)
    final_time = solution.final_time
    for t in (0.0, 12.3, final_time - 0.04, final_time + 1.0):
        fine = np.linspace(t, t + 0.1, 4001)
        mean = np.trapezoid(solution.control_at(fine), fine, axis=0) / 0.1  # control_at holds u(t_f) after t_f
        np.testing.assert_allclose(policy.nominal_control(t), mean, rtol=0, atol=1e-6)
        action, _ = policy.predict(nominal_observation(solution, t))
        np.testing.assert_allclose(action, np.clip(mean / model.CONTROL_BOUNDS, -1, 1), atol=1e-6)
    np.testing.assert_allclose(policy.nominal_control(final_time + 3.0), solution.controls[-1], rtol=1e-15)
    point = OpenLoopPolicy(solution, nominal="point")
    np.testing.assert_array_equal(point.nominal_control(np.array([5.0])), solution.control_at(np.array([5.0])))


def test_lqr_policy_is_open_loop_on_the_nominal_and_feedback_off_it(solution, tracker):
    open_loop, lqr = OpenLoopPolicy(solution), LQRPolicy(tracker)
    observation = nominal_observation(solution, 20.0)
    # On the nominal only the float32 rounding of the observation is fed back.
    np.testing.assert_allclose(lqr.predict(observation)[0], open_loop.predict(observation)[0], atol=1e-4)
    state = solution.state_at(20.0)
    state[6] -= 2.0  # sinking 2 m/s faster than the nominal
    off = observation_from_state(state, 20.0, solution.target)
    action = lqr.predict(off)[0]
    expected = tracker.control(state, 20.0, nominal_control=open_loop.nominal_control(20.0))
    np.testing.assert_allclose(action, expected / model.CONTROL_BOUNDS, atol=1e-4)
    assert action[1] > open_loop.predict(off)[0][1] + 1e-3  # it pulls up


def test_policies_run_under_sb3_evaluate_policy(solution):
    venv = DummyVecEnv([lambda: Monitor(gym.make("CableRendezvous-v0", gusts="none"))])
    rewards, lengths = evaluate_policy(OpenLoopPolicy(solution), venv, n_eval_episodes=1, return_episode_rewards=True)
    assert len(rewards) == 1 and abs(lengths[0] * 0.1 - solution.final_time) <= 0.1 + 1e-9
    assert rewards[0] > 0  # the success bonus


def test_constructors_validate_and_describe_themselves(solution, tracker):
    policy = solution.as_policy(control_period=0.2)
    assert isinstance(policy, OpenLoopPolicy) and isinstance(policy, BaselinePolicy)
    assert policy.control_period == 0.2 and policy.solution is solution
    assert repr(policy).startswith("OpenLoopPolicy(") and "control_period=0.2" in repr(policy)
    lqr = LQRPolicy(tracker)
    assert lqr.tracker is tracker and "finite-horizon" in repr(lqr)
    with pytest.raises(ValueError, match="tracker options"):
        LQRPolicy(tracker, mode="frozen-time")
    with pytest.raises(ValueError, match="mode"):
        LQRPolicy(solution, mode="bogus")
    with pytest.raises(ValueError, match="control_period"):
        OpenLoopPolicy(solution, control_period=0.0)
    with pytest.raises(ValueError, match="nominal"):
        OpenLoopPolicy(solution, nominal="midpoint")
