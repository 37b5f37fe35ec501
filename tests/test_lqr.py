"""The LQR tracker around the pseudospectral optimum (``baselines/lqr.py``).

One coarse solve (N = 30 -> 50, ~1 s) per session (conftest.py); the trackers take ~1 s
(finite horizon) and ~0.2 s (frozen time) to build.
"""
import numpy as np
import pytest

from baselines.lqr import DEFAULT_Q, DEFAULT_R, LQRTracker, RiccatiError
from towcable_env import model


@pytest.fixture(scope="module")
def frozen(solution):
    return LQRTracker(solution, mode="frozen-time")


def nondimensional_derivative(state_nd, control_nd):
    """docs/model.md's dynamics in its units, through the model's own function (test-only)."""
    derivative = model.state_derivative(state_nd * model.STATE_SCALE, control_nd * model.ACCELERATION_SCALE)
    return derivative * model.TIME_SCALE / model.STATE_SCALE


def riccati_rhs(A, B, P, Q, R):
    """dP/dt of -dP/dt = A^T P + P A - P B R^-1 B^T P + Q."""
    return -(A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T @ P) + Q)


@pytest.mark.parametrize("fraction", [0.13, 0.5, 0.87])
def test_casadi_jacobians_match_central_differences_along_the_nominal(tracker, solution, fraction):
    t = fraction * solution.final_time
    A, B = tracker.linearization(t)
    assert A.shape == (10, 10) and B.shape == (10, 3)
    x = solution.state_at(t) / model.STATE_SCALE
    u = solution.control_at(t) / model.ACCELERATION_SCALE
    h = 1e-6
    A_fd = np.column_stack([(nondimensional_derivative(x + h * e, u) - nondimensional_derivative(x - h * e, u))
                            / (2 * h) for e in np.eye(10)])
    B_fd = np.column_stack([(nondimensional_derivative(x, u + h * e) - nondimensional_derivative(x, u - h * e))
                            / (2 * h) for e in np.eye(3)])
    np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-6 * np.abs(A).max())
    np.testing.assert_allclose(B, B_fd, rtol=1e-6, atol=1e-6 * np.abs(B).max())
    # The kinematic rows are exact: d(q)/dt = qd, and the controls drive xd, yd, ld directly.
    np.testing.assert_array_equal(A[:5, 5:], np.eye(5))
    np.testing.assert_array_equal(B[[5, 6, 9]], np.eye(3))


def test_finite_horizon_riccati_terminal_value_and_definiteness(tracker, solution):
    times, P = tracker.times, tracker.riccati_solutions
    assert times[0] == 0.0 and times[-1] == pytest.approx(solution.final_time, abs=1e-12)
    assert np.all(np.diff(times) <= 0.05 + 1e-12) and times.size > 0.9 * solution.final_time / 0.05
    np.testing.assert_allclose(P[-1], DEFAULT_Q, rtol=0, atol=1e-12)  # P(t_f) = Q
    np.testing.assert_allclose(tracker.riccati(solution.final_time + 3.0), DEFAULT_Q, atol=1e-12)
    eigenvalues = np.linalg.eigvalsh(P)
    assert np.all(eigenvalues > 0), eigenvalues.min()


@pytest.mark.parametrize("fraction", [0.002, 0.2, 0.5, 0.9, 0.9995])
def test_finite_horizon_riccati_satisfies_its_differential_equation(tracker, solution, fraction):
    """A central difference of P(t) (dense output) matches the Riccati right-hand side,
    also inside the thin boundary layers after 0 and before t_f."""
    t = fraction * solution.final_time
    h = 1e-4  # s
    difference = (tracker.riccati(t + h) - tracker.riccati(t - h)) / (2 * h / model.TIME_SCALE)
    A, B = tracker.linearization(t)
    expected = riccati_rhs(A, B, tracker.riccati(t), tracker.Q, tracker.R)
    np.testing.assert_allclose(difference, expected, rtol=0, atol=1e-5 * np.abs(expected).max())


def test_gain_is_R_inverse_B_transpose_P(solution):
    R = np.diag([1.0, 2.0, 0.5])
    tracker = LQRTracker(solution, Q=2.0 * np.eye(10), R=R, grid_step=0.5)
    assert np.all(np.diff(tracker.times) <= 0.5 + 1e-12)
    np.testing.assert_allclose(tracker.riccati_solutions[-1], 2.0 * np.eye(10), atol=1e-12)
    for t in (0.0, tracker.times[17], 12.345, solution.final_time - 0.01, solution.final_time):
        _, B = tracker.linearization(t)
        np.testing.assert_allclose(tracker.gain(t), np.linalg.solve(R, B.T @ tracker.riccati(t)), rtol=1e-12,
                                   atol=1e-12)
    # The stored samples are the dense solution at the grid times.
    np.testing.assert_allclose(tracker.gain(tracker.times), tracker.gains, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(tracker.riccati(tracker.times), tracker.riccati_solutions, rtol=1e-9, atol=1e-9)
    # Outside [0, t_f] the gain holds; a batch of times gives a batch of gains.
    np.testing.assert_array_equal(tracker.gain(-1.0), tracker.gain(0.0))
    np.testing.assert_array_equal(tracker.gain(solution.final_time + 5.0), tracker.gain(solution.final_time))
    batch = tracker.gain(np.array([[1.0, 2.0, 1.0]]))
    assert batch.shape == (1, 3, 3, 10)
    np.testing.assert_array_equal(batch[0, 0], batch[0, 2])
    np.testing.assert_array_equal(batch[0, 1], tracker.gain(2.0))


def test_frozen_time_gains_solve_the_algebraic_riccati_equation_at_the_nodes(frozen, solution):
    np.testing.assert_array_equal(frozen.times, solution.times)
    assert frozen.gains.shape == (solution.times.size, 3, 10)
    for node in (1, solution.times.size // 2, solution.times.size - 1):
        t = solution.times[node]
        A, B = frozen.linearization(t)
        P = frozen.riccati(t)
        residual = A.T @ P + P @ A - P @ B @ B.T @ P + DEFAULT_Q
        assert np.abs(residual).max() < 1e-8 * max(1.0, np.abs(P).max()) ** 2
        assert np.linalg.eigvalsh(P).min() > 0
        np.testing.assert_allclose(frozen.gain(t), B.T @ P, rtol=1e-12, atol=1e-12)
        assert np.linalg.eigvals(A - B @ frozen.gain(t)).real.max() < 0  # stabilizing
    # Linear in time between the nodes.
    t = 0.5 * (solution.times[10] + solution.times[11])
    np.testing.assert_allclose(frozen.gain(t), 0.5 * (frozen.gains[10] + frozen.gains[11]), rtol=1e-12)


def test_frozen_time_failure_names_the_node(solution):
    # Q = 0 leaves the aircraft-position integrators undetectable: no stabilizing solution.
    with pytest.raises(RiccatiError, match=r"LGL node 0 \(t = 0\.0000 s\)") as caught:
        LQRTracker(solution, Q=np.zeros((10, 10)), mode="frozen-time")
    assert caught.value.node == 0 and caught.value.time == 0.0


def test_nominal_is_the_solution_and_continues_kinematically_after_final_time(tracker, solution):
    t = np.array([0.0, 7.3, solution.final_time])
    state, control = tracker.nominal(t)
    np.testing.assert_array_equal(state, solution.state_at(t))
    np.testing.assert_array_equal(control, solution.control_at(t))
    final = solution.states[-1]
    state, control = tracker.nominal(solution.final_time + 2.0)
    np.testing.assert_allclose(state[:5], final[:5] + 2.0 * final[5:], rtol=1e-12)
    np.testing.assert_array_equal(state[5:], final[5:])
    np.testing.assert_array_equal(control, solution.controls[-1])


@pytest.mark.parametrize("mode", ["tracker", "frozen"])
def test_control_is_nominal_on_the_nominal_and_feedback_off_it(mode, request, solution):
    tracker = request.getfixturevalue(mode)
    t = np.array([3.0, 20.0, 38.0])
    state, control = tracker.nominal(t)
    np.testing.assert_allclose(tracker.control(state, t), np.clip(control, -model.CONTROL_BOUNDS,
                                                                  model.CONTROL_BOUNDS), atol=1e-12)
    perturbed = state[1].copy()
    perturbed[0] += 5.0  # aircraft 5 m ahead of the nominal
    expected = control[1] - tracker.gain(20.0) @ (np.array([5.0] + [0.0] * 9) / model.STATE_SCALE) \
        * model.ACCELERATION_SCALE
    np.testing.assert_allclose(tracker.control(perturbed, 20.0), np.clip(expected, -model.CONTROL_BOUNDS,
                                                                          model.CONTROL_BOUNDS), atol=1e-12)
    assert tracker.control(perturbed, 20.0)[0] < control[1][0]  # it slows the aircraft down
    # Saturation at the paper's bounds.
    far = state[1].copy()
    far[5] += 60.0
    far[6] -= 60.0
    saturated = tracker.control(far, 20.0)
    assert np.all(np.abs(saturated) <= model.CONTROL_BOUNDS)
    assert np.any(np.abs(saturated) == model.CONTROL_BOUNDS)
    assert tracker.control(state, t).shape == (3, 3)


def test_invalid_arguments_raise_value_error(solution, tracker):
    with pytest.raises(ValueError, match="mode"):
        LQRTracker(solution, mode="infinite")
    with pytest.raises(ValueError, match="RendezvousSolution"):
        LQRTracker(object())
    with pytest.raises(ValueError, match=r"Q must have shape \(10, 10\)"):
        LQRTracker(solution, Q=np.eye(9))
    asymmetric = np.eye(10)
    asymmetric[0, 1] = 1.0
    with pytest.raises(ValueError, match="Q must be symmetric"):
        LQRTracker(solution, Q=asymmetric)
    with pytest.raises(ValueError, match="Q must be positive semi-definite"):
        LQRTracker(solution, Q=-np.eye(10))
    with pytest.raises(ValueError, match="Q must be finite"):
        LQRTracker(solution, Q=np.full((10, 10), np.nan))
    with pytest.raises(ValueError, match=r"R must have shape \(3, 3\)"):
        LQRTracker(solution, R=np.eye(10))
    with pytest.raises(ValueError, match="R must be positive definite"):
        LQRTracker(solution, R=np.diag([1.0, 1.0, 0.0]))
    with pytest.raises(ValueError, match="grid_step"):
        LQRTracker(solution, grid_step=0.0)
    with pytest.raises(ValueError, match="state must have shape"):
        tracker.control(np.zeros(9), 1.0)
    with pytest.raises(ValueError, match="t must be"):
        tracker.control(np.zeros((2, 10)), np.zeros(3))
    assert "finite-horizon" in repr(tracker)
    np.testing.assert_array_equal(tracker.R, DEFAULT_R)


def test_terminal_tip_weight_adds_the_tip_jacobian_to_the_terminal_weight(solution):
    import casadi

    weighted = LQRTracker(solution, terminal_tip_weight=1e4)
    x = casadi.SX.sym("x", model.STATE_DIM)
    tip = casadi.vertcat(*model.tip_kinematics_casadi(x, solution.params.lower_link_length / 1000.0)[:2])
    C = np.array(casadi.Function("C", [x], [casadi.jacobian(tip, x)])(solution.states[-1] / model.STATE_SCALE))
    np.testing.assert_allclose(weighted.riccati(solution.final_time), DEFAULT_Q + 1e4 * C.T @ C, rtol=1e-9, atol=1e-6)
    with pytest.raises(ValueError, match="terminal_tip_weight"):
        LQRTracker(solution, terminal_tip_weight=-1.0)
    with pytest.raises(ValueError, match="finite-horizon"):
        LQRTracker(solution, mode="frozen-time", terminal_tip_weight=1.0)
