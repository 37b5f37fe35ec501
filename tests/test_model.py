"""Tests of the equations of motion and helpers in ``towcable_env/model.py``.

The checks are independent of the implementation where it matters:

* the reference vectors of ``tests/data/eom_vectors.json`` (an independent
  symbolic Kane derivation) are reproduced by every form of ``state_derivative``
  (one NumPy state, a batch, CasADi SX and MX);
* with the air switched off and the aircraft at constant velocity, the mechanical
  energy in the aircraft's (Galilean) frame, computed here from first principles,
  is conserved;
* the steady-flight equilibrium reached by simulation matches a static moment
  balance solved here, without the model's equations;
* symmetry (mirror, Galilean) properties any correct model must have.
"""
from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from towcable_env import model

from towcable_env.model import (
    CONTROL_DIM,
    INITIAL_STATE,
    STATE_DIM,
    CableParams,
    joint_position,
    joint_velocity,
    link_centre_positions,
    link_centre_velocities,
    pull_out_margin,
    state_derivative,
    tip_position,
    tip_velocity,
    to_nondimensional,
    to_si,
)
from checks import central_difference_jacobian

RTOL = 1e-9
ATOL = 1e-12


# ---------------------------------------------------------------------------
# Reference vectors


def _reference_path() -> Path:
    return Path(__file__).resolve().parent / "data" / "eom_vectors.json"


@pytest.fixture(scope="module")
def reference():
    path = _reference_path()
    data = json.loads(path.read_text())
    cases = data["cases"]
    assert len(cases) > 0
    arrays = {
        key: np.array([case[key] for case in cases], dtype=float)
        for key in ("state", "u", "w", "wdot", "state_dot")
    }
    assert arrays["state"].shape == (len(cases), STATE_DIM)
    assert arrays["u"].shape == (len(cases), CONTROL_DIM)
    assert arrays["w"].shape == (len(cases), 2)
    assert arrays["wdot"].shape == (len(cases), 2)
    assert arrays["state_dot"].shape == (len(cases), STATE_DIM)
    return arrays


def _make_samples(n: int = 40, seed: int = 20051):
    """States, controls and winds over the operating envelope (no file needed)."""
    rng = np.random.default_rng(seed)
    state = np.column_stack([
        rng.uniform(-500, 3000, n), rng.uniform(-1400, 100, n),
        rng.uniform(-1.4, 1.4, n), rng.uniform(-1.4, 1.4, n), rng.uniform(10, 2500, n),
        rng.uniform(30, 100, n), rng.uniform(-15, 15, n),
        rng.uniform(-0.15, 0.15, n), rng.uniform(-0.15, 0.15, n), rng.uniform(-20, 20, n),
    ])
    control = rng.uniform(-1, 1, (n, 3)) * model.CONTROL_BOUNDS
    wind = rng.uniform(-8, 8, (n, 2))
    wind_rate = rng.uniform(-4, 4, (n, 2))
    return {"state": state, "u": control, "w": wind, "wdot": wind_rate}


@pytest.fixture(scope="module")
def samples():
    return _make_samples()


def test_reference_single_state(reference):
    for i in range(len(reference["state"])):
        result = state_derivative(
            reference["state"][i], reference["u"][i], reference["w"][i], reference["wdot"][i]
        )
        assert isinstance(result, np.ndarray) and result.shape == (STATE_DIM,)
        np.testing.assert_allclose(
            result, reference["state_dot"][i], rtol=RTOL, atol=ATOL, err_msg=f"reference case {i}"
        )


def test_reference_batch(reference):
    result = state_derivative(reference["state"], reference["u"], reference["w"], reference["wdot"])
    assert result.shape == reference["state_dot"].shape
    np.testing.assert_allclose(result, reference["state_dot"], rtol=RTOL, atol=ATOL)


def _casadi_function(kind: str, params: CableParams | None = None):
    casadi = pytest.importorskip("casadi")
    symbol = getattr(casadi, kind)
    s = symbol.sym("s", STATE_DIM)
    u = symbol.sym("u", CONTROL_DIM)
    w = symbol.sym("w", 2)
    wd = symbol.sym("wd", 2)
    out = state_derivative(s, u, w, wd, params=params)
    assert out.shape == (STATE_DIM, 1)
    return casadi, casadi.Function(f"f_{kind}", [s, u, w, wd], [out]), (s, u, w, wd, out)


@pytest.mark.parametrize("kind", ["SX", "MX"])
def test_reference_casadi(reference, kind):
    _, function, _ = _casadi_function(kind)
    for i in range(len(reference["state"])):
        result = np.array(
            function(reference["state"][i], reference["u"][i], reference["w"][i], reference["wdot"][i])
        ).ravel()
        np.testing.assert_allclose(
            result, reference["state_dot"][i], rtol=RTOL, atol=ATOL, err_msg=f"{kind}, reference case {i}"
        )


def test_reference_casadi_mapped(reference):
    """The SX function mapped over all cases at once (how the optimizer evaluates it)."""
    _, function, _ = _casadi_function("SX")
    n = len(reference["state"])
    mapped = function.map(n)
    result = np.array(
        mapped(reference["state"].T, reference["u"].T, reference["w"].T, reference["wdot"].T)
    ).T
    np.testing.assert_allclose(result, reference["state_dot"], rtol=RTOL, atol=ATOL)


def test_casadi_jacobian_matches_finite_differences(samples):
    """Exact CasADi derivatives agree with central differences of the NumPy path."""
    casadi, _, (s, u, w, wd, out) = _casadi_function("SX")
    jac = casadi.Function("f_jacobian", [s, u, w, wd], [casadi.jacobian(out, casadi.vertcat(s, u))])
    for i in range(6):
        state, control = samples["state"][i], samples["u"][i]
        wind, rate = samples["w"][i], samples["wdot"][i]
        exact = np.array(jac(state, control, wind, rate))
        numeric = central_difference_jacobian(
            lambda z: state_derivative(z[:STATE_DIM], z[STATE_DIM:], wind, rate), np.concatenate([state, control]))
        np.testing.assert_allclose(exact, numeric, rtol=1e-5, atol=1e-8, err_msg=f"case {i}")


def test_all_forms_agree_with_non_default_params(samples):
    """Parameters reach every form of the equations (single, batch, SX, MX)."""
    params = CableParams(
        gravity=9.7, air_density=0.9, cable_density=3000.0, payload_density=1200.0,
        cable_diameter=3e-3, payload_diameter=0.6, lower_link_length=300.0,
        cable_drag_coefficient=1.3, payload_drag_coefficient=0.4,
    )
    args = (samples["state"], samples["u"], samples["w"], samples["wdot"])
    batch = state_derivative(*args, params=params)
    default = state_derivative(*args)
    assert np.abs(batch - default).max() > 1e-3  # the parameters do change the result
    for i in range(len(samples["state"])):
        single = state_derivative(*(a[i] for a in args), params=params)
        np.testing.assert_allclose(single, batch[i], rtol=1e-12, atol=1e-14)
    for kind in ("SX", "MX"):
        _, function, _ = _casadi_function(kind, params)
        for i in range(len(samples["state"])):
            symbolic = np.array(function(*(a[i] for a in args))).ravel()
            np.testing.assert_allclose(symbolic, batch[i], rtol=1e-12, atol=1e-14, err_msg=kind)


def test_batch_broadcasts_shared_control_and_wind(samples):
    states = samples["state"]
    control, wind, rate = np.array([1.0, -2.0, 0.5]), np.array([2.0, -1.0]), np.array([0.3, 0.1])
    shared = state_derivative(states, control, wind, rate)
    tiled = state_derivative(
        states, np.tile(control, (len(states), 1)), np.tile(wind, (len(states), 1)), np.tile(rate, (len(states), 1))
    )
    np.testing.assert_array_equal(shared, tiled)
    one = state_derivative(states[:1], control)
    assert one.shape == (1, STATE_DIM)
    np.testing.assert_allclose(one[0], state_derivative(states[0], control), rtol=1e-13, atol=1e-15)


# ---------------------------------------------------------------------------
# Physical properties of the equations


def _mirror(vector, negate):
    out = np.array(vector, dtype=float)
    out[..., negate] *= -1.0
    return out


def test_mirror_symmetry(samples):
    """Reflecting x -> -x (theta -> -theta) mirrors the motion, drag included."""
    state_neg = [0, 2, 3, 5, 7, 8]
    deriv_neg = [0, 2, 3, 5, 7, 8]
    args = (samples["state"], samples["u"], samples["w"], samples["wdot"])
    direct = state_derivative(*args)
    mirrored = state_derivative(
        _mirror(args[0], state_neg), _mirror(args[1], [0]), _mirror(args[2], [0]), _mirror(args[3], [0])
    )
    np.testing.assert_allclose(_mirror(mirrored, deriv_neg), direct, rtol=1e-12, atol=1e-13)


def test_galilean_invariance_of_drag(samples):
    """A uniform velocity added to the aircraft and the wind changes no acceleration."""
    shift = np.array([-17.0, 4.0])
    args = (samples["state"], samples["u"], samples["w"], samples["wdot"])
    direct = state_derivative(*args)
    moved_state = samples["state"].copy()
    moved_state[:, 5:7] += shift
    moved = state_derivative(moved_state, samples["u"], samples["w"] + shift, samples["wdot"])
    np.testing.assert_allclose(moved[:, 5:], direct[:, 5:], rtol=1e-8, atol=1e-11)
    np.testing.assert_allclose(moved[:, :5] - direct[:, :5], np.tile([*shift, 0, 0, 0], (len(direct), 1)), atol=1e-12)


def _energy_aircraft_frame(state, params: CableParams, frame_acceleration=(0.0, 0.0)):
    """Mechanical energy of links and payload relative to the aircraft (ld = 0).

    In a frame translating with acceleration ``a`` the effective gravity is
    ``(0, -g) - a``; for ``a = 0`` it is the Galilean aircraft frame.
    Computed from first principles: uniform rods of mass ``mu * length`` and a
    point payload.
    """
    theta1, theta2, l = state[2], state[3], state[4]
    theta1d, theta2d = state[7], state[8]
    mu = params.cable_density * math.pi * params.cable_diameter**2 / 4.0
    mp = params.payload_density * math.pi * params.payload_diameter**3 / 6.0
    l2 = params.lower_link_length
    m1, m2 = mu * l, mu * l2
    e1 = np.array([-math.sin(theta1), -math.cos(theta1)])
    e2 = np.array([-math.sin(theta2), -math.cos(theta2)])
    n1 = np.array([-math.cos(theta1), math.sin(theta1)])
    n2 = np.array([-math.cos(theta2), math.sin(theta2)])

    def rod(mass, v_start, omega, length, normal):
        return 0.5 * mass * (v_start @ v_start + v_start @ (omega * length * normal) + omega**2 * length**2 / 3.0)

    v_joint = l * theta1d * n1
    v_tip = v_joint + l2 * theta2d * n2
    kinetic = (
        rod(m1, np.zeros(2), theta1d, l, n1)
        + rod(m2, v_joint, theta2d, l2, n2)
        + 0.5 * mp * v_tip @ v_tip
    )
    gravity = np.array([0.0, -params.gravity]) - np.asarray(frame_acceleration, dtype=float)
    centre1 = 0.5 * l * e1
    centre2 = l * e1 + 0.5 * l2 * e2
    tip = l * e1 + l2 * e2
    potential = -(m1 * centre1 + m2 * centre2 + mp * tip) @ gravity
    return kinetic + potential


@pytest.mark.parametrize(
    "control, wind_rate",
    [((0.0, 0.0, 0.0), (0.0, 0.0)), ((1.0, 0.5, 0.0), (0.5, -0.5))],
    ids=["unaccelerated", "uniformly-accelerated"],
)
def test_energy_conserved_without_air(control, wind_rate):
    """No air, fixed upper link: energy relative to the aircraft is conserved.

    Unaccelerated, the aircraft frame is Galilean and the pivot does no work
    there. Uniformly accelerated, the same holds with the effective gravity
    ``g - a`` (a tests the aircraft-acceleration coupling terms).
    """
    params = CableParams(air_density=0.0)
    control = np.asarray(control)
    wind_rate = np.asarray(wind_rate)
    frame_acceleration = control[:2] + wind_rate
    state0 = np.array([0.0, 0.0, 0.3, -0.2, 500.0, 65.0, 0.0, 0.01, 0.02, 0.0])

    def rhs(t, s):
        return state_derivative(s, control, (0.0, 0.0), wind_rate, params=params)

    sol = solve_ivp(rhs, (0.0, 60.0), state0, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    assert sol.success, sol.message
    times = np.linspace(0.0, 60.0, 241)
    states = sol.sol(times).T
    energy = np.array([_energy_aircraft_frame(s, params, frame_acceleration) for s in states])
    # Normalise by the swing energy (energy above the hanging rest state in the
    # effective gravity), which is stricter than dividing by the total energy.
    g_eff = np.array([0.0, -params.gravity]) - frame_acceleration
    rest_angle = math.atan2(-g_eff[0], -g_eff[1])  # direction of the effective gravity from the downward vertical
    rest = np.array([0.0, 0.0, rest_angle, rest_angle, 500.0, 0, 0, 0, 0, 0])
    swing = energy[0] - _energy_aircraft_frame(rest, params, frame_acceleration)
    assert swing > 1e3  # a non-trivial swing (J)
    drift = np.abs(energy - energy[0]).max()
    # Reached: 3.4e-12 of the total, 7.2e-11 of the swing (DOP853 at rtol 1e-12).
    assert drift / abs(energy[0]) < 2e-11
    assert drift / swing < 5e-10, f"energy drift {drift:.3e} J of swing energy {swing:.3e} J"
    # The motion is a real swing, not a rest state.
    assert np.ptp(states[:, 2]) > 0.2 and np.ptp(states[:, 3]) > 0.2
    # l and ld stay fixed.
    np.testing.assert_allclose(states[:, 4], 500.0, atol=1e-9)
    np.testing.assert_allclose(states[:, 9], 0.0, atol=1e-12)


def test_energy_is_not_conserved_with_air():
    """Sanity: the energy function does see the drag losses (the test above can fail)."""
    params = CableParams()
    state0 = np.array([0.0, 0.0, 0.3, -0.2, 500.0, 0.0, 0.0, 0.01, 0.02, 0.0])  # aircraft at rest
    sol = solve_ivp(
        lambda t, s: state_derivative(s, np.zeros(3), params=params),
        (0.0, 20.0), state0, method="DOP853", rtol=1e-10, atol=1e-10,
    )
    energy = [_energy_aircraft_frame(s, params) for s in sol.y.T]
    assert energy[-1] < energy[0] - 1.0


# ---------------------------------------------------------------------------
# Static equilibrium in steady level flight


SPEED = 65.0
UPPER_LENGTH = 500.0


def _static_balance(params: CableParams, speed: float = SPEED, l: float = UPPER_LENGTH):
    """Link angles at which the moments about B and about A vanish in steady flight.

    Independent of model.py's equations: every point moves at ``(speed, 0)``
    through still air, so the drags are horizontal.
    """
    g = params.gravity
    mu = params.cable_density * math.pi * params.cable_diameter**2 / 4.0
    mp = params.payload_density * math.pi * params.payload_diameter**3 / 6.0
    area = math.pi * params.payload_diameter**2 / 4.0
    l2 = params.lower_link_length
    m1, m2 = mu * l, mu * l2
    rho = params.air_density
    r = np.array([speed, 0.0])

    def unit(theta):
        return np.array([-math.sin(theta), -math.cos(theta)]), np.array([-math.cos(theta), math.sin(theta)])

    def cross(a, b):
        return a[0] * b[1] - a[1] * b[0]

    def link_drag(length, normal):
        return -0.5 * rho * params.cable_drag_coefficient * params.cable_diameter * length * abs(r @ normal) * r

    payload_force = -0.5 * rho * params.payload_drag_coefficient * area * np.linalg.norm(r) * r + np.array([0.0, -mp * g])

    def lower_forces(theta2):
        e2, n2 = unit(theta2)
        force2 = link_drag(l2, n2) + np.array([0.0, -m2 * g])
        return e2, force2

    def moment_about_joint(theta2):
        e2, force2 = lower_forces(theta2)
        return cross(0.5 * l2 * e2, force2) + cross(l2 * e2, payload_force)

    theta2 = brentq(moment_about_joint, 0.0, 0.5 * math.pi - 1e-9, xtol=1e-15, rtol=1e-15)

    def moment_about_aircraft(theta1):
        e1, n1 = unit(theta1)
        e2, force2 = lower_forces(theta2)
        force1 = link_drag(l, n1) + np.array([0.0, -m1 * g])
        return (
            cross(0.5 * l * e1, force1)
            + cross(l * e1 + 0.5 * l2 * e2, force2)
            + cross(l * e1 + l2 * e2, payload_force)
        )

    theta1 = brentq(moment_about_aircraft, 0.0, 0.5 * math.pi - 1e-9, xtol=1e-15, rtol=1e-15)
    return theta1, theta2


@pytest.fixture(scope="module")
def settled_state():
    """Hanging vertical at 65 m/s, u = 0, left to settle under the drag for 300 s.

    It settles to 1e-6 rad in about 110 s and to 1e-8 rad in about 140 s.
    """
    control = np.zeros(3)
    sol = solve_ivp(
        lambda t, s: state_derivative(s, control),
        (0.0, 300.0), INITIAL_STATE, method="LSODA", rtol=1e-10, atol=1e-10,
    )
    assert sol.success, sol.message
    return sol.y[:, -1]


#: The 65 m/s, l = 500 m equilibrium of the reference file (its case 4), to 1e-10 rad.
REFERENCE_EQUILIBRIUM = (1.0618369157, 0.7149111508)


def test_static_balance_matches_reference_equilibrium():
    theta1, theta2 = _static_balance(CableParams())
    np.testing.assert_allclose([theta1, theta2], REFERENCE_EQUILIBRIUM, rtol=0, atol=1e-8)


def test_reference_file_case_4_is_the_equilibrium(reference):
    state = reference["state"][4]
    np.testing.assert_array_equal(state[[0, 1, 4, 5, 6, 7, 8, 9]], [0, 0, 500, 65, 0, 0, 0, 0])
    np.testing.assert_array_equal(reference["u"][4], 0.0)
    np.testing.assert_array_equal(reference["w"][4], 0.0)
    np.testing.assert_allclose(state[2:4], REFERENCE_EQUILIBRIUM, rtol=0, atol=1e-12)


def test_settled_simulation_matches_static_balance(settled_state):
    theta1, theta2 = _static_balance(CableParams())
    np.testing.assert_allclose(settled_state[2:4], [theta1, theta2], rtol=0, atol=1e-6)
    np.testing.assert_allclose(settled_state[7:9], 0.0, atol=1e-8)
    # The model's accelerations vanish at the settled state and at the balance.
    np.testing.assert_allclose(state_derivative(settled_state, np.zeros(3))[7:9], 0.0, atol=1e-8)
    balanced = INITIAL_STATE.copy()
    balanced[2:4] = theta1, theta2
    np.testing.assert_allclose(state_derivative(balanced, np.zeros(3))[7:9], 0.0, atol=1e-12)


@pytest.mark.parametrize("speed, l", [(40.0, 300.0), (90.0, 1500.0)])
def test_model_equilibrium_matches_static_balance_elsewhere(speed, l):
    """The model's accelerations vanish at the independent balance at other conditions."""
    params = CableParams()
    theta1, theta2 = _static_balance(params, speed, l)
    state = np.array([0.0, 0.0, theta1, theta2, l, speed, 0.0, 0.0, 0.0, 0.0])
    acceleration = state_derivative(state, np.zeros(3), params=params)[7:9]
    np.testing.assert_allclose(acceleration, 0.0, atol=1e-11)
    # ... and not a little away from it (the check has teeth).
    off = state.copy()
    off[3] += 1e-3
    assert np.abs(state_derivative(off, np.zeros(3), params=params)[7:9]).max() > 1e-6


# ---------------------------------------------------------------------------
# CableParams


FIELDS = [f.name for f in dataclasses.fields(CableParams)]
MAY_BE_ZERO = {"air_density", "cable_drag_coefficient", "payload_drag_coefficient"}


@pytest.mark.parametrize("field", FIELDS)
@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf, -math.inf, True, False, "1.0", None])
def test_params_reject_bad_values(field, bad):
    with pytest.raises(ValueError, match=rf"\b{field}\b"):
        CableParams(**{field: bad})


@pytest.mark.parametrize("field", sorted(set(FIELDS) - MAY_BE_ZERO))
def test_params_reject_zero(field):
    with pytest.raises(ValueError, match=rf"\b{field}\b"):
        CableParams(**{field: 0.0})
    with pytest.raises(ValueError, match=rf"\b{field}\b"):
        CableParams(**{field: 0})


@pytest.mark.parametrize("field", sorted(MAY_BE_ZERO))
def test_params_allow_zero_air_and_drag(field):
    params = CableParams(**{field: 0.0})
    assert getattr(params, field) == 0.0


def test_params_accept_ints_and_are_frozen():
    params = CableParams(lower_link_length=400, gravity=10)
    assert params.lower_link_length == 400
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.gravity = 1.0  # type: ignore[misc]


def test_derived_quantities():
    params = CableParams()
    assert params.cable_mass_per_length == pytest.approx(0.019635, abs=1e-6)
    assert params.payload_mass == pytest.approx(220.89, abs=0.01)
    assert params.payload_area == pytest.approx(math.pi * 0.75**2 / 4.0, rel=1e-15)
    vector = params.as_vector()
    names = dict(zip(model.PARAM_VECTOR_NAMES, vector))
    assert names["g"] == 9.81 and names["l2"] == 500.0 and names["eps"] == 1e-6
    assert names["mu"] == pytest.approx(0.019635, abs=1e-6)
    assert names["mp"] == pytest.approx(220.89, abs=0.01)
    assert names["cable_drag_factor"] == pytest.approx(0.5 * 1.23 * 1.1 * 2.5e-3, rel=1e-14)
    assert names["payload_drag_factor"] == pytest.approx(0.5 * 1.23 * 0.5 * math.pi * 0.75**2 / 4, rel=1e-14)


# ---------------------------------------------------------------------------
# Argument shapes


def _shape_error(name: str, allowed: str):
    return pytest.raises(ValueError, match=rf"^{re.escape(name)} must have shape {re.escape(allowed)}")


@pytest.mark.parametrize("shape", [(9,), (11,), (), (4, 9), (2, 3, 10)])
def test_bad_state_shape(shape):
    with _shape_error("state", "(10,) or (n, 10)"):
        state_derivative(np.zeros(shape), np.zeros(3))


def test_bad_single_argument_shapes():
    state = INITIAL_STATE
    with _shape_error("control", "(3,)"):
        state_derivative(state, np.zeros(2))
    with _shape_error("control", "(3,)"):
        state_derivative(state, np.zeros((1, 3)))
    with _shape_error("wind", "(2,)"):
        state_derivative(state, np.zeros(3), np.zeros(3))
    with _shape_error("wind_rate", "(2,)"):
        state_derivative(state, np.zeros(3), np.zeros(2), np.zeros(1))


def test_mismatched_batch_shapes():
    states = np.tile(INITIAL_STATE, (4, 1))
    with _shape_error("control", "(3,) or (4, 3)"):
        state_derivative(states, np.zeros((3, 3)))
    with _shape_error("control", "(3,) or (4, 3)"):
        state_derivative(states, np.zeros(2))
    with _shape_error("wind", "(2,) or (4, 2)"):
        state_derivative(states, np.zeros(3), np.zeros((5, 2)))
    with _shape_error("wind_rate", "(2,) or (4, 2)"):
        state_derivative(states, np.zeros(3), np.zeros(2), np.zeros((4, 3)))


# ---------------------------------------------------------------------------
# Kinematic helpers


def _helper_states(samples):
    return samples["state"][:12]


def _along_flow(function, state, derivative, dt=1e-4):
    return (function(state + dt * derivative) - function(state - dt * derivative)) / (2.0 * dt)


def test_velocities_are_derivatives_of_positions(samples):
    params = CableParams(lower_link_length=350.0)
    for state in _helper_states(samples):
        derivative = state_derivative(state, np.zeros(3), params=params)
        np.testing.assert_allclose(
            _along_flow(lambda s: tip_position(s, params), state, derivative),
            tip_velocity(state, params), rtol=0, atol=1e-6,
        )
        np.testing.assert_allclose(
            _along_flow(joint_position, state, derivative), joint_velocity(state), rtol=0, atol=1e-6
        )
        upper_v, lower_v = link_centre_velocities(state, params)
        np.testing.assert_allclose(
            _along_flow(lambda s: link_centre_positions(s, params)[1], state, derivative),
            lower_v, rtol=0, atol=1e-6,
        )
        # The upper velocity is that of the material point at s = l/2 (docs/model.md's r1),
        # which moves out along the link at ld; the geometric centre moves at ld/2.
        e1 = np.array([-math.sin(state[2]), -math.cos(state[2])])
        np.testing.assert_allclose(
            _along_flow(lambda s: link_centre_positions(s, params)[0], state, derivative),
            upper_v - 0.5 * state[9] * e1, rtol=0, atol=1e-6,
        )
        expected_upper = state[5:7] + state[9] * e1 + 0.5 * state[4] * state[7] * np.array(
            [-math.cos(state[2]), math.sin(state[2])]
        )
        np.testing.assert_allclose(upper_v, expected_upper, rtol=1e-14, atol=1e-12)


def test_positions_are_consistent_with_link_lengths(samples):
    params = CableParams(lower_link_length=350.0)
    states = _helper_states(samples)
    aircraft = states[:, 0:2]
    joint = joint_position(states)
    tip = tip_position(states, params)
    upper, lower = link_centre_positions(states, params)
    assert joint.shape == tip.shape == upper.shape == lower.shape == (len(states), 2)
    np.testing.assert_allclose(np.linalg.norm(joint - aircraft, axis=1), states[:, 4], rtol=1e-13)
    np.testing.assert_allclose(np.linalg.norm(tip - joint, axis=1), 350.0, rtol=1e-13)
    np.testing.assert_allclose(upper, 0.5 * (aircraft + joint), rtol=1e-13, atol=1e-9)
    np.testing.assert_allclose(lower, 0.5 * (joint + tip), rtol=1e-13, atol=1e-9)
    # Angles measured from the downward vertical, positive trailing (behind, -x).
    np.testing.assert_allclose(
        np.arctan2(-(joint - aircraft)[:, 0], -(joint - aircraft)[:, 1]), states[:, 2], atol=1e-12
    )
    np.testing.assert_allclose(np.arctan2(-(tip - joint)[:, 0], -(tip - joint)[:, 1]), states[:, 3], atol=1e-12)
    # Batched helpers agree with one state at a time.
    for i, state in enumerate(states):
        np.testing.assert_allclose(tip_position(state, params), tip[i], rtol=1e-15)
        np.testing.assert_allclose(tip_velocity(state, params), tip_velocity(states, params)[i], rtol=1e-15)


def test_initial_tip_and_pull_out_margin():
    np.testing.assert_allclose(tip_position(INITIAL_STATE), [0.0, -1000.0], atol=1e-12)
    np.testing.assert_allclose(tip_velocity(INITIAL_STATE), [65.0, 0.0], atol=1e-12)
    state = INITIAL_STATE.copy()
    assert pull_out_margin(state) == pytest.approx(1500.0)
    state[6] = -30.0
    assert pull_out_margin(state) == pytest.approx(1500.0 - 900.0 / 15.0)
    state[6] = 30.0  # climbing needs no stopping distance
    assert pull_out_margin(state) == pytest.approx(1500.0)


# ---------------------------------------------------------------------------
# Non-dimensional units


def test_nondimensional_round_trip(samples):
    states = samples["state"]
    np.testing.assert_allclose(to_si(to_nondimensional(states)), states, rtol=1e-15, atol=0)
    np.testing.assert_allclose(to_nondimensional(to_si(states)), states, rtol=1e-15, atol=0)
    for state in states[:5]:
        np.testing.assert_allclose(to_si(to_nondimensional(state)), state, rtol=1e-15, atol=0)


def test_nondimensional_scales():
    np.testing.assert_allclose(
        to_nondimensional(INITIAL_STATE), [0, 0, 0, 0, 0.5, 1.0, 0, 0, 0, 0], rtol=1e-15, atol=0
    )
    # Angles are already non-dimensional; rates are per L/V0 = 1000/65 s.
    state = np.array([1000.0, -1500.0, 0.3, -0.2, 2000.0, 65.0, -6.5, 0.065, -0.13, 13.0])
    np.testing.assert_allclose(
        to_nondimensional(state), [1.0, -1.5, 0.3, -0.2, 2.0, 1.0, -0.1, 1.0, -2.0, 0.2], rtol=1e-14
    )


def test_tip_kinematics_forms_agree(samples):
    """The scalar and CasADi tip kinematics match the NumPy helpers."""
    import casadi

    params = CableParams(lower_link_length=350.0)
    s = casadi.SX.sym("s", STATE_DIM)
    function = casadi.Function("tip_kinematics", [s], [casadi.vertcat(*model.tip_kinematics_casadi(s, params.lower_link_length))])
    for state in _helper_states(samples):
        expected = np.concatenate([tip_position(state, params), tip_velocity(state, params)])
        np.testing.assert_allclose(np.array(function(state)).ravel(), expected, rtol=1e-13, atol=1e-10)
        scalar = model.tip_kinematics_math(state.tolist(), params.lower_link_length)
        np.testing.assert_allclose(scalar, expected, rtol=1e-13, atol=1e-10)
