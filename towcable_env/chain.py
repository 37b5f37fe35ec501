"""The N-link cable of ``docs/model.md`` ("The N-link cable", issue 19), written once.

The upper link is the reeled link of :mod:`towcable_env.model`; the lower ``l2`` is split
into ``links - 1`` equal rigid links, each with its share of the cable's mass and its own
drag at its centre, the payload at the tip. ``links = 2`` is the two-link model (the same
accelerations to rounding, tests/test_chain.py). The equations are written a single time,
in :func:`make_chain_equations`, over ``sin``, ``cos``, ``sqrt`` and plain arithmetic, and
instantiated for

* ``math`` (one state, plain floats and lists),
* NumPy (batches of states, shape ``(n, 2 links + 6)``),
* CasADi (``SX``/``MX`` symbols, for exact derivatives),
* Numba (a compiled scalar function writing into arrays),

so the four versions are the same source lines. They solve the mass matrix with the
articulated-body recursion of the planar chain, in ``O(links)``: ``benchmarks/bench_chain.py``
measured it 4 to 11 times as fast as assembling Kane's ``N x N`` mass matrix and solving it
(:func:`dense_chain_equations_numba`, ``numpy.linalg.solve`` in Numba) at every N of 2, 4, 8, 16
and 32 (the dense solve at 0.09 to 0.25 times its evaluations per second, three runs on a shared
two-core x86_64); at N = 2 the two-link model's closed form is 2.1 to 3.2 times as fast again.

RK4 (:func:`chain_rk4`) needs a step that shrinks with the links: the lower links' zigzag
(:func:`highest_link_frequency`) grows as ``N - 1``. The rule, measured in docs/model.md's
manoeuvre: ``h <= min(0.05 s, 2.3 / omega_max)``.

The environment flies it with ``cable_links=N`` (:mod:`towcable_env.integrator` runs
:func:`make_chain_link_terms` over blocks of states in SIMD lanes; :func:`max_rk4_step` is its step).

Coordinates, SI units: ``q = (x, y, theta_1, ..., theta_N, l)``; the state is
``(q, qdot)``, ``2 N + 6`` entries, in the order of :func:`chain_state_names` (``N = 2``
is :data:`towcable_env.model.STATE_NAMES`). Controls and wind as in
:func:`towcable_env.model.state_derivative`. :mod:`towcable_env.model` imports nothing
from here.
"""
from __future__ import annotations

import functools
import math

import numba
import numpy as np

from .model import DEFAULT_PARAMS, CableParams, derivative_inputs, is_casadi
from .validation import integer, real_number

__all__ = ["chain_state_dim", "chain_state_names", "make_chain_link_terms", "make_chain_equations",
           "compiled_chain_link_terms", "chain_equations_math",
           "chain_equations_numpy", "casadi_chain_equations", "chain_equations_numba", "dense_chain_equations_numba",
           "chain_state_derivative", "chain_state_from_two_link", "make_chain_kinematics", "chain_joint_positions",
           "chain_joint_velocities", "chain_tip_position", "chain_tip_velocity", "chain_link_centres",
           "highest_link_frequency", "chain_rk4", "ENV_LINKS_RANGE", "check_env_links", "links_of_state",
           "make_chain_observed_kinematics", "chain_observed_kinematics_math", "chain_observed_state", "max_rk4_step"]

#: Scratch entries per link that :func:`make_chain_equations`' function needs in ``work``.
WORK_PER_LINK = 6
#: The environment's ``cable_links``: from the two-link model to 32 links (docs/model.md measured RK4 there).
ENV_LINKS_RANGE = (2, 32)


def _check_links(links) -> int:
    return integer(links, "links (the number of rigid links of the cable)", minimum=2)


def check_env_links(links) -> int:
    """The environment's ``cable_links`` as an ``int``, or ``ValueError`` naming the allowed values."""
    low, high = ENV_LINKS_RANGE
    if isinstance(links, bool) or not isinstance(links, (int, np.integer)) or not low <= links <= high:
        raise ValueError(f"cable_links (the number of rigid links of the cable) must be an integer from {low} to "
                         f"{high}, got {links!r}")
    return int(links)


def links_of_state(state) -> int:
    """The number of links of a state whose last axis holds ``2 links + 6`` entries (10: two links), or
    ``ValueError``."""
    size = np.shape(state)[-1] if np.ndim(state) else 0
    if size < 10 or size % 2:
        raise ValueError(f"a cable state has 2 N + 6 entries for N >= 2 links (10 for two), got shape "
                         f"{np.shape(state)}")
    return (size - 6) // 2


def chain_state_dim(links) -> int:
    """``2 links + 6``: the length of the N-link state. ``ValueError`` unless ``links`` is an integer >= 2."""
    return 2 * _check_links(links) + 6


def chain_state_names(links) -> tuple[str, ...]:
    """Names of the state's entries: ``x, y, theta1..thetaN, l, xd, yd, theta1d..thetaNd, ld``."""
    links = _check_links(links)
    angles = tuple(f"theta{k}" for k in range(1, links + 1))
    return ("x", "y", *angles, "l", "xd", "yd", *(f"{name}d" for name in angles), "ld")


def make_chain_link_terms(sqrt):
    """The N-link equations' arithmetic, link by link, over ``sqrt`` (docs/model.md's three passes).

    Returns ``(upper_link_drag, lower_link_drag, payload_load, inward_link, upper_link_acceleration,
    outward_link)``, functions of scalars returning tuples of scalars: the drag on the upper link and the
    velocity of its lower end ``P_1``; a lower link's drag and the velocity of its outboard joint; the payload's
    ``(M, p)`` (``M = m_p I`` as ``m11, m12, m22``); one step of the articulated-body recursion in from the
    payload, ``(M_k, p_k, u = h n_k, n_k . b, L / J)``; the upper link's angular acceleration and ``a_{P_1}``;
    a lower link's angular acceleration and its outboard joint's acceleration. :func:`make_chain_equations`
    runs them over one state's links; the environment's integrator runs each over a block of states in SIMD
    lanes (``towcable_env.integrator``): the same lines either way.
    """

    def upper_link_drag(s1, c1, l, xd, yd, ld, theta1d, wind_x, wind_y, cable_drag, eps):
        e1x, e1y, n1x, n1y = -s1, -c1, -c1, s1
        r1x = xd + ld * e1x + 0.5 * l * theta1d * n1x - wind_x
        r1y = yd + ld * e1y + 0.5 * l * theta1d * n1y - wind_y
        normal = r1x * n1x + r1y * n1y
        drag = -cable_drag * l * sqrt(normal * normal + eps * eps)
        vx = xd + ld * e1x + l * theta1d * n1x  # the joint P_1
        vy = yd + ld * e1y + l * theta1d * n1y
        return drag * r1x, drag * r1y, vx, vy

    def lower_link_drag(s, c, rate, vx, vy, length, wind_x, wind_y, cable_drag, eps):
        nx, ny = -c, s
        rx = vx + 0.5 * length * rate * nx - wind_x
        ry = vy + 0.5 * length * rate * ny - wind_y
        normal = rx * nx + ry * ny
        drag = -cable_drag * length * sqrt(normal * normal + eps * eps)
        return drag * rx, drag * ry, vx + length * rate * nx, vy + length * rate * ny

    def payload_load(vx, vy, wind_x, wind_y, payload_drag, mp, g, eps):
        # F = M a_joint + p at the tip: M = mp I, p = -mp g_vec - D_P, g_vec = (0, -g)
        rpx, rpy = vx - wind_x, vy - wind_y
        drag = -payload_drag * sqrt(rpx * rpx + rpy * rpy + eps * eps)
        return mp, 0.0 * mp, mp, -drag * rpx, mp * g - drag * rpy

    def inward_link(s, c, rate, dx, dy, m11, m12, m22, px, py, length, mass, g):
        # The force needed at the link's inboard joint to move it and everything outboard, F = M a_joint + p
        # (M symmetric: m11, m12, m22), from the outboard joint's.
        ex, ey, nx, ny = -s, -c, -c, s
        h11, h12, h22 = 0.5 * mass + m11, m12, 0.5 * mass + m22
        ux, uy = h11 * nx + h12 * ny, h12 * nx + h22 * ny
        inertia = mass * length * length / 3.0 + length * length * (
            nx * (m11 * nx + m12 * ny) + ny * (m12 * nx + m22 * ny))
        spin = length * rate * rate
        bx = 0.5 * dx + spin * (m11 * ex + m12 * ey) - px
        by = -0.5 * mass * g + 0.5 * dy + spin * (m12 * ex + m22 * ey) - py
        nb = nx * bx + ny * by
        ratio = length / inertia
        gain = length * ratio
        return (mass + m11 - gain * ux * ux, m12 - gain * ux * uy, mass + m22 - gain * uy * uy,
                gain * ux * nb - spin * (h11 * ex + h12 * ey) - dx + px,
                gain * uy * nb - spin * (h12 * ex + h22 * ey) + mass * g - dy + py, ux, uy, nb, ratio)

    def upper_link_acceleration(s1, c1, l, ld, theta1d, axx, axy, ldd, d1x, d1y, m11, m12, m22, px, py, mu, g):
        # Kane's equation for theta1 (the reeled link's Coriolis term 2 ld theta1d), with
        # F_2 = M_2 a_{P_1} + p_2 and a_{P_1} linear in theta1dd.
        e1x, e1y, n1x, n1y = -s1, -c1, -c1, s1
        coriolis = 2.0 * ld * theta1d
        base_x = axx + (ldd - l * theta1d * theta1d) * e1x + coriolis * n1x  # a_{P_1} without l theta1dd n1
        base_y = axy + (ldd - l * theta1d * theta1d) * e1y + coriolis * n1y
        n1_m_n1 = n1x * (m11 * n1x + m12 * n1y) + n1y * (m12 * n1x + m22 * n1y)
        inertia = mu * l * l * l / 3.0 + l * l * n1_m_n1
        moment = (-0.5 * mu * l * l * (n1x * axx + n1y * (axy + g) + coriolis) + 0.5 * l * (n1x * d1x + n1y * d1y)
                  - l * (n1x * (m11 * base_x + m12 * base_y + px) + n1y * (m12 * base_x + m22 * base_y + py)))
        theta1dd = moment / inertia
        return theta1dd, base_x + l * theta1dd * n1x, base_y + l * theta1dd * n1y

    def outward_link(s, c, rate, ux, uy, nb, ratio, ax, ay, length):
        acceleration = ratio * (nb - ux * ax - uy * ay)
        return (acceleration, ax - length * acceleration * c - length * rate * rate * (-s),
                ay + length * acceleration * s - length * rate * rate * (-c))

    return upper_link_drag, lower_link_drag, payload_load, inward_link, upper_link_acceleration, outward_link


def make_chain_equations(sin, cos, sqrt, terms=None):
    """Build the N-link equations of motion over the given elementary functions.

    Returns ``chain_equations(state, control, wind, wind_rate, p, links, out, work)``: ``state``
    indexable (``2 links + 6``), ``control`` (3), ``wind`` and ``wind_rate`` (2), ``p``
    (:data:`towcable_env.model.PARAM_VECTOR_NAMES`); it writes the ``2 links + 6`` components of
    the state derivative into ``out`` and uses ``work`` (``WORK_PER_LINK * links`` entries) for the
    per-link values of its passes; both are assignable by index (lists, or float arrays in Numba),
    and it returns ``out``. Three passes over the links (docs/model.md): the velocities and drags
    from the aircraft out, the articulated-body recursion ``F_k = M_k a_{P_{k-1}} + p_k`` from the
    payload in, which leaves the upper link's equation linear in ``theta1dd``, and the
    accelerations from the aircraft out again. Each link's arithmetic is :func:`make_chain_link_terms`'
    (``terms``: those, compiled where the driver is, e.g. by Numba; default built over ``sqrt``).
    """
    upper_link_drag, lower_link_drag, payload_load, inward_link, upper_link_acceleration, outward_link = (
        terms if terms is not None else make_chain_link_terms(sqrt))

    def chain_equations(state, control, wind, wind_rate, p, links, out, work):
        n = links
        g, mu, mp, l2, cable_drag, payload_drag, eps = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
        l = state[n + 2]
        xd, yd, ld = state[n + 3], state[n + 4], state[2 * n + 5]
        theta1d = state[n + 5]
        length = l2 / (n - 1)  # of each lower link
        mass = mu * length
        axx = control[0] + wind_rate[0]  # the aircraft's acceleration: control plus the wind's push
        axy = control[1] + wind_rate[1]
        ldd = control[2]
        # work's blocks: sines, cosines, then per lower link (drag x, drag y) overwritten by u = h n in
        # the recursion, n^T b and L / J.
        sines, cosines, first, second, normal_b, lever = 0, n, 2 * n, 3 * n, 4 * n, 5 * n
        for i in range(n):
            work[sines + i] = sin(state[2 + i])
            work[cosines + i] = cos(state[2 + i])

        # Pass 1, out from the aircraft: air-relative velocities at the link centres, and the drags.
        s1, c1 = work[sines], work[cosines]
        d1x, d1y, vx, vy = upper_link_drag(s1, c1, l, xd, yd, ld, theta1d, wind[0], wind[1], cable_drag, eps)
        for i in range(1, n):
            dx, dy, vx, vy = lower_link_drag(work[sines + i], work[cosines + i], state[n + 5 + i], vx, vy, length,
                                             wind[0], wind[1], cable_drag, eps)
            work[first + i], work[second + i] = dx, dy

        # Pass 2, in from the payload.
        m11, m12, m22, px, py = payload_load(vx, vy, wind[0], wind[1], payload_drag, mp, g, eps)
        for i in range(n - 1, 0, -1):
            m11, m12, m22, px, py, ux, uy, nb, ratio = inward_link(
                work[sines + i], work[cosines + i], state[n + 5 + i], work[first + i], work[second + i],
                m11, m12, m22, px, py, length, mass, g)
            work[first + i], work[second + i], work[normal_b + i], work[lever + i] = ux, uy, nb, ratio

        # The upper link, then pass 3, out again: the joints' accelerations and the lower links' angular
        # accelerations.
        theta1dd, ax, ay = upper_link_acceleration(s1, c1, l, ld, theta1d, axx, axy, ldd, d1x, d1y, m11, m12, m22,
                                                   px, py, mu, g)
        out[0], out[1], out[n + 2], out[n + 3], out[n + 4], out[2 * n + 5] = xd, yd, ld, axx, axy, ldd
        for i in range(n):
            out[2 + i] = state[n + 5 + i]
        out[n + 5] = theta1dd
        for i in range(1, n):
            acceleration, ax, ay = outward_link(work[sines + i], work[cosines + i], state[n + 5 + i],
                                                work[first + i], work[second + i], work[normal_b + i],
                                                work[lever + i], ax, ay, length)
            out[n + 5 + i] = acceleration
        return out

    return chain_equations


_chain_equations_math = make_chain_equations(math.sin, math.cos, math.sqrt)
_chain_equations_numpy = make_chain_equations(np.sin, np.cos, np.sqrt)


def chain_equations_math(state, control, wind, wind_rate, p, links):
    """:func:`make_chain_equations`' function over ``math``, for one state (sequences of floats); returns a list."""
    return _chain_equations_math(state, control, wind, wind_rate, p, links, [0.0] * (2 * links + 6),
                                 [0.0] * (WORK_PER_LINK * links))


def chain_equations_numpy(state, control, wind, wind_rate, p, links):
    """The same over NumPy: ``state`` ``(2 links + 6, n)`` (rows are components), the others ``(3, n)``,
    ``(2, n)`` or unbatched; returns a list of the ``2 links + 6`` component arrays."""
    return _chain_equations_numpy(state, control, wind, wind_rate, p, links, [0.0] * (2 * links + 6),
                                  [0.0] * (WORK_PER_LINK * links))


@functools.lru_cache(maxsize=None)
def _casadi_chain_equations():
    import casadi

    return make_chain_equations(casadi.sin, casadi.cos, casadi.sqrt)


def casadi_chain_equations(state, control, wind, wind_rate, p, links):
    """The same over CasADi's functions, any argument ``SX``/``MX`` (``p`` too, a
    :data:`~towcable_env.model.PARAM_VECTOR_NAMES` vector); returns the components as a list."""
    return _casadi_chain_equations()(state, control, wind, wind_rate, p, links, [0.0] * (2 * links + 6),
                                     [0.0] * (WORK_PER_LINK * links))


#: :func:`make_chain_link_terms` over ``math.sqrt``, each compiled by Numba and inlined where it is called
#: (so that a loop over a block of states around one of them runs in SIMD lanes).
compiled_chain_link_terms = tuple(numba.njit(error_model="numpy", inline="always")(term)
                                  for term in make_chain_link_terms(math.sqrt))
_compiled_chain_equations = numba.njit(error_model="numpy")(
    make_chain_equations(math.sin, math.cos, math.sqrt, compiled_chain_link_terms))


@numba.njit(error_model="numpy")
def chain_equations_numba(state, control, wind, wind_rate, p, links, out, work):
    """:func:`make_chain_equations`' function compiled by Numba: float arrays ``state`` (``2 links + 6``),
    ``control`` (3), ``wind``, ``wind_rate`` (2), ``p``; writes ``out`` (``2 links + 6``) with ``work``
    (``WORK_PER_LINK * links``) as scratch."""
    return _compiled_chain_equations(state, control, wind, wind_rate, p, links, out, work)


@numba.njit(error_model="numpy")
def dense_chain_equations_numba(state, control, wind, wind_rate, p, links, out):
    """The same equations by assembling Kane's ``links x links`` mass matrix ``M`` and its right-hand side
    ``G`` (docs/model.md) and solving ``M theta_dd = G`` with ``numpy.linalg.solve``: ``O(links^2)`` to
    assemble, ``O(links^3)`` to solve. The benchmark's peer of the recursion and the tests' independent
    check of it (it sums Kane's partial velocities directly; Numba and float arrays only)."""
    n = links
    g, mu, mp, l2, cable_drag, payload_drag, eps = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    l = state[n + 2]
    xd, yd, ld = state[n + 3], state[n + 4], state[2 * n + 5]
    length = l2 / (n - 1)
    axx, axy, ldd = control[0] + wind_rate[0], control[1] + wind_rate[1], control[2]
    sines, cosines = np.sin(state[2:n + 2]), np.cos(state[2:n + 2])
    rates = state[n + 5:2 * n + 5]
    lengths = np.full(n, length)
    lengths[0] = l
    masses = mu * lengths
    outboard = np.empty(n)  # mass outboard of each link
    outboard[n - 1] = mp
    for i in range(n - 2, -1, -1):
        outboard[i] = outboard[i + 1] + masses[i + 1]
    matrix = np.empty((n, n))
    for j in range(n):
        matrix[j, j] = lengths[j] ** 2 * (masses[j] / 3.0 + outboard[j])
        for k in range(j + 1, n):
            normals = cosines[j] * cosines[k] + sines[j] * sines[k]
            matrix[j, k] = matrix[k, j] = lengths[j] * lengths[k] * normals * (0.5 * masses[k] + outboard[k])
    # The velocity-dependent part a0 of every joint's acceleration, the drags, then Kane's right-hand
    # side: G_j = sum over the points of (partial velocity j) . (force - mass a0).
    joint_vx, joint_vy = np.empty(n + 1), np.empty(n + 1)  # P_0 = A, ..., P_N = C
    joint_ax, joint_ay = np.empty(n + 1), np.empty(n + 1)
    joint_vx[0], joint_vy[0], joint_ax[0], joint_ay[0] = xd, yd, axx, axy
    drag_x, drag_y = np.empty(n), np.empty(n)
    for i in range(n):
        ex, ey, nx, ny = -sines[i], -cosines[i], -cosines[i], sines[i]
        if i == 0:
            rx = xd + ld * ex + 0.5 * l * rates[0] * nx - wind[0]
            ry = yd + ld * ey + 0.5 * l * rates[0] * ny - wind[1]
            joint_vx[1] = xd + ld * ex + l * rates[0] * nx
            joint_vy[1] = yd + ld * ey + l * rates[0] * ny
            joint_ax[1] = axx + (ldd - l * rates[0] ** 2) * ex + 2.0 * ld * rates[0] * nx
            joint_ay[1] = axy + (ldd - l * rates[0] ** 2) * ey + 2.0 * ld * rates[0] * ny
        else:
            rx = joint_vx[i] + 0.5 * length * rates[i] * nx - wind[0]
            ry = joint_vy[i] + 0.5 * length * rates[i] * ny - wind[1]
            joint_vx[i + 1] = joint_vx[i] + length * rates[i] * nx
            joint_vy[i + 1] = joint_vy[i] + length * rates[i] * ny
            joint_ax[i + 1] = joint_ax[i] - length * rates[i] ** 2 * ex
            joint_ay[i + 1] = joint_ay[i] - length * rates[i] ** 2 * ey
        normal = rx * nx + ry * ny
        factor = -cable_drag * lengths[i] * math.sqrt(normal * normal + eps * eps)
        drag_x[i], drag_y[i] = factor * rx, factor * ry
    rpx, rpy = joint_vx[n] - wind[0], joint_vy[n] - wind[1]
    factor = -payload_drag * math.sqrt(rpx * rpx + rpy * rpy + eps * eps)
    # outboard sum of (force - mass a0), from the payload in
    sum_x = factor * rpx - mp * joint_ax[n]
    sum_y = factor * rpy - mp * g - mp * joint_ay[n]
    rhs = np.empty(n)
    for j in range(n - 1, -1, -1):
        ex, ey, nx, ny = -sines[j], -cosines[j], -cosines[j], sines[j]
        own = 0.5 * lengths[j] * (nx * drag_x[j] + ny * (drag_y[j] - masses[j] * g))
        if j == 0:  # the reeled link's points: a0(s) = a_A + (ldd - s theta1d^2) e1 + 2 ld theta1d n1
            own -= 0.5 * masses[0] * lengths[0] * (nx * axx + ny * axy + 2.0 * ld * rates[0])
        else:  # a0(sigma) = a0(P_{j-1}) - sigma thetad^2 e_j, and n_j . e_j = 0
            own -= 0.5 * masses[j] * lengths[j] * (nx * joint_ax[j] + ny * joint_ay[j])
        rhs[j] = own + lengths[j] * (nx * sum_x + ny * sum_y)
        if j > 0:
            sum_x += drag_x[j] - masses[j] * (joint_ax[j] - 0.5 * length * rates[j] ** 2 * ex)
            sum_y += drag_y[j] - masses[j] * g - masses[j] * (joint_ay[j] - 0.5 * length * rates[j] ** 2 * ey)
    accelerations = np.linalg.solve(matrix, rhs)
    out[0], out[1], out[n + 2], out[n + 3], out[n + 4], out[2 * n + 5] = xd, yd, ld, axx, axy, ldd
    for i in range(n):
        out[2 + i] = rates[i]
        out[n + 5 + i] = accelerations[i]
    return out


def chain_state_derivative(state, control, wind=(0.0, 0.0), wind_rate=(0.0, 0.0), params: CableParams | None = None,
                           links: int = 2):
    """Time derivative of the N-link state (SI units, :func:`chain_state_names`' order).

    Accepts, like :func:`towcable_env.model.state_derivative`,

    * one state: ``state`` of shape ``(2 links + 6,)``, ``control`` ``(3,)``, ``wind`` and
      ``wind_rate`` ``(2,)``; returns shape ``(2 links + 6,)``;
    * a batch: ``state`` ``(n, 2 links + 6)``, ``control`` ``(n, 3)`` (or ``(3,)``), ``wind`` and
      ``wind_rate`` ``(n, 2)`` (or ``(2,)``); returns ``(n, 2 links + 6)``;
    * CasADi ``SX``/``MX`` (any argument symbolic): returns a ``(2 links + 6) x 1`` column.

    ``links`` is the number of rigid links (an integer >= 2; 2 is the two-link model). ``ValueError`` on
    a bad ``links`` or shape.
    """
    dim = chain_state_dim(links)
    p = (params or DEFAULT_PARAMS).as_vector()
    if is_casadi(state, control, wind, wind_rate):
        import casadi

        entries = state.numel() if is_casadi(state) else np.size(state)
        if entries != dim:
            raise ValueError(f"state must have {dim} entries for links={links}, got {entries}")
        return casadi.vertcat(*casadi_chain_equations(state, control, wind, wind_rate, p, links))
    state, control, wind, wind_rate = derivative_inputs(state, control, wind, wind_rate, dim)
    if state.ndim == 1:
        return np.array(chain_equations_math(state.tolist(), control.tolist(), wind.tolist(), wind_rate.tolist(),
                                             p.tolist(), links))
    result = chain_equations_numpy(state.T, control.T, wind.T, wind_rate.T, p, links)
    return np.stack(np.broadcast_arrays(*result), axis=-1)


def chain_state_from_two_link(state, links) -> np.ndarray:
    """The N-link state of a two-link ``state`` (``(..., 10)``): every lower link at ``theta2``, turning at
    ``theta2d`` (the lower link straight, as the two-link model has it)."""
    links = _check_links(links)
    state = np.asarray(state, dtype=float)
    if state.shape[-1:] != (10,):
        raise ValueError(f"state must have shape (..., 10), got {state.shape}")
    lower = np.repeat(state[..., 3:4], links - 1, axis=-1)
    lower_rates = np.repeat(state[..., 8:9], links - 1, axis=-1)
    return np.concatenate([state[..., :3], lower, state[..., 4:8], lower_rates, state[..., 9:10]], axis=-1)


# ---------------------------------------------------------------------------
# Kinematics


def make_chain_observed_kinematics(sin, cos, atan2, floor):
    """What the environment observes of an N-link state, over the given elementary functions.

    Returns ``observed(state, links, lower_link_length)`` -> ``(tip_x, tip_y, tip_vx, tip_vy, chord, chord_rate)``:
    the tip ``C = P_N`` and its velocity, and the angle and rate of the chord from the upper link's lower end
    ``P_1`` to the tip, ``C - P_1 = L sum_k e_k`` (``k = 2 .. N``). The chord's angle is measured as a link's
    (from the downward vertical, positive trailing), within ``pi`` of the lower links' mean angle (so it
    follows them past ``+-pi``); its rate is ``(c x c_dot) / |c|^2``. With the lower links aligned, the chord is
    that common angle and the mean of their rates: for ``links = 2``, the lower link's ``theta2, theta2d``
    (to rounding; the environment observes two links' states directly).
    """

    def observed(state, links, lower_link_length):
        n = links
        length = lower_link_length / (n - 1)
        l, ld = state[n + 2], state[2 * n + 5]
        s, c, rate = sin(state[2]), cos(state[2]), state[n + 5]
        sum_sin, sum_cos, sum_sin_rate, sum_cos_rate, mean = 0.0 * s, 0.0 * s, 0.0 * s, 0.0 * s, 0.0 * s
        for i in range(1, n):
            s_k, c_k, rate_k = sin(state[2 + i]), cos(state[2 + i]), state[n + 5 + i]
            sum_sin, sum_cos = sum_sin + s_k, sum_cos + c_k
            sum_sin_rate, sum_cos_rate = sum_sin_rate + s_k * rate_k, sum_cos_rate + c_k * rate_k
            mean = mean + state[2 + i]
        mean = mean / (n - 1)
        # C = A + l e1 + L sum e_k, e = (-sin, -cos); its rate adds ld e1 + l theta1d n1 + L sum thetad_k n_k.
        tip_x = state[0] - l * s - length * sum_sin
        tip_y = state[1] - l * c - length * sum_cos
        tip_vx = state[n + 3] - ld * s - l * rate * c - length * sum_cos_rate
        tip_vy = state[n + 4] - ld * c + l * rate * s + length * sum_sin_rate
        offset = atan2(sum_sin, sum_cos) - mean
        chord = mean + offset - 2.0 * math.pi * floor(offset / (2.0 * math.pi) + 0.5)
        chord_rate = (sum_cos * sum_cos_rate + sum_sin * sum_sin_rate) / (sum_sin * sum_sin + sum_cos * sum_cos)
        return tip_x, tip_y, tip_vx, tip_vy, chord, chord_rate

    return observed


chain_observed_kinematics_math = make_chain_observed_kinematics(math.sin, math.cos, math.atan2, math.floor)
_chain_observed_kinematics_numpy = make_chain_observed_kinematics(np.sin, np.cos, np.arctan2, np.floor)


def chain_observed_state(state, params: CableParams | None = None) -> np.ndarray:
    """The two-link layout the environment observes of N-link state(s) ``(..., 2 N + 6)``: ``(x, y, theta1,
    chord, l, xd, yd, theta1d, chord_rate, ld)``, the chord from the upper link's lower end to the tip
    (:func:`make_chain_observed_kinematics`). Two-link states are returned as they are (a copy)."""
    state = np.array(state, dtype=float)
    links = links_of_state(state)
    if links == 2:
        return state
    n = links
    kinematics = _chain_observed_kinematics_numpy(np.moveaxis(state, -1, 0), n,
                                                  (params or DEFAULT_PARAMS).lower_link_length)
    chord, chord_rate = np.broadcast_arrays(*kinematics[4:], state[..., 0])[:2]
    return np.stack([state[..., 0], state[..., 1], state[..., 2], chord, state[..., n + 2], state[..., n + 3],
                     state[..., n + 4], state[..., n + 5], chord_rate, state[..., 2 * n + 5]], axis=-1)


def make_chain_kinematics(sin, cos):
    """Joint positions and velocities over the given ``sin``/``cos``, like the equations.

    Returns ``chain_kinematics(state, links, lower_link_length)`` -> ``(xs, ys, vxs, vys)``, lists of
    ``links + 1`` entries: the aircraft ``A = P_0``, the joints ``P_1 .. P_{N-1}`` and the tip
    ``C = P_N`` (``P_1 = A + l e_1``, ``P_k = P_{k-1} + L e_k``, ``L = l2 / (N - 1)``).
    """

    def chain_kinematics(state, links, lower_link_length):
        n = links
        length = lower_link_length / (n - 1)
        l, ld = state[n + 2], state[2 * n + 5]
        s, c, rate = sin(state[2]), cos(state[2]), state[n + 5]
        x, y = state[0] - l * s, state[1] - l * c
        vx, vy = state[n + 3] - ld * s - l * rate * c, state[n + 4] - ld * c + l * rate * s
        xs, ys, vxs, vys = [state[0], x], [state[1], y], [state[n + 3], vx], [state[n + 4], vy]
        for i in range(1, n):
            s, c, rate = sin(state[2 + i]), cos(state[2 + i]), state[n + 5 + i]
            x, y = x - length * s, y - length * c
            vx, vy = vx - length * rate * c, vy + length * rate * s
            xs.append(x)
            ys.append(y)
            vxs.append(vx)
            vys.append(vy)
        return xs, ys, vxs, vys

    return chain_kinematics


_chain_kinematics_numpy = make_chain_kinematics(np.sin, np.cos)


def _kinematics(state, links, params):
    dim = chain_state_dim(links)
    state = np.asarray(state, dtype=float)
    if state.shape[-1:] != (dim,):
        raise ValueError(f"state must have shape (..., {dim}) for links={links}, got {state.shape}")
    xs, ys, vxs, vys = _chain_kinematics_numpy(np.moveaxis(state, -1, 0), links,
                                               (params or DEFAULT_PARAMS).lower_link_length)
    positions = np.stack([np.stack(np.broadcast_arrays(*xs), axis=-1), np.stack(np.broadcast_arrays(*ys), axis=-1)],
                         axis=-1)
    velocities = np.stack([np.stack(np.broadcast_arrays(*vxs), axis=-1),
                           np.stack(np.broadcast_arrays(*vys), axis=-1)], axis=-1)
    return positions, velocities


def chain_joint_positions(state, links, params: CableParams | None = None) -> np.ndarray:
    """``(..., links + 1, 2)``: the aircraft, the joints and the tip (m)."""
    return _kinematics(state, links, params)[0]


def chain_joint_velocities(state, links, params: CableParams | None = None) -> np.ndarray:
    """``(..., links + 1, 2)``: their velocities (m/s; the aircraft's end of the upper link is ``A``'s)."""
    return _kinematics(state, links, params)[1]


def chain_tip_position(state, links, params: CableParams | None = None) -> np.ndarray:
    """Payload position ``C = P_N`` (m), ``(..., 2)``."""
    return chain_joint_positions(state, links, params)[..., -1, :]


def chain_tip_velocity(state, links, params: CableParams | None = None) -> np.ndarray:
    """Payload velocity (m/s), ``(..., 2)``."""
    return chain_joint_velocities(state, links, params)[..., -1, :]


def chain_link_centres(state, links, params: CableParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities ``(..., links, 2)`` of the material points at the links' centres, where the
    drag acts. The upper link's centre moves with ``Adot + ld e1 + (l / 2) theta1d n1``: its material
    point moves out with the reel, not the midpoint of ``A`` and ``P_1`` (which moves at ``ld / 2``)."""
    positions, velocities = _kinematics(state, links, params)
    centres = 0.5 * (positions[..., :-1, :] + positions[..., 1:, :])
    centre_velocities = 0.5 * (velocities[..., :-1, :] + velocities[..., 1:, :])
    state = np.asarray(state, dtype=float)
    e1 = np.stack([-np.sin(state[..., 2]), -np.cos(state[..., 2])], axis=-1)
    centre_velocities[..., 0, :] += 0.5 * state[..., 2 * links + 5, None] * e1
    return centres, centre_velocities


# ---------------------------------------------------------------------------
# Fixed-step integration


def highest_link_frequency(links, tension, params: CableParams | None = None) -> float:
    """``sqrt(12 T / mu) / L`` (rad/s): the zigzag frequency of the lower links under ``tension`` ``T`` (N),
    a link of length ``L = l2 / (links - 1)`` and mass ``mu L`` turning about its centre against the
    couple ``T L sin(angle)`` of its ends. The chain's fastest motion: RK4 is stable for steps up to
    ``2.83 / frequency`` (its stability interval on the imaginary axis, ``2 sqrt 2``), with the largest
    tension in the lower links; docs/model.md gives the step rule measured with it."""
    links = _check_links(links)
    params = params or DEFAULT_PARAMS
    tension = real_number(tension, "tension (N)", above=0.0)
    return math.sqrt(12.0 * tension / params.cable_mass_per_length) * (links - 1) / params.lower_link_length


#: The environment's RK4 step rule (s): ``min(0.05 s, STEP_PER_LINK / (links - 1))``.
STEP_PER_LINK = 0.6


def max_rk4_step(links) -> float:
    """The environment's longest RK4 step (s) for ``links`` links: ``min(0.05 s, 0.6 s / (links - 1))``.

    docs/model.md's rule, ``h <= min(0.05 s, 2.3 / omega_max)``, gave ``0.74 s / (N - 1)`` with the level-flight
    tension at 65 m/s (3.9 kN at the top of the lower cable); 0.6 s keeps ``h omega_max <= 2.83``, RK4's
    stability limit, up to 2.3 times that tension (9 kN: a pull-up, or 120 m/s) and ``h omega_max <= 1.9``
    at the measured one. Two links (and up to 13) keep the two-link model's 0.05 s."""
    links = _check_links(links)
    return min(0.05, STEP_PER_LINK / (links - 1))


@numba.njit(error_model="numpy")
def _forced_derivative(state, time, forcing, p, links, control, wind, rate, out, work):
    control[0], control[1], control[2], wind[0], wind[1], rate[0], rate[1] = forcing(time)
    _compiled_chain_equations(state, control, wind, rate, p, links, out, work)


@numba.njit(error_model="numpy")
def chain_rk4(state, links, p, step, steps, forcing, start_time=0.0):
    """Classical RK4 of the N-link equations: ``steps`` steps of ``step`` s from ``state`` at ``start_time``.

    ``forcing`` is a Numba-compiled function of time returning ``(u1, u2, u3, wx, wy, wrx, wry)``: the
    control, the wind and the wind's push on the aircraft. Returns the ``(steps + 1, 2 links + 6)``
    trajectory. The step this needs grows with the links: see docs/model.md ("The N-link cable").
    """
    dim = 2 * links + 6
    trajectory = np.empty((steps + 1, dim))
    trajectory[0] = state
    work = np.empty(WORK_PER_LINK * links)
    k1, k2, k3, k4, stage = np.empty(dim), np.empty(dim), np.empty(dim), np.empty(dim), np.empty(dim)
    control, wind, rate = np.empty(3), np.empty(2), np.empty(2)
    current = state.copy()
    for index in range(steps):
        t = start_time + index * step
        _forced_derivative(current, t, forcing, p, links, control, wind, rate, k1, work)
        stage[:] = current + 0.5 * step * k1
        _forced_derivative(stage, t + 0.5 * step, forcing, p, links, control, wind, rate, k2, work)
        stage[:] = current + 0.5 * step * k2
        _forced_derivative(stage, t + 0.5 * step, forcing, p, links, control, wind, rate, k3, work)
        stage[:] = current + step * k3
        _forced_derivative(stage, t + step, forcing, p, links, control, wind, rate, k4, work)
        current += step / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        trajectory[index + 1] = current
    return trajectory
