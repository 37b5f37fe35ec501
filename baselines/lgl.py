"""Legendre-Gauss-Lobatto (LGL) numerics for the pseudospectral baseline.

Small pure NumPy functions, each tested exactly in ``tests/test_lgl.py``:

* :func:`lgl_nodes` and :func:`lgl_weights`: the N+1 LGL points on ``[-1, 1]``
  (the endpoints and the roots of ``P_N'``) and their quadrature weights,
  exact for polynomials of degree ``2N - 1``;
* :func:`barycentric_weights`, :func:`differentiation_matrix` and
  :func:`interpolate`: the Lagrange interpolant through any set of distinct
  nodes, its derivative at the nodes, and its value anywhere, all in the
  numerically stable barycentric form (Berrut and Trefethen, SIAM Review 2004).
"""
from __future__ import annotations

import numpy as np

__all__ = [
    "legendre",
    "lgl_nodes",
    "lgl_weights",
    "nodes_and_weights",
    "barycentric_weights",
    "differentiation_matrix",
    "interpolate",
]


def _check_degree(N) -> int:
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 1:
        raise ValueError(f"the polynomial degree N must be an integer >= 1, got {N!r}")
    return int(N)


def legendre(N: int, x) -> tuple[np.ndarray, np.ndarray]:
    """``P_N(x)`` and ``P_{N-1}(x)`` by the three-term recurrence (stable on [-1, 1])."""
    N = _check_degree(N)
    x = np.asarray(x, dtype=float)
    previous, current = np.ones_like(x), x.copy()
    for k in range(1, N):
        previous, current = current, ((2 * k + 1) * x * current - k * previous) / (k + 1)
    return current, previous


def lgl_nodes(N: int) -> np.ndarray:
    """The N+1 Legendre-Gauss-Lobatto nodes on ``[-1, 1]``, ascending.

    Newton's iteration on ``f(x) = x P_N(x) - P_{N-1}(x) = (x^2 - 1) P_N'(x) / N``,
    whose roots are exactly the LGL nodes and whose derivative is
    ``f'(x) = (N+1) P_N(x)`` (by ``x P_N' - P_{N-1}' = N P_N``), so the step needs
    the recurrence only. Started from the Chebyshev-Gauss-Lobatto points, which
    lie within ``O(1/N^2)`` of the LGL points, it converges quadratically at
    every node and keeps the endpoints fixed. The result is symmetrised, because
    the exact nodes are.
    """
    N = _check_degree(N)
    x = -np.cos(np.pi * np.arange(N + 1) / N)
    for _ in range(100):
        p_n, p_n1 = legendre(N, x)
        step = (x * p_n - p_n1) / ((N + 1) * p_n)
        x = x - step
        if np.max(np.abs(step)) < 1e-16:
            break
    x = 0.5 * (x - x[::-1])
    x[0], x[-1] = -1.0, 1.0
    if N % 2 == 0:
        x[N // 2] = 0.0
    return x


def lgl_weights(N: int, nodes: np.ndarray | None = None) -> np.ndarray:
    """LGL quadrature weights ``w_i = 2 / (N (N+1) P_N(x_i)^2)``."""
    N = _check_degree(N)
    nodes = lgl_nodes(N) if nodes is None else np.asarray(nodes, dtype=float)
    if nodes.shape != (N + 1,):
        raise ValueError(f"nodes must have shape ({N + 1},) for N={N}, got {nodes.shape}")
    p_n, _ = legendre(N, nodes)
    return 2.0 / (N * (N + 1) * p_n**2)


def nodes_and_weights(N: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`lgl_nodes` and :func:`lgl_weights` together."""
    nodes = lgl_nodes(N)
    return nodes, lgl_weights(N, nodes)


def _check_nodes(nodes) -> np.ndarray:
    nodes = np.asarray(nodes, dtype=float)
    if nodes.ndim != 1 or nodes.size < 2:
        raise ValueError(f"nodes must be a 1-D array of at least 2 points, got shape {nodes.shape}")
    if np.unique(nodes).size != nodes.size:
        raise ValueError("nodes must be distinct")
    return nodes


def barycentric_weights(nodes) -> np.ndarray:
    """Barycentric weights ``b_j = 1 / prod_{k != j} (x_j - x_k)``, scaled to max |b| = 1.

    Every difference is multiplied by ``4 / (max - min)`` (four over the
    interval's length, its inverse logarithmic capacity) before the product, so
    that the product neither overflows nor underflows for hundreds of nodes; the
    common factor cancels in every formula that uses the weights.
    """
    nodes = _check_nodes(nodes)
    differences = (nodes[:, None] - nodes[None, :]) * (4.0 / (nodes.max() - nodes.min()))
    np.fill_diagonal(differences, 1.0)
    weights = 1.0 / np.prod(differences, axis=1)
    return weights / np.max(np.abs(weights))


def differentiation_matrix(nodes) -> np.ndarray:
    """Matrix ``D`` with ``(D f)_i = p'(x_i)``, ``p`` the interpolant of ``f`` at the nodes.

    Off the diagonal ``D_ij = (b_j / b_i) / (x_i - x_j)``; at LGL nodes this is
    ``P_N(x_i) / (P_N(x_j) (x_i - x_j))``. The diagonal is set by the
    negative-sum trick ``D_ii = -sum_{j != i} D_ij``: it makes ``D`` annihilate
    constants to round-off and keeps the error in derivatives near ``1e-12`` for
    N = 90, where the closed-form diagonal loses digits by cancellation.
    """
    nodes = _check_nodes(nodes)
    b = barycentric_weights(nodes)
    differences = nodes[:, None] - nodes[None, :]
    np.fill_diagonal(differences, 1.0)
    matrix = (b[None, :] / b[:, None]) / differences
    np.fill_diagonal(matrix, 0.0)
    np.fill_diagonal(matrix, -matrix.sum(axis=1))
    return matrix


def interpolate(nodes, values, x, weights: np.ndarray | None = None) -> np.ndarray:
    """Evaluate the Lagrange interpolant through ``(nodes, values)`` at ``x``.

    ``values`` has shape ``(n,)`` or ``(n, k)`` (``n = len(nodes)``); ``x`` is a
    scalar or an array. The result has shape ``x.shape`` or ``x.shape + (k,)``.
    Uses the second (true) barycentric formula, which is stable for any ``x``;
    at a node it returns the node's value exactly. ``weights`` may pass
    precomputed :func:`barycentric_weights`.
    """
    nodes = _check_nodes(nodes)
    values = np.asarray(values, dtype=float)
    if values.ndim not in (1, 2) or values.shape[0] != nodes.size:
        raise ValueError(f"values must have shape ({nodes.size},) or ({nodes.size}, k), got {values.shape}")
    b = barycentric_weights(nodes) if weights is None else np.asarray(weights, dtype=float)
    x = np.asarray(x, dtype=float)
    flat = x.reshape(-1)
    table = values.reshape(nodes.size, -1)

    differences = flat[:, None] - nodes[None, :]
    exact = differences == 0.0
    on_node = exact.any(axis=1)
    differences[exact] = 1.0  # placeholder; these rows are overwritten below
    kernel = b[None, :] / differences
    result = (kernel @ table) / kernel.sum(axis=1, keepdims=True)
    if on_node.any():
        result[on_node] = table[np.argmax(exact[on_node], axis=1)]
    return result.reshape(x.shape + values.shape[1:])
