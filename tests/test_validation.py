"""Inputs checked at the door: a ValueError naming the field and what is allowed (``towcable_env/validation.py``)."""
import gymnasium as gym
import numpy as np
import pytest

import towcable_env  # noqa: F401
from towcable_env.gusts import Gust, GustSampler
from towcable_env.model import INITIAL_STATE, TARGET_POSITION, CableParams
from towcable_env.validation import integer, real_number, real_pair


def _state(**entries):
    names = ("x", "y", "theta1", "theta2", "l", "xd", "yd", "theta1d", "theta2d", "ld")
    state = INITIAL_STATE.copy()
    for name, value in entries.items():
        state[names.index(name)] = value
    return state


@pytest.mark.parametrize("options, message", [
    ({"initial_state": _state(l=-100.0)}, r"upper link \(entry 4\) must be within \[10, 3000\] m"),
    ({"initial_state": _state(y=-1600.0)}, "at least 100 m above the ground"),
    ({"initial_state": _state(xd=10.0)}, r"speed \(entries 5-6\) must be within \[30, 120\] m/s"),
    ({"initial_state": _state(x=1e6)}, r"outside the observation space in \['x', 'target_dx'\]"),
    ({"initial_state": np.r_[INITIAL_STATE[:9], np.nan]}, "10 finite numbers"),
    ({"target": (2000.0, -1000.0)}, "must lie on the ground, y = -1500 m"),
    ({"target": (2000.0,)}, "2 finite numbers"),
])
def test_reset_options_outside_the_envelope_raise(options, message):
    env = gym.make("CableRendezvous-v0")
    with pytest.raises(ValueError, match=message):
        env.reset(seed=0, options=options)


def test_a_legal_start_and_target_are_taken_exactly():
    env = gym.make("CableRendezvous-v0", gusts="none")
    start, target = _state(l=700.0, xd=70.0), np.array([2500.0, TARGET_POSITION[1]])
    env.reset(seed=0, options={"initial_state": start, "target": target})
    np.testing.assert_array_equal(env.unwrapped.scenario.initial_state, start)
    np.testing.assert_array_equal(env.unwrapped.scenario.target, target)


@pytest.mark.parametrize("kwargs, message", [
    ({"capture_radius": "5"}, "capture_radius"), ({"capture_radius": True}, "capture_radius"),
    ({"control_period": "0.1"}, "control_period"), ({"time_limit": None}, "time_limit"),
    ({"randomize_initial_state": {"speed": (0.0, 0.0)}}, r"speed.*>= 30"),
    ({"randomize_initial_state": {"length": (-50.0, 100.0)}}, r"length.*>= 10"),
    ({"randomize_target": {"x": (3000.0, 1000.0)}}, "low <= high"),
    ({"gust_sampler": {"count_range": (0, 2.5)}}, r"count_range\[1\] must be an integer"),
    ({"gust_sampler": {"amplitude_max": (4.0, 4.0, 4.0)}}, "amplitude_max.*pair"),
    ({"gust_sampler": {"duration_range": (0.0, 5.0)}}, "duration_range must be > 0"),
    ({"gust_sampler": {"counts": (0, 1)}}, r"gust_sampler has unknown keys \['counts'\]; allowed: \['count_range'"),
    ({"params": {"mass": 3.0}}, r"params has unknown keys \['mass'\]; allowed: \['gravity'"),
])
def test_bad_env_arguments_raise_at_construction(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make("CableRendezvous-v0", **kwargs)


def test_numpy_numbers_are_numbers_everywhere():
    env = gym.make("CableRendezvous-v0", capture_radius=np.float32(5.0), control_period=np.float64(0.1),
                   time_limit=np.int64(60), gust_sampler={"count_range": (np.int64(0), np.int64(2))})
    assert env.unwrapped.config.capture_radius == 5.0 and env.unwrapped.config.time_limit == 60.0
    assert CableParams(gravity=np.float32(9.81)).gravity == pytest.approx(9.81)
    assert Gust((np.float32(1.0), 2), np.int64(3), np.float32(4.0)).onset == 3.0
    assert GustSampler(count_range=(np.int64(1), 3)).count_range == (1, 3)


def test_validators_name_the_field_and_the_range():
    assert real_number(np.float32(0.5), "x", minimum=0.0) == 0.5 and integer(np.int64(3), "n") == 3
    with pytest.raises(ValueError, match=r"^x must be a finite real number >= 0, got -1.0$"):
        real_number(-1.0, "x", minimum=0.0)
    with pytest.raises(ValueError, match="n must be an integer >= 1, got True"):
        integer(True, "n", minimum=1)
    with pytest.raises(ValueError, match="pair"):
        real_pair(3.0, "p")
    with pytest.raises(ValueError, match="CableParams.gravity"):
        CableParams(gravity="9.81")


def test_baselines_take_numpy_numbers_and_reject_strings(solution):
    from baselines.lqr import LQRTracker
    from baselines.mpc import NMPCPolicy
    from baselines.policies import OpenLoopPolicy

    assert OpenLoopPolicy(solution, np.float32(0.1)).control_period == pytest.approx(0.1)
    assert LQRTracker(solution, terminal_tip_weight=np.int64(10), grid_step=np.float32(0.05)).terminal_tip_weight == 10.0
    assert NMPCPolicy(resolve_period=np.float32(2.0)).resolve_period == 2.0
    with pytest.raises(ValueError, match="control_period"):
        OpenLoopPolicy(solution, "0.1")
    with pytest.raises(ValueError, match="grid_step"):
        LQRTracker(solution, grid_step=True)
    with pytest.raises(ValueError, match="rtol"):
        solution.verify(rtol="1e-8")
