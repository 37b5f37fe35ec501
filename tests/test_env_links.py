"""The environment on an N-link cable (``cable_links``, ``observation="full"``; towcable_env.chain).

Two links are today's environment, bit for bit: every other env test runs at the default
``cable_links=2``. These check what more links change: the arguments, the start, the observation's
mapping (the chord), the full observation, the tip, the vector env against single ones, the RK4
step against ``solve_ivp`` and the SIMD block derivative against the chain's equations.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import towcable_env  # noqa: F401
from towcable_env import integrator
from towcable_env.chain import (chain_joint_positions, chain_joint_velocities, chain_state_derivative,
                                chain_state_from_two_link, chain_tip_position, max_rk4_step)
from towcable_env.env import CableRendezvousEnv
from towcable_env.gusts import Gust, GustSchedule, wind_and_rate
from towcable_env.model import CONTROL_BOUNDS, DEFAULT_PARAMS, INITIAL_STATE, TIME_SCALE
from towcable_env.observation import state_from_observation
from checks import assert_vector_env_follows_single_envs

KWARGS = dict(randomize_target=True, randomize_initial_state=True, randomize_physics=True)


def _chain_state(links, seed=0):
    """A bent, moving chain state."""
    rng = np.random.default_rng(seed)
    return np.concatenate([[100.0, -200.0], rng.uniform(-0.6, 0.6, links), [450.0, 60.0, -3.0],
                           rng.uniform(-0.1, 0.1, links), [2.0]])


# ---------------------------------------------------------------------------
# Arguments and the start


@pytest.mark.parametrize("links", [1, 33, 2.0, True, "8", None])
def test_cable_links_outside_2_to_32_is_refused_naming_the_allowed_values(links):
    with pytest.raises(ValueError, match=r"cable_links .* integer from 2 to 32"):
        CableRendezvousEnv(cable_links=links)


def test_observation_mode_is_checked():
    with pytest.raises(ValueError, match=r"observation must be one of \('standard', 'full'\)"):
        CableRendezvousEnv(observation="all")


def test_the_eight_link_id_is_the_rendezvous_on_eight_links():
    env = gym.make("CableRendezvousEightLink-v0")
    assert env.unwrapped.config.cable_links == 8 and env.observation_space.shape == (17,)
    envs = gym.make_vec("CableRendezvousEightLink-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert envs.unwrapped.config.cable_links == 8 and envs.observation_space.shape == (3, 17)


@pytest.mark.parametrize("links", [3, 8])
def test_the_default_start_hangs_every_link_vertically(links):
    env = CableRendezvousEnv(cable_links=links)
    observation, info = env.reset(seed=0)
    expected = np.zeros(2 * links + 6)
    expected[links + 2], expected[links + 3] = 500.0, 65.0  # l and xd
    np.testing.assert_array_equal(env.unwrapped.state, expected)
    np.testing.assert_array_equal(info["tip_position"], [0.0, -1000.0])
    two_link = CableRendezvousEnv()
    np.testing.assert_array_equal(observation, two_link.reset(seed=0)[0])  # the same 17 entries


def test_randomized_starts_draw_one_angle_for_every_lower_link_as_two_links_draw():
    two = CableRendezvousEnv(**KWARGS)
    eight = CableRendezvousEnv(cable_links=8, **KWARGS)
    for seed in range(5):
        two.reset(seed=seed)
        eight.reset(seed=seed)
        np.testing.assert_array_equal(eight.scenario.initial_state, chain_state_from_two_link(two.scenario.initial_state, 8))
        np.testing.assert_array_equal(eight.scenario.target, two.scenario.target)
        assert eight.scenario.params == two.scenario.params and eight.scenario.gusts == two.scenario.gusts


def test_reset_takes_an_n_link_initial_state_checked_as_two_links_are():
    env = CableRendezvousEnv(cable_links=4)
    state = _chain_state(4)
    env.reset(seed=0, options={"initial_state": state})
    np.testing.assert_array_equal(env.unwrapped.state, state)
    with pytest.raises(ValueError, match=r"must be 14 finite numbers for cable_links=4"):
        env.reset(options={"initial_state": INITIAL_STATE})
    short = state.copy()
    short[6] = 5.0  # l, entry N + 2
    with pytest.raises(ValueError, match=r"upper link \(entry 6\)"):
        env.reset(options={"initial_state": short})


# ---------------------------------------------------------------------------
# Observation and tip


def test_entries_3_and_8_are_the_chord_from_the_upper_link_to_the_tip():
    links = 6
    env = CableRendezvousEnv(cable_links=links, gusts="none")
    state = _chain_state(links)
    observation, info = env.reset(seed=0, options={"initial_state": state})
    joints, velocities = chain_joint_positions(state, links), chain_joint_velocities(state, links)
    chord, chord_velocity = joints[-1] - joints[1], velocities[-1] - velocities[1]
    angle = np.arctan2(-chord[0], -chord[1])  # from the downward vertical, positive trailing
    rate = (chord[1] * chord_velocity[0] - chord[0] * chord_velocity[1]) / (chord @ chord)
    two_link_layout = [state[0] / 1000, state[1] / 1000, state[2], angle, state[links + 2] / 1000,
                       state[links + 3] / 65, state[links + 4] / 65, state[links + 5] * TIME_SCALE, rate * TIME_SCALE,
                       state[2 * links + 5] / 65]
    np.testing.assert_allclose(observation[:10], two_link_layout, rtol=1e-6, atol=1e-7)  # float32
    np.testing.assert_allclose(info["tip_position"], chain_tip_position(state, links), rtol=0, atol=1e-9)


def test_aligned_lower_links_observe_as_the_two_link_lower_link():
    two_link = np.array([0.0, 0.0, 0.2, -0.3, 500.0, 65.0, 0.0, 0.01, -0.02, 1.0])
    observations = []
    for links in (2, 5):
        env = CableRendezvousEnv(cable_links=links, gusts="none")
        start = two_link if links == 2 else chain_state_from_two_link(two_link, links)
        observations.append(env.reset(seed=0, options={"initial_state": start})[0])
    np.testing.assert_allclose(observations[1], observations[0], rtol=2e-7, atol=1e-7)  # float32 rounding


def test_the_full_observation_appends_every_link_angle_and_rate():
    links = 5
    env = CableRendezvousEnv(cable_links=links, observation="full", gusts="none")
    standard = CableRendezvousEnv(cable_links=links, gusts="none")
    assert env.observation_space.shape == (17 + 2 * links,)
    state = _chain_state(links)
    observation, _ = env.reset(seed=0, options={"initial_state": state})
    np.testing.assert_array_equal(observation[:17], standard.reset(seed=0, options={"initial_state": state})[0])
    np.testing.assert_array_equal(observation[17:17 + links], state[2:links + 2].astype(np.float32))
    np.testing.assert_array_equal(observation[17 + links:], (state[links + 5:2 * links + 5] * TIME_SCALE).astype(np.float32))
    for _ in range(20):
        observation, *_ = env.step(np.array([0.2, -0.4, 0.5], np.float32))
        assert env.observation_space.contains(observation)
    recovered, time, target = state_from_observation(observation, links=links)
    np.testing.assert_allclose(recovered, env.unwrapped.state, rtol=1e-6, atol=1e-4)  # float32 of km and rad
    np.testing.assert_allclose(target, env.unwrapped.scenario.target, atol=0.05)
    assert time == pytest.approx(2.0, abs=1e-5)


def test_a_standard_observation_of_three_links_or_more_does_not_give_the_state():
    env = CableRendezvousEnv(cable_links=3)
    observation, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=r"standard observation of 3 links .* observation='full'"):
        state_from_observation(observation, links=3)
    state, _, _ = state_from_observation(observation)  # read as two links, as the baselines do
    assert state.shape == (10,)


def test_every_link_is_drawn(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    pytest.importorskip("pygame")
    from towcable_env import rendering

    env = CableRendezvousEnv(cable_links=8, render_mode="rgb_array", gusts="none")
    env.reset(seed=0, options={"initial_state": _chain_state(8)})
    frame = env.render()
    joints = np.all(frame == rendering.JOINT, axis=-1)
    assert np.all(frame == rendering.LOWER_LINK, axis=-1).sum() > 100 and joints.sum() >= 7 * 4  # 7 joints drawn


# ---------------------------------------------------------------------------
# Vector env and integration


def test_vector_sub_envs_follow_single_envs_exactly_through_autoresets_on_eight_links():
    num_envs, steps, seed = 3, 160, 5
    rng = np.random.default_rng(1)
    actions = np.clip(rng.normal([0.0, -0.6, 0.4], 0.5, (steps, num_envs, 3)), -1, 1).astype(np.float32)
    kwargs = dict(cable_links=8, time_limit=6.0, observation="full", **KWARGS)
    envs = gym.make_vec("CableRendezvous-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    singles = [gym.make("CableRendezvous-v0", **kwargs) for _ in range(num_envs)]
    ends = assert_vector_env_follows_single_envs(envs, singles, actions, seed)
    assert ends >= 2 * num_envs  # through autoresets


def test_the_block_derivative_is_the_chain_equations():
    """The integrator's SIMD block (towcable_env.chain's per-link terms in lanes) against chain_state_derivative,
    at 3, 8 and 32 links: the same to rounding (reached 1e-14, 4e-14, 3e-13: the sines differ by an ulp)."""
    block = integrator.BLOCK
    for links in (3, 8, 32):
        dim, count = 2 * links + 6, 37
        rng = np.random.default_rng(links)
        states = np.column_stack([rng.uniform(-500, 3000, count), rng.uniform(-1400, 100, count),
                                  rng.uniform(-1.4, 1.4, (count, links)), rng.uniform(10, 2500, count),
                                  rng.uniform(30, 100, count), rng.uniform(-15, 15, count),
                                  rng.uniform(-0.2, 0.2, (count, links)), rng.uniform(-20, 20, count)])
        controls = rng.uniform(-1, 1, (count, 3)) * CONTROL_BOUNDS
        winds = rng.uniform(-8, 8, (count, 4))
        lanes = lambda rows, size: np.pad(rows.T, ((0, 0), (0, block - count))).ravel()  # noqa: E731
        out = np.zeros(dim * block)
        params = np.tile(DEFAULT_PARAMS.as_vector(), (count, 1))
        integrator._chain_block_derivative(out, lanes(states, dim), np.zeros((links, 7 * block)), np.zeros(12 * block),
                                           lanes(controls, 3), lanes(winds, 4), lanes(params, 7), links, count)
        got = out.reshape(dim, block)[:, :count].T
        want = chain_state_derivative(states, controls, winds[:, :2], winds[:, 2:], links=links)
        assert np.max(np.abs(got - want) / np.abs(want).max(axis=1, keepdims=True)) < 1e-12


def test_rk4_steps_shrink_from_fourteen_links():
    assert max_rk4_step(2) == max_rk4_step(8) == 0.05 and max_rk4_step(13) == pytest.approx(0.05)
    assert max_rk4_step(16) == pytest.approx(0.04) and max_rk4_step(32) == pytest.approx(0.6 / 31)
    assert [integrator.rk4_substeps(0.1, n) for n in (2, 8, 16, 32)] == [2, 2, 3, 6]


def _chain_reference(links, initial_state, controls, schedule, period):
    """solve_ivp (DOP853, rtol 1e-10) of the chain's equations, one hold interval at a time, split at the gust
    edges, as tests/test_integrator.py's reference for two links."""
    edges = sorted({edge for g in schedule.gusts for edge in (g.onset, g.onset + g.duration)})
    rows, codes = schedule.as_arrays()
    state, states = np.array(initial_state, dtype=float), []
    for k, control in enumerate(controls):
        start, end = k * period, (k + 1) * period
        cuts = sorted({start, end, *(e for e in edges if start + 1e-12 < e < end - 1e-12)})
        for a, b in zip(cuts[:-1], cuts[1:]):
            def rhs(t, s, control=control, middle=0.5 * (a + b)):
                wx, wy, rx, ry = wind_and_rate(t, rows, codes, middle, *schedule.aircraft_lag)
                return chain_state_derivative(s, control, (wx, wy), (rx, ry), links=links)

            state = solve_ivp(rhs, (a, b), state, method="DOP853", rtol=1e-10, atol=1e-10).y[:, -1]
        states.append(state)
    return np.array(states)


def test_env_episode_on_eight_links_agrees_with_solve_ivp():
    """30 s of random actions through the paper's gusts and one whose edges fall inside a step, the aircraft
    following the wind through its lags: the tip within 1e-3 m of solve_ivp's at every step (reached 4.3e-4 m,
    the lower links bent by up to 0.49 rad against each other)."""
    links, period = 8, 0.1
    rng = np.random.default_rng(3)
    actions = np.clip(rng.normal(0.0, 0.3, (round(30.0 / period), 3)), -1, 1).astype(np.float32)
    schedule = GustSchedule((*GustSchedule.paper().gusts, Gust((1.0, 2.0), 20.537, 4.21)))
    env = CableRendezvousEnv(gusts="none", control_period=period, cable_links=links)
    env.reset(seed=0, options={"gusts": schedule})
    schedule = env.unwrapped.scenario.gusts
    tips = []
    for action in actions:
        _, _, terminated, _, info = env.step(action)
        assert not terminated
        tips.append(info["tip_position"])
    reference = _chain_reference(links, env.unwrapped.scenario.initial_state, actions.astype(float) * CONTROL_BOUNDS,
                                 schedule, period)
    error = np.linalg.norm(np.array(tips) - chain_tip_position(reference, links), axis=1)
    assert error.max() < 1e-3
    assert np.ptp(reference[:, 3:links + 2], axis=1).max() > 0.01  # the lower links bent
    assert np.linalg.norm(reference[-1, :2]) > 1000  # it went somewhere


def test_three_links_aligned_fly_near_two_links_for_a_second():
    """A sanity check, not a bar: the two lower links start aligned, so for the first second the tip stays near
    the two-link model's (reached 0.64 m after 1 s of a dive and reel-out through the paper's gusts)."""
    tips = []
    for links in (2, 3):
        env = CableRendezvousEnv(cable_links=links, gusts="paper")
        env.reset(seed=0)
        for _ in range(10):
            _, _, _, _, info = env.step(np.array([0.5, -0.5, 0.8], np.float32))
        tips.append(info["tip_position"])
    assert np.linalg.norm(tips[1] - tips[0]) < 2.0
