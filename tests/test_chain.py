"""Tests of the N-link cable of ``towcable_env/chain.py`` (docs/model.md, "The N-link cable").

The checks are independent of the implementation where it matters:

* two links reproduce ``tests/data/eom_vectors.json`` (an independent symbolic Kane derivation of the
  two-link model) and :mod:`towcable_env.model`'s equations;
* the recursion agrees with assembling Kane's mass matrix from the partial velocities and solving it;
* without air, the mechanical energy relative to an unaccelerated aircraft, computed here from
  first principles, is conserved to RK4's order;
* the steady towed shape converges as the links get more, to the continuous cable's, integrated
  here along its arc length without the model's equations;
* RK4 agrees with ``solve_ivp`` through a manoeuvre, at the step docs/model.md's rule gives;
* every backend (math, NumPy, CasADi, Numba) gives the same numbers.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numba
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, root

from towcable_env import chain, model
from towcable_env.chain import (
    chain_equations_numba,
    chain_joint_positions,
    chain_joint_velocities,
    chain_link_centres,
    chain_rk4,
    chain_state_derivative,
    chain_state_dim,
    chain_state_from_two_link,
    chain_state_names,
    chain_tip_position,
    chain_tip_velocity,
    dense_chain_equations_numba,
    highest_link_frequency,
)
from towcable_env.model import DEFAULT_PARAMS, INITIAL_STATE, CableParams
from checks import central_difference_jacobian

P = DEFAULT_PARAMS.as_vector()


def _random_chain_states(links: int, count: int = 12, seed: int = 19):
    """States over the operating envelope, controls, winds and the winds' push."""
    rng = np.random.default_rng(seed + links)
    states = np.column_stack([
        rng.uniform(-500, 3000, count), rng.uniform(-1400, 100, count), rng.uniform(-1.4, 1.4, (count, links)),
        rng.uniform(10, 2500, count), rng.uniform(30, 100, count), rng.uniform(-15, 15, count),
        rng.uniform(-0.2, 0.2, (count, links)), rng.uniform(-20, 20, count)])
    return (states, rng.uniform(-1, 1, (count, 3)) * model.CONTROL_BOUNDS, rng.uniform(-8, 8, (count, 2)),
            rng.uniform(-4, 4, (count, 2)))


def _numba_derivative(state, control, wind, rate, links, p=P):
    out, work = np.empty(2 * links + 6), np.empty(chain.WORK_PER_LINK * links)
    return chain_equations_numba(np.asarray(state, float), np.asarray(control, float), np.asarray(wind, float),
                                 np.asarray(rate, float), p, links, out, work).copy()


def _relative_error(a, b):
    """Largest difference over the largest magnitude, per state (rows)."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    return float((np.abs(a - b).max(axis=1) / np.abs(b).max(axis=1)).max())


# ---------------------------------------------------------------------------
# Two links are the two-link model


@pytest.fixture(scope="module")
def reference():
    data = json.loads((Path(__file__).resolve().parent / "data" / "eom_vectors.json").read_text())
    return {key: np.array([case[key] for case in data["cases"]], dtype=float)
            for key in ("state", "u", "w", "wdot", "state_dot")}


def test_two_links_reproduce_the_reference_and_the_two_link_model(reference):
    args = (reference["state"], reference["u"], reference["w"], reference["wdot"])
    batch = chain_state_derivative(*args, links=2)
    two_link = model.state_derivative(*args)
    # Case 4 is the steady-flight equilibrium: its angular accelerations are ~1e-12 rad/s^2 of
    # cancellation, compared absolutely (as tests/test_model.py does).
    # Reached: 1.4e-14 relative against the model, 3.5e-15 against the reference file (the model: 1.2e-14).
    np.testing.assert_allclose(batch, two_link, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(batch, reference["state_dot"], rtol=1e-13, atol=1e-13)
    for i in range(len(batch)):
        single = chain_state_derivative(*(a[i] for a in args), links=2)
        np.testing.assert_allclose(single, two_link[i], rtol=1e-13, atol=1e-13, err_msg=f"case {i}")


def test_two_link_kinematics_are_the_models(reference):
    states = reference["state"]
    np.testing.assert_allclose(chain_tip_position(states, 2), model.tip_position(states), rtol=1e-14, atol=1e-10)
    np.testing.assert_allclose(chain_tip_velocity(states, 2), model.tip_velocity(states), rtol=1e-14, atol=1e-10)
    np.testing.assert_allclose(chain_joint_positions(states, 2)[:, 1], model.joint_position(states), atol=1e-10)
    centres, velocities = chain_link_centres(states, 2)
    for k, (expected, expected_velocity) in enumerate(zip(model.link_centre_positions(states),
                                                          model.link_centre_velocities(states))):
        np.testing.assert_allclose(centres[:, k], expected, atol=1e-10)
        np.testing.assert_allclose(velocities[:, k], expected_velocity, atol=1e-10)


@pytest.mark.parametrize("links", [3, 8, 16])
def test_recursion_agrees_with_the_dense_kane_solve(links):
    """The O(N) recursion against Kane's mass matrix, assembled from the partial velocities and solved."""
    states, controls, winds, rates = _random_chain_states(links)
    recursion = chain_state_derivative(states, controls, winds, rates, links=links)
    dense = np.array([dense_chain_equations_numba(states[i], controls[i], winds[i], rates[i], P, links,
                                                  np.empty(2 * links + 6)) for i in range(len(states))])
    # Reached: 7e-15 (3 links), 2e-13 (8), 4e-13 (16); the mass matrix's condition grows with N.
    assert _relative_error(recursion, dense) < 2e-12


def test_a_straight_lower_chain_starts_as_the_two_link_model_lies():
    """A chain built from a two-link state has the two-link tip and joint, and its first instant's tip
    acceleration along the cable is that of the two-link model to within the lower links' bending."""
    state = np.array([10.0, -3.0, 0.4, 0.2, 600.0, 65.0, 1.0, 0.01, -0.02, 2.0])
    for links in (3, 8):
        extended = chain_state_from_two_link(state, links)
        assert extended.shape == (chain_state_dim(links),)
        np.testing.assert_allclose(chain_tip_position(extended, links), model.tip_position(state), atol=1e-10)
        np.testing.assert_allclose(chain_tip_velocity(extended, links), model.tip_velocity(state), atol=1e-12)
        np.testing.assert_allclose(chain_joint_positions(extended, links)[1], model.joint_position(state), atol=1e-10)
    np.testing.assert_array_equal(chain_state_from_two_link(state, 2), state)


# ---------------------------------------------------------------------------
# Energy without air


def _energy_aircraft_frame(states, links, params: CableParams):
    """Mechanical energy relative to an unaccelerated aircraft (its frame is Galilean), from first
    principles: uniform rods of mass ``mu * length`` between the joints (kinetic energy of a rod whose
    ends move at ``a`` and ``b``: ``m (a.a + a.b + b.b) / 6``, exact while it does not stretch, i.e.
    ``ld = 0``), a point payload, gravity's potential at the centres of mass."""
    mu, g = params.cable_mass_per_length, params.gravity
    theta, l, rates = states[:, 2:links + 2], states[:, links + 2], states[:, links + 5:2 * links + 5]
    lengths = np.column_stack([l, np.full((len(states), links - 1), params.lower_link_length / (links - 1))])
    start = np.zeros((len(states), 1))
    y = np.column_stack([start, np.cumsum(-lengths * np.cos(theta), axis=1)])
    vx = np.column_stack([start, np.cumsum(-lengths * rates * np.cos(theta), axis=1)])
    vy = np.column_stack([start, np.cumsum(lengths * rates * np.sin(theta), axis=1)])
    masses = mu * lengths
    kinetic = (masses / 6.0 * (vx[:, :-1] ** 2 + vy[:, :-1] ** 2 + vx[:, :-1] * vx[:, 1:] + vy[:, :-1] * vy[:, 1:]
                               + vx[:, 1:] ** 2 + vy[:, 1:] ** 2)).sum(axis=1)
    kinetic += 0.5 * params.payload_mass * (vx[:, -1] ** 2 + vy[:, -1] ** 2)
    potential = g * ((masses * 0.5 * (y[:, :-1] + y[:, 1:])).sum(axis=1) + params.payload_mass * y[:, -1])
    return kinetic + potential


@numba.njit
def _cruise(t):
    """Constant velocity, no wind: ``(u1, u2, u3, wx, wy, wrx, wry)``."""
    return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


@pytest.mark.parametrize("links", [4, 8, 16])
def test_energy_is_conserved_without_air_to_the_integrators_order(links):
    """No air, ld = ldd = 0, the aircraft at 65 m/s: over 60 s of a large swing, RK4's energy error
    shrinks at least as h^4 (reached h^4.7 to h^5.0: for nearly linear oscillations RK4's leading error
    is in the amplitude, h^5 over a fixed time)."""
    params = CableParams(air_density=0.0)
    p = params.as_vector()
    angles = np.concatenate([[0.3], -0.2 + 0.5 * np.arange(links - 1) / (links - 1)])
    state = np.concatenate([[0.0, 0.0], angles, [500.0, 65.0, 0.0], np.full(links, 0.01), [0.0]])
    rest = np.concatenate([[0.0, 0.0], np.zeros(links), [500.0, 65.0, 0.0], np.zeros(links), [0.0]])
    swing = _energy_aircraft_frame(state[None], links, params)[0] - _energy_aircraft_frame(rest[None], links, params)[0]
    assert swing > 7e4  # J: a large swing, not a rest state
    drifts = []
    # Steps shrink with the links' zigzag frequency (15 rad/s at 8 links): h omega = 0.15, then 0.075.
    for step in (0.07 / (links - 1), 0.035 / (links - 1)):
        steps = round(60.0 / step)
        trajectory = chain_rk4(state, links, p, 60.0 / steps, steps, _cruise, 0.0)
        energy = _energy_aircraft_frame(trajectory, links, params)
        drifts.append(np.abs(energy - energy[0]).max())
        assert np.ptp(trajectory[:, links + 1]) > 1.0  # the lowest link swings through more than 1 rad
        np.testing.assert_allclose(trajectory[:, links + 2], 500.0, rtol=0, atol=1e-9)  # l stays
    order = math.log2(drifts[0] / drifts[1])
    # Reached: order 5.0, 4.7, 4.7 (4, 8, 16 links); drift at the finer step 8e-6, 8e-7, 7e-7 of the swing.
    assert order > 4.0, f"energy drifts {drifts} J: order {order:.2f}"
    assert drifts[1] / swing < 3e-5


def test_energy_is_not_conserved_with_air():
    """Sanity: the energy function sees the drag's losses (the test above can fail)."""
    params = CableParams()
    links = 4
    state = np.concatenate([[0.0, 0.0], [0.3, 0.1, -0.1, 0.2], [500.0, 0.0, 0.0], np.full(links, 0.01), [0.0]])
    trajectory = chain_rk4(state, links, params.as_vector(), 0.01, 2000, _cruise, 0.0)  # aircraft at rest
    energy = _energy_aircraft_frame(trajectory, links, params)
    assert energy[-1] < energy[0] - 100.0


# ---------------------------------------------------------------------------
# The steady towed shape


SPEED, UPPER_LENGTH = 65.0, 500.0


def _towed_state(angles):
    links = len(angles)
    return np.concatenate([[0.0, 0.0], angles, [UPPER_LENGTH, SPEED, 0.0], np.zeros(links), [0.0]])


def _equilibrium_tip(links):
    """The tip of the chain at rest in level flight without wind: all angular accelerations zero."""
    def residual(angles):
        return chain_state_derivative(_towed_state(angles), np.zeros(3), links=links)[links + 5:2 * links + 5]

    solution = root(residual, np.full(links, 0.6), method="hybr", tol=1e-13)
    assert solution.success, solution.message
    assert np.abs(residual(solution.x)).max() < 1e-11
    return chain_tip_position(_towed_state(solution.x), links)


def _continuous_cable_tip(params: CableParams = DEFAULT_PARAMS):
    """The classical steady towed cable, independent of the model's equations: every point moves at
    (V, 0) through still air, so this drag law gives ``c V^2 cos(phi)`` per metre against the flight; from
    the payload up the lower l2 of arc length, the tension T the cable above pulls with grows by the drag
    and the weight and the cable follows it, ``d(x, y)/ds = T / |T|``. The upper link stays rigid: its
    moment balance about the aircraft, weight and drag at its centre against T at its lower end."""
    g, mu = params.gravity, params.cable_mass_per_length
    cable_drag = 0.5 * params.air_density * params.cable_drag_coefficient * params.cable_diameter
    payload_drag = 0.5 * params.air_density * params.payload_drag_coefficient * params.payload_area

    def rhs(_, y):
        tension_x, tension_y = y[0], y[1]
        angle = math.atan2(tension_x, tension_y)
        return [cable_drag * SPEED**2 * math.cos(angle), mu * g, math.sin(angle), math.cos(angle)]

    start = [payload_drag * SPEED**2, params.payload_mass * g, 0.0, 0.0]
    solution = solve_ivp(rhs, (0.0, params.lower_link_length), start, method="DOP853", rtol=1e-12, atol=1e-10)
    tension_x, tension_y, rise_x, rise_y = solution.y[:, -1]  # at the top of the lower cable, from the tip

    def moment(angle):  # generalized force of the upper link's angle: (l/2) n.(weight + drag) - l n.T
        weight_and_drag = (-mu * UPPER_LENGTH * g * math.sin(angle)
                           + cable_drag * UPPER_LENGTH * SPEED**2 * math.cos(angle) ** 2)
        return 0.5 * weight_and_drag - (-tension_x * math.cos(angle) + tension_y * math.sin(angle))

    upper = brentq(moment, 0.0, 0.5 * math.pi, xtol=1e-15)
    return np.array([-UPPER_LENGTH * math.sin(upper) - rise_x, -UPPER_LENGTH * math.cos(upper) - rise_y])


def test_the_steady_towed_shape_converges_to_the_continuous_cable():
    tips = {links: _equilibrium_tip(links) for links in (2, 8, 16, 32)}
    continuous = _continuous_cable_tip()
    # Reached (m, from the aircraft): 2 links (-764.40, -621.21), 8 (-755.25, -617.54), 16 (-755.05, -617.46),
    # 32 (-755.01, -617.45); the continuous cable (-755.00, -617.44).
    reach = np.linalg.norm(continuous)

    def apart(a, b):
        return float(np.linalg.norm(a - b) / reach)

    # Reached: 8 and 16 links 2.2e-4 of the tip's distance apart, 8 and 32 2.6e-4, 16 and 32 4.6e-5.
    for a, b in ((8, 16), (8, 32), (16, 32)):
        assert apart(tips[a], tips[b]) < 1e-3, (a, b)
    # Reached: 2.8e-4 (8 links), 6.0e-5 (16), 1.4e-5 (32) from the continuous cable; two links 1.04e-2.
    assert apart(tips[8], continuous) < 1e-3
    assert apart(tips[32], continuous) < 5e-5
    # Second order in the link length: each doubling of the links divides the error by 4.6 and 4.3.
    assert apart(tips[8], continuous) / apart(tips[16], continuous) > 3.5
    assert apart(tips[16], continuous) / apart(tips[32], continuous) > 3.5
    assert 5e-3 < apart(tips[2], continuous) < 2e-2  # the two-link model is the coarse end of the family


# ---------------------------------------------------------------------------
# RK4 against solve_ivp


@numba.njit
def _manoeuvre(t):
    """A smooth manoeuvre: the aircraft's accelerations, the reel, and one half-sine gust over the 30 s,
    which pushes the aircraft instantly (its rate): ``(u1, u2, u3, wx, wy, wrx, wry)``."""
    wave = math.sin(math.pi * t / 30.0)
    rate = math.pi / 30.0 * math.cos(math.pi * t / 30.0)
    return (2.0 * math.sin(0.3 * t), -1.5 * math.sin(0.2 * t + 0.5), math.cos(0.25 * t),
            -2.5 * wave, 3.75 * wave, -2.5 * rate, 3.75 * rate)


def _largest_tip_error(links, step, duration=30.0):
    """The largest distance over ``duration`` between the tips RK4 and solve_ivp (DOP853, rtol 1e-10) give,
    every 0.1 s, from the paper's start (the cable hanging, 65 m/s) through :func:`_manoeuvre`."""
    state = chain_state_from_two_link(INITIAL_STATE, links)
    out, work = np.empty(2 * links + 6), np.empty(chain.WORK_PER_LINK * links)
    control, wind, rate = np.empty(3), np.empty(2), np.empty(2)

    def rhs(t, s):
        forcing = _manoeuvre(t)
        control[:], wind[:], rate[:] = forcing[:3], forcing[3:5], forcing[5:]
        return chain_equations_numba(s, control, wind, rate, P, links, out, work).copy()

    reference = solve_ivp(rhs, (0.0, duration), state, method="DOP853", rtol=1e-10, atol=1e-10, dense_output=True)
    assert reference.success, reference.message
    steps = round(duration / step)
    trajectory = chain_rk4(state, links, P, duration / steps, steps, _manoeuvre, 0.0)
    every = round(0.1 / (duration / steps))
    times = np.linspace(0.0, duration, steps + 1)[::every]
    tips = chain_tip_position(trajectory[::every], links)
    if not np.all(np.isfinite(tips)):
        return math.inf
    return float(np.linalg.norm(tips - chain_tip_position(reference.sol(times).T, links), axis=1).max())


def test_rk4_agrees_with_solve_ivp_through_a_manoeuvre():
    """8 links, 30 s: docs/model.md's step rule min(0.05 s, 2.3 / omega_max) gives 0.05 s here (omega_max
    22 rad/s); it keeps the tip within 1e-3 m, a 50 % longer step does not."""
    # Reached: 3.9e-4 m at 0.05 s; 2.5e-3 m at 0.075 s (measured: 1.2e-3 m at 0.0667 s, 7.8e-4 at 0.06 s).
    assert _largest_tip_error(8, 0.05) < 1e-3
    assert _largest_tip_error(8, 0.075) > 1e-3


def test_the_fastest_motion_is_the_links_zigzag():
    """The step rule's frequency: the linearization of the hanging chain (no air) at 32 links has its
    largest eigenvalue at highest_link_frequency with the top link's tension, m_p g + mu g l2."""
    params = CableParams(air_density=0.0)
    links = 32
    state = np.concatenate([[0.0, 0.0], np.zeros(links), [500.0, 65.0, 0.0], np.zeros(links), [0.0]])
    p = params.as_vector()
    jacobian = np.empty((state.size, state.size))
    zero3, zero2 = np.zeros(3), np.zeros(2)
    for j in range(state.size):
        step = 1e-6
        plus, minus = state.copy(), state.copy()
        plus[j] += step
        minus[j] -= step
        jacobian[:, j] = (_numba_derivative(plus, zero3, zero2, zero2, links, p)
                          - _numba_derivative(minus, zero3, zero2, zero2, links, p)) / (2 * step)
    fastest = np.abs(np.linalg.eigvals(jacobian)).max()
    tension = params.payload_mass * params.gravity + params.cable_mass_per_length * params.gravity * 500.0
    # Reached: 72.0 rad/s against 72.9 rad/s (1.3 %).
    assert fastest == pytest.approx(highest_link_frequency(links, tension, params), rel=0.03)


# ---------------------------------------------------------------------------
# Every backend


@pytest.mark.parametrize("links", [2, 3, 8])
def test_numpy_math_numba_and_casadi_agree(links):
    casadi = pytest.importorskip("casadi")
    states, controls, winds, rates = _random_chain_states(links)
    batch = chain_state_derivative(states, controls, winds, rates, links=links)
    assert batch.shape == (len(states), 2 * links + 6)
    dim = chain_state_dim(links)
    functions = {}
    for kind in ("SX", "MX"):
        symbol = getattr(casadi, kind)
        s, u, w, r = symbol.sym("s", dim), symbol.sym("u", 3), symbol.sym("w", 2), symbol.sym("r", 2)
        out = chain_state_derivative(s, u, w, r, links=links)
        assert out.shape == (dim, 1)
        functions[kind] = casadi.Function(kind, [s, u, w, r], [out])
    for i in range(len(states)):
        args = (states[i], controls[i], winds[i], rates[i])
        single = chain_state_derivative(*args, links=links)
        # Reached: 0 for every backend (the same IEEE operations in the same order).
        assert _relative_error(single, batch[i]) < 1e-14
        assert _relative_error(_numba_derivative(*args, links), batch[i]) < 1e-14
        for kind, function in functions.items():
            assert _relative_error(np.array(function(*args)).ravel(), batch[i]) < 1e-13, kind


def test_parameters_reach_every_backend():
    casadi = pytest.importorskip("casadi")
    params = CableParams(gravity=9.7, air_density=0.9, cable_density=3000.0, payload_density=1200.0,
                         cable_diameter=3e-3, payload_diameter=0.6, lower_link_length=300.0)
    links = 5
    states, controls, winds, rates = _random_chain_states(links)
    changed = chain_state_derivative(states, controls, winds, rates, params=params, links=links)
    assert np.abs(changed - chain_state_derivative(states, controls, winds, rates, links=links)).max() > 1e-3
    s = casadi.SX.sym("s", chain_state_dim(links))
    function = casadi.Function("f", [s], [chain_state_derivative(s, controls[0], winds[0], rates[0], params, links)])
    assert _relative_error(np.array(function(states[0])).ravel(), changed[0]) < 1e-13
    assert _relative_error(_numba_derivative(states[0], controls[0], winds[0], rates[0], links, params.as_vector()),
                           changed[0]) < 1e-14
    np.testing.assert_allclose(chain_tip_position(states, links, params)
                               - chain_joint_positions(states, links, params)[:, -2],
                               (300.0 / (links - 1)) * np.column_stack([-np.sin(states[:, links + 1]),
                                                                        -np.cos(states[:, links + 1])]), atol=1e-9)


def test_casadi_jacobian_matches_finite_differences():
    casadi = pytest.importorskip("casadi")
    links = 5
    dim = chain_state_dim(links)
    states, controls, winds, rates = _random_chain_states(links, count=4)
    s, u = casadi.SX.sym("s", dim), casadi.SX.sym("u", 3)
    w, r = casadi.SX.sym("w", 2), casadi.SX.sym("r", 2)
    out = chain_state_derivative(s, u, w, r, links=links)
    jacobian = casadi.Function("jacobian", [s, u, w, r], [casadi.jacobian(out, casadi.vertcat(s, u))])
    for i in range(len(states)):
        exact = np.array(jacobian(states[i], controls[i], winds[i], rates[i]))
        numeric = central_difference_jacobian(
            lambda z: chain_state_derivative(z[:dim], z[dim:], winds[i], rates[i], links=links),
            np.concatenate([states[i], controls[i]]))
        # Reached: at most 2.4e-6 relative where an entry exceeds 1e-3, 4e-7 absolute (central differences).
        np.testing.assert_allclose(exact, numeric, rtol=1e-5, atol=1e-8, err_msg=f"state {i}")


# ---------------------------------------------------------------------------
# Kinematics and the state's layout


def test_state_layout_extends_the_two_link_order():
    assert chain_state_names(2) == model.STATE_NAMES
    names = chain_state_names(4)
    assert len(names) == chain_state_dim(4) == 14
    assert names[:7] == ("x", "y", "theta1", "theta2", "theta3", "theta4", "l")
    assert names[7:] == ("xd", "yd", "theta1d", "theta2d", "theta3d", "theta4d", "ld")


def test_velocities_are_the_positions_rates():
    links = 6
    states, controls, winds, rates = _random_chain_states(links, count=5)
    derivative = chain_state_derivative(states, controls, winds, rates, links=links)
    h = 1e-6
    numeric = (chain_joint_positions(states + h * derivative, links)
               - chain_joint_positions(states - h * derivative, links)) / (2 * h)
    np.testing.assert_allclose(chain_joint_velocities(states, links), numeric, rtol=1e-7, atol=1e-6)
    positions = chain_joint_positions(states, links)
    lengths = np.linalg.norm(np.diff(positions, axis=1), axis=-1)
    np.testing.assert_allclose(lengths[:, 0], states[:, links + 2])
    np.testing.assert_allclose(lengths[:, 1:], 500.0 / (links - 1))
    centres, centre_velocities = chain_link_centres(states, links)
    np.testing.assert_allclose(centres, 0.5 * (positions[:, 1:] + positions[:, :-1]), atol=1e-9)
    # The upper link's material centre moves out with the reel, at ld, not ld / 2.
    e1 = np.column_stack([-np.sin(states[:, 2]), -np.cos(states[:, 2])])
    n1 = np.column_stack([-np.cos(states[:, 2]), np.sin(states[:, 2])])
    upper = states[:, links + 3:links + 5] + states[:, 2 * links + 5, None] * e1 \
        + 0.5 * states[:, links + 2, None] * states[:, links + 5, None] * n1
    np.testing.assert_allclose(centre_velocities[:, 0], upper, atol=1e-10)


# ---------------------------------------------------------------------------
# Bad arguments


@pytest.mark.parametrize("links", [1, 0, -3, 2.5, 3.0, True, "3", None])
def test_bad_links_are_refused(links):
    with pytest.raises(ValueError, match="links"):
        chain_state_derivative(np.zeros(10), np.zeros(3), links=links)
    with pytest.raises(ValueError, match="links"):
        chain_state_dim(links)
    with pytest.raises(ValueError, match="links"):
        chain_tip_position(np.zeros(10), links)
    with pytest.raises(ValueError, match="links"):
        chain_state_from_two_link(INITIAL_STATE, links)


def test_integer_types_are_accepted():
    state = chain_state_from_two_link(INITIAL_STATE, 3)
    np.testing.assert_array_equal(chain_state_derivative(state, np.zeros(3), links=np.int64(3)),
                                  chain_state_derivative(state, np.zeros(3), links=3))


@pytest.mark.parametrize("links, shape", [(3, (10,)), (2, (12,)), (3, (4, 10)), (3, (2, 3, 12))])
def test_bad_state_shapes_are_refused(links, shape):
    with pytest.raises(ValueError, match="state must have shape"):
        chain_state_derivative(np.zeros(shape), np.zeros(3), links=links)


def test_bad_argument_shapes_are_refused():
    state = chain_state_from_two_link(INITIAL_STATE, 3)
    with pytest.raises(ValueError, match="control"):
        chain_state_derivative(state, np.zeros(2), links=3)
    with pytest.raises(ValueError, match="wind must"):
        chain_state_derivative(state, np.zeros(3), np.zeros(3), links=3)
    with pytest.raises(ValueError, match="wind_rate"):
        chain_state_derivative(np.tile(state, (4, 1)), np.zeros(3), np.zeros(2), np.zeros((3, 2)), links=3)
    with pytest.raises(ValueError, match="state must have shape"):
        chain_joint_positions(np.zeros(12), 4)
    with pytest.raises(ValueError, match="state must have shape"):
        chain_state_from_two_link(np.zeros(12), 3)
    with pytest.raises(ValueError, match="tension"):
        highest_link_frequency(8, 0.0)


def test_casadi_state_of_the_wrong_size_is_refused():
    casadi = pytest.importorskip("casadi")
    with pytest.raises(ValueError, match="state must have 12 entries"):
        chain_state_derivative(casadi.SX.sym("s", 10), np.zeros(3), links=3)
    with pytest.raises(ValueError, match="state must have 12 entries"):
        chain_state_derivative(np.zeros(10), casadi.SX.sym("u", 3), links=3)
