"""Exact checks of the LGL numerics in ``baselines/lgl.py``."""
import numpy as np
import pytest
from numpy.polynomial import legendre as npleg

from baselines.lgl import (
    barycentric_weights,
    differentiation_matrix,
    interpolate,
    legendre,
    lgl_nodes,
    lgl_weights,
    nodes_and_weights,
)

EPS = np.finfo(float).eps
DEGREES = (1, 2, 3, 4, 7, 20, 30, 50, 90)


def legendre_series(k):
    """Coefficients of P_k in numpy's Legendre basis."""
    coefficients = np.zeros(k + 1)
    coefficients[k] = 1.0
    return coefficients


CLOSED_FORMS = {
    1: ([-1, 1], [1, 1]),
    2: ([-1, 0, 1], [1 / 3, 4 / 3, 1 / 3]),
    3: ([-1, -1 / np.sqrt(5), 1 / np.sqrt(5), 1], [1 / 6, 5 / 6, 5 / 6, 1 / 6]),
    4: ([-1, -np.sqrt(3 / 7), 0, np.sqrt(3 / 7), 1], [1 / 10, 49 / 90, 32 / 45, 49 / 90, 1 / 10]),
}


@pytest.mark.parametrize("N", sorted(CLOSED_FORMS))
def test_nodes_and_weights_match_closed_forms(N):
    nodes, weights = nodes_and_weights(N)
    expected_nodes, expected_weights = CLOSED_FORMS[N]
    np.testing.assert_allclose(nodes, expected_nodes, rtol=0, atol=2 * EPS)
    np.testing.assert_allclose(weights, expected_weights, rtol=2 * EPS, atol=0)


@pytest.mark.parametrize("N", DEGREES)
def test_nodes_are_ascending_symmetric_roots_of_the_derivative(N):
    nodes = lgl_nodes(N)
    assert nodes.shape == (N + 1,)
    assert nodes[0] == -1.0 and nodes[-1] == 1.0
    assert np.all(np.diff(nodes) > 0)
    np.testing.assert_array_equal(nodes, -nodes[::-1])
    if N > 1:
        # P_N' at a node perturbed by dx is about P_N''(x) dx, so scale the
        # residual by |P_N''|: it bounds the node error in units of x.
        derivative = npleg.legder(legendre_series(N))
        residual = npleg.legval(nodes[1:-1], derivative)
        curvature = npleg.legval(nodes[1:-1], npleg.legder(derivative))
        assert np.max(np.abs(residual / curvature)) < 1e-15


def test_nodes_match_high_precision_roots_at_n90():
    mpmath = pytest.importorskip("mpmath")
    N = 90
    with mpmath.workdps(40):
        nodes = lgl_nodes(N)
        for node in nodes[1 : N // 2 + 1]:  # the rest by symmetry (tested above)
            root = mpmath.findroot(lambda t: mpmath.diff(lambda s: mpmath.legendre(N, s), t), mpmath.mpf(node))
            assert abs(float(root - node)) <= EPS


@pytest.mark.parametrize("N", DEGREES)
def test_weights_closed_form_and_sum(N):
    nodes, weights = nodes_and_weights(N)
    np.testing.assert_array_equal(lgl_weights(N), weights)
    p_n, _ = legendre(N, nodes)
    np.testing.assert_allclose(weights, 2.0 / (N * (N + 1) * p_n**2), rtol=1e-15)
    assert np.all(weights > 0)
    assert abs(weights.sum() - 2.0) < 10 * EPS


@pytest.mark.parametrize("N", DEGREES)
def test_quadrature_is_exact_to_degree_2n_minus_1_and_not_beyond(N):
    nodes, weights = nodes_and_weights(N)
    for k in range(2 * N):
        exact = 2.0 if k == 0 else 0.0  # integral of P_k over [-1, 1]
        quadrature = weights @ npleg.legval(nodes, legendre_series(k))
        assert abs(quadrature - exact) < 20 * EPS, k
    # Degree 2N is where Lobatto quadrature stops being exact: sum w P_N^2 = 2/N,
    # whereas the integral is 2/(2N+1).
    assert abs(weights @ npleg.legval(nodes, legendre_series(N)) ** 2 - 2.0 / N) < 1e-13


@pytest.mark.parametrize("N", DEGREES)
def test_differentiation_matrix_is_exact_on_polynomials_of_degree_n(N):
    nodes = lgl_nodes(N)
    D = differentiation_matrix(nodes)
    # Round-off budget. The node values of P_k carry errors of a few eps, and any
    # differentiation matrix multiplies those by up to its norm ||D||_inf ~ N^2
    # (9541 at N = 90). Against exact arithmetic (mpmath, test below) D stays
    # within 1.3 eps ||D||_inf; against numpy's own legval/legder (whose derivative
    # series sums coefficients up to 2k) we measured up to 53 eps ||D||_inf at
    # N = 90. 100 eps ||D||_inf is ~2e-10 absolute at N = 90, i.e. 5e-14 of
    # max |P_90'| = 4095, and still catches any error in a single entry of D.
    tolerance = 100 * EPS * np.abs(D).sum(axis=1).max()
    for k in range(N + 1):
        values = npleg.legval(nodes, legendre_series(k))
        exact = npleg.legval(nodes, npleg.legder(legendre_series(k)))
        assert np.max(np.abs(D @ values - exact)) < tolerance, k


def test_differentiation_matrix_against_exact_arithmetic_at_n90():
    mpmath = pytest.importorskip("mpmath")
    N = 90
    nodes = lgl_nodes(N)
    D = differentiation_matrix(nodes)
    with mpmath.workdps(40):
        for k in (1, 2, 45, 89, 90):
            x = [mpmath.mpf(node) for node in nodes]
            values = np.array([float(mpmath.legendre(k, t)) for t in x])
            exact = np.array(
                [k * (k + 1) / 2 * float(t) ** (k + 1) if abs(t) == 1
                 else float(k * (t * mpmath.legendre(k, t) - mpmath.legendre(k - 1, t)) / (t * t - 1))
                 for t in x]
            )
            # D's own error, from correctly rounded input: measured 1.3 eps ||D||_inf.
            assert np.max(np.abs(D @ values - exact)) < 4 * EPS * np.abs(D).sum(axis=1).max(), k


@pytest.mark.parametrize("N", DEGREES)
def test_differentiation_matrix_known_entries(N):
    nodes = lgl_nodes(N)
    D = differentiation_matrix(nodes)
    scale = N * (N + 1) / 4
    # Closed forms: D_00 = -N(N+1)/4, D_NN = N(N+1)/4, the other diagonal entries 0,
    # and D_ij = P_N(x_i) / (P_N(x_j) (x_i - x_j)) off the diagonal.
    # (The trick's diagonal carries the rounding of a row sum: 3.5e-14 of the
    # scale measured at N = 90.)
    assert abs(D[0, 0] + scale) < 1e-13 * scale and abs(D[-1, -1] - scale) < 1e-13 * scale
    assert np.all(np.abs(np.diag(D)[1:-1]) < 1e-13 * scale)
    p_n, _ = legendre(N, nodes)
    off = ~np.eye(N + 1, dtype=bool)
    closed = p_n[:, None] / (p_n[None, :] * (nodes[:, None] - nodes[None, :] + np.eye(N + 1)))
    np.testing.assert_allclose(D[off], closed[off], rtol=1e-12)
    # The negative-sum trick: each row sums to zero up to the rounding of the sum.
    row_sums = np.abs(D.sum(axis=1))
    assert np.all(row_sums <= (N + 1) * EPS * np.abs(D).sum(axis=1))


@pytest.mark.parametrize("N", DEGREES)
def test_summation_by_parts(N):
    nodes, weights = nodes_and_weights(N)
    D = differentiation_matrix(nodes)
    W = np.diag(weights)
    boundary = np.zeros((N + 1, N + 1))
    boundary[0, 0], boundary[-1, -1] = -1.0, 1.0
    # Discrete integration by parts: exact because LGL quadrature of the degree
    # 2N - 1 product p q' is exact; round-off as in the derivative test, times w.
    np.testing.assert_allclose(D.T @ W + W @ D, boundary, rtol=0, atol=1e-12)


@pytest.mark.parametrize("N", DEGREES)
def test_interpolation_reproduces_degree_n_polynomials(N):
    rng = np.random.default_rng(N)
    nodes = lgl_nodes(N)
    coefficients = rng.standard_normal((N + 1, 3))  # three polynomials of degree N
    points = np.concatenate([rng.uniform(-1, 1, 200), [-1.0, 1.0]])
    exact = npleg.legval(points, coefficients).T  # (202, 3)
    values = npleg.legval(nodes, coefficients).T
    result = interpolate(nodes, values, points)
    assert result.shape == (points.size, 3)
    # LGL interpolation is well conditioned (Lebesgue constant ~ log N), so the
    # error is a few eps times the size of the coefficients.
    np.testing.assert_allclose(result, exact, rtol=0, atol=1e-13 * np.abs(coefficients).sum())
    one = interpolate(nodes, values[:, 0], points)
    assert one.shape == points.shape
    np.testing.assert_allclose(one, exact[:, 0], rtol=0, atol=1e-13 * np.abs(coefficients).sum())


def test_interpolation_is_exact_at_nodes_and_keeps_shapes():
    nodes = lgl_nodes(12)
    values = np.random.default_rng(0).standard_normal((13, 2))
    np.testing.assert_array_equal(interpolate(nodes, values, nodes), values)
    np.testing.assert_array_equal(interpolate(nodes, values[:, 1], nodes[3]), values[3, 1])
    assert interpolate(nodes, values, 0.3).shape == (2,)
    assert interpolate(nodes, values, np.zeros((4, 5))).shape == (4, 5, 2)
    weights = barycentric_weights(nodes)
    np.testing.assert_array_equal(interpolate(nodes, values, 0.3, weights), interpolate(nodes, values, 0.3))


def test_barycentric_weights_for_lgl_are_proportional_to_one_over_p_n():
    N = 90
    nodes = lgl_nodes(N)
    p_n, _ = legendre(N, nodes)
    expected = 1.0 / p_n
    expected /= np.max(np.abs(expected))
    b = barycentric_weights(nodes)
    np.testing.assert_allclose(b * np.sign(b[-1]) * np.sign(expected[-1]), expected, rtol=1e-12)


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "4"])
def test_invalid_degree_raises(bad):
    with pytest.raises(ValueError, match="N must be an integer"):
        lgl_nodes(bad)


def test_invalid_nodes_raise():
    with pytest.raises(ValueError, match="distinct"):
        differentiation_matrix([0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="1-D"):
        barycentric_weights([[0.0, 1.0]])
    with pytest.raises(ValueError, match="values must have shape"):
        interpolate([0.0, 1.0], [1.0, 2.0, 3.0], 0.5)
