"""The towed two-link cable-body model of ``docs/model.md``, written once.

Everything in the project (the Gymnasium environment, its native vector version,
the pseudospectral optimizer and the LQR tracker) calls the equations of motion
in this file. They are written a single time, in :func:`make_equations`, over
three elementary functions (``sin``, ``cos``, ``sqrt``) and plain arithmetic, and
instantiated for

* ``math`` (one state, plain floats: the fast scalar path),
* NumPy (batches of states, shape ``(n, 10)``),
* CasADi (``SX``/``MX`` symbols, for exact derivatives),
* Numba (a JIT-compiled scalar kernel used by the vector environment),

so the four versions are the same source lines.

Coordinates, SI units: ``q = (x, y, theta1, theta2, l)``, the state is
``(x, y, theta1, theta2, l, xd, yd, theta1d, theta2d, ld)``; ``theta_i`` is the
angle of link ``i`` from the downward vertical, positive when the link trails
behind the aircraft. Controls ``u = (xdd, ydd, ldd)`` are the aircraft's
air-relative accelerations and the reel acceleration.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import numpy as np

from .validation import real_number

STATE_NAMES = ("x", "y", "theta1", "theta2", "l", "xd", "yd", "theta1d", "theta2d", "ld")
CONTROL_NAMES = ("u1", "u2", "u3")
STATE_DIM = 10
CONTROL_DIM = 3
#: Control bounds of the paper's eq. 12 (m/s^2): |xdd| <= 10, |ydd| <= 7.5, |ldd| <= 7.5.
CONTROL_BOUNDS = np.array([10.0, 7.5, 7.5])

#: Non-dimensional scales (docs/model.md): length 1000 m, speed 65 m/s.
LENGTH_SCALE = 1000.0
SPEED_SCALE = 65.0
TIME_SCALE = LENGTH_SCALE / SPEED_SCALE
ACCELERATION_SCALE = SPEED_SCALE**2 / LENGTH_SCALE
#: Scale of each state component, to make it non-dimensional.
STATE_SCALE = np.array(
    [LENGTH_SCALE, LENGTH_SCALE, 1.0, 1.0, LENGTH_SCALE,
     SPEED_SCALE, SPEED_SCALE, 1.0 / TIME_SCALE, 1.0 / TIME_SCALE, SPEED_SCALE]
)

#: The paper's rendezvous scenario: level flight at 65 m/s, 1000 m of cable hanging.
INITIAL_STATE = np.array([0.0, 0.0, 0.0, 0.0, 500.0, 65.0, 0.0, 0.0, 0.0, 0.0])
TARGET_POSITION = np.array([2000.0, -1500.0])
GROUND_HEIGHT = -1500.0

# docs/model.md's operational limits: the environment ends episodes on them and the
# optimizer's default problem constrains them.
MIN_ALTITUDE = 100.0  # m above the ground: the aircraft's floor, and after pulling out
MAX_CLIMB_ACCELERATION = 7.5  # m/s^2, the ydd bound the aircraft pulls out with
CABLE_LENGTH_RANGE = (10.0, 3000.0)  # m, the upper link
SPEED_RANGE = (30.0, 120.0)  # m/s, the aircraft's speed

#: The aircraft's first-order lags to the wind (s), along x and along y (docs/model.md, "The aircraft's
#: response to wind"): it feels the wind as ``d(w_a)/dt = (w - w_a) / tau``. Along the flight path its speed
#: follows the air through drag, ``tau = V (L/D) / (2 g)`` (65 m/s, L/D = 10: 33 s); vertically its plunge
#: follows it through lift, ``tau = 2 (m/S) / (rho V C_L_alpha)`` (204 kg/m^2, 1.23 kg/m^3, 65 m/s, 5 /rad:
#: 1.0 s). ``(0, 0)`` is the paper's instant push, which its experiment keeps.
AIRCRAFT_LAG = (33.0, 1.0)


@dataclasses.dataclass(frozen=True)
class CableParams:
    """Physical parameters (paper Table 1). Every field is validated on construction.

    Buoyancy is neglected; the smoothing ``abs_epsilon`` replaces ``|z|`` by
    ``sqrt(z^2 + eps^2)`` in the drag so that it is differentiable (docs/model.md).
    """

    gravity: float = 9.81
    air_density: float = 1.23
    cable_density: float = 4000.0
    payload_density: float = 1000.0
    cable_diameter: float = 2.5e-3
    payload_diameter: float = 0.75
    lower_link_length: float = 500.0
    cable_drag_coefficient: float = 1.1
    payload_drag_coefficient: float = 0.5
    abs_epsilon: float = 1e-6

    def __post_init__(self) -> None:
        non_negative = {"air_density", "cable_drag_coefficient", "payload_drag_coefficient"}
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.name in non_negative:
                value = real_number(value, f"CableParams.{field.name}", minimum=0.0)
            else:
                value = real_number(value, f"CableParams.{field.name}", above=0.0)
            object.__setattr__(self, field.name, value)

    @property
    def cable_mass_per_length(self) -> float:
        return self.cable_density * math.pi * self.cable_diameter**2 / 4.0

    @property
    def payload_mass(self) -> float:
        return self.payload_density * math.pi * self.payload_diameter**3 / 6.0

    @property
    def payload_area(self) -> float:
        return math.pi * self.payload_diameter**2 / 4.0

    def as_vector(self) -> np.ndarray:
        """The derived constants the equations use, in :data:`PARAM_VECTOR_NAMES` order."""
        return self._vector.copy()

    @functools.cached_property
    def _vector(self) -> np.ndarray:
        return np.array(
            [
                self.gravity,
                self.cable_mass_per_length,
                self.payload_mass,
                self.lower_link_length,
                0.5 * self.air_density * self.cable_drag_coefficient * self.cable_diameter,
                0.5 * self.air_density * self.payload_drag_coefficient * self.payload_area,
                self.abs_epsilon,
            ]
        )


PARAM_VECTOR_NAMES = ("g", "mu", "mp", "l2", "cable_drag_factor", "payload_drag_factor", "eps")
DEFAULT_PARAMS = CableParams()
# Where the payload's mass and the two drag factors sit in the vector: what the physics randomization scales
# (towcable_env.scenario) and what an estimator can identify of it (baselines.estimation).
MASS_INDEX = PARAM_VECTOR_NAMES.index("mp")
DRAG_INDICES = (PARAM_VECTOR_NAMES.index("cable_drag_factor"), PARAM_VECTOR_NAMES.index("payload_drag_factor"))


def scaled_parameter_vector(params: CableParams, payload_mass_scale, drag_scale):
    """``params.as_vector()`` (:data:`PARAM_VECTOR_NAMES`) with the payload mass times
    ``payload_mass_scale`` and both drag factors times ``drag_scale``; CasADi symbols give a CasADi vector."""
    vector = params.as_vector()
    entries = [float(v) for v in vector]
    entries[MASS_INDEX] = vector[MASS_INDEX] * payload_mass_scale
    for index in DRAG_INDICES:
        entries[index] = vector[index] * drag_scale
    if any(type(e).__module__.startswith("casadi") for e in entries):
        import casadi

        return casadi.vertcat(*entries)
    return np.array(entries, dtype=float)


def true_scales(params: CableParams, nominal: CableParams = DEFAULT_PARAMS) -> tuple[float, float]:
    """``(payload_mass_scale, drag_scale)`` of ``params`` against ``nominal``: what the observations can identify
    of the physics randomization (``baselines.estimation``; the drag factors' scale is ``drag_scale *
    air_density_scale`` of the randomization). ``ValueError`` if the two
    drag factors are not scaled alike or anything else differs (no two scales then describe ``params``)."""
    if not isinstance(params, CableParams) or not isinstance(nominal, CableParams):
        raise ValueError(f"params and nominal must be towcable_env.model.CableParams, got {params!r}, {nominal!r}")
    vector, base = params.as_vector(), nominal.as_vector()
    mass, drag = vector[MASS_INDEX] / base[MASS_INDEX], vector[DRAG_INDICES[0]] / base[DRAG_INDICES[0]]
    if not np.allclose(scaled_parameter_vector(nominal, mass, drag), vector, rtol=1e-12, atol=0.0):
        raise ValueError(f"params {params!r} differ from the nominal {nominal!r} by more than a payload-mass "
                         f"scale and one drag-factor scale")
    return float(mass), float(drag)




def make_equations(sin, cos, sqrt):
    """Build the equations of motion over the given elementary functions.

    Returns ``(equations, equations_given_trig)``; the latter takes
    ``sin theta1, cos theta1, sin theta2, cos theta2`` after the state. The first
    takes indexable ``state`` (10), ``control`` (3), ``wind``
    (2), ``wind_rate`` (2) and ``p`` (:data:`PARAM_VECTOR_NAMES`) and returns the 10
    components of the state derivative as a tuple. Kane's equations for the
    generalized speeds ``theta1d, theta2d`` give ``K [theta1dd, theta2dd] = G`` with
    ``K`` symmetric positive definite; it is solved by Cramer's rule so that the
    same lines serve floats, arrays and CasADi symbols.
    """

    def equations(state, control, wind, wind_rate, p):
        return equations_given_trig(
            state, sin(state[2]), cos(state[2]), sin(state[3]), cos(state[3]), control, wind, wind_rate, p
        )

    # The body takes the link angles' sines and cosines ready-made, so that the
    # compiled vector kernel can compute them in a loop of their own and run the
    # rest of the arithmetic in SIMD lanes.
    def equations_given_trig(state, s1, c1, s2, c2, control, wind, wind_rate, p):
        l = state[4]
        xd, yd, theta1d, theta2d, ld = state[5], state[6], state[7], state[8], state[9]
        g, mu, mp, l2, cable_drag, payload_drag, eps = p[0], p[1], p[2], p[3], p[4], p[5], p[6]

        # The aircraft's acceleration: the control plus what the wind gives it (docs/model.md).
        axx = control[0] + wind_rate[0]
        axy = control[1] + wind_rate[1]
        ldd = control[2]

        # Link unit vectors e_i = (-sin, -cos) and normals n_i = (-cos, sin).
        e1x, e1y, n1x, n1y = -s1, -c1, -c1, s1
        e2x, e2y, n2x, n2y = -s2, -c2, -c2, s2
        n1_dot_n2 = n1x * n2x + n1y * n2y
        n1_dot_e2 = n1x * e2x + n1y * e2y
        n2_dot_e1 = n2x * e1x + n2y * e1y

        m1 = mu * l
        m2 = mu * l2
        upper_first_moment = 0.5 * m1 + m2 + mp  # mass moment of everything about A, per l
        lower_first_moment = 0.5 * m2 + mp  # the same for the lower link about B, per l2

        # Air-relative velocities at the upper-link centre, the joint, the lower-link
        # centre and the payload.
        vjx = xd + ld * e1x + l * theta1d * n1x
        vjy = yd + ld * e1y + l * theta1d * n1y
        r1x = xd + ld * e1x + 0.5 * l * theta1d * n1x - wind[0]
        r1y = yd + ld * e1y + 0.5 * l * theta1d * n1y - wind[1]
        r2x = vjx + 0.5 * l2 * theta2d * n2x - wind[0]
        r2y = vjy + 0.5 * l2 * theta2d * n2y - wind[1]
        rpx = vjx + l2 * theta2d * n2x - wind[0]
        rpy = vjy + l2 * theta2d * n2y - wind[1]

        # Quadratic drag on the area each link projects normal to the flow, |z| smoothed.
        normal1 = r1x * n1x + r1y * n1y
        normal2 = r2x * n2x + r2y * n2y
        drag1 = -cable_drag * l * sqrt(normal1 * normal1 + eps * eps)
        drag2 = -cable_drag * l2 * sqrt(normal2 * normal2 + eps * eps)
        dragp = -payload_drag * sqrt(rpx * rpx + rpy * rpy + eps * eps)
        d1x, d1y = drag1 * r1x, drag1 * r1y
        d2x, d2y = drag2 * r2x, drag2 * r2y
        dpx, dpy = dragp * rpx, dragp * rpy

        # Kane's equation for theta1 (divided by l) and theta2 (divided by l2).
        n1_dot_acc = n1x * axx + n1y * axy
        n2_dot_acc = n2x * axx + n2y * axy
        coriolis = 2.0 * ld * theta1d
        k11 = l * (m1 / 3.0 + m2 + mp)
        k12 = l2 * lower_first_moment * n1_dot_n2
        k21 = l * lower_first_moment * n1_dot_n2
        k22 = l2 * (m2 / 3.0 + mp)
        g1 = (
            upper_first_moment * (-g * n1y - n1_dot_acc - coriolis)
            + lower_first_moment * l2 * theta2d * theta2d * n1_dot_e2
            + 0.5 * (d1x * n1x + d1y * n1y)
            + (d2x + dpx) * n1x + (d2y + dpy) * n1y
        )
        g2 = (
            lower_first_moment
            * (-g * n2y - n2_dot_acc - (ldd - l * theta1d * theta1d) * n2_dot_e1 - coriolis * n1_dot_n2)
            + 0.5 * (d2x * n2x + d2y * n2y)
            + dpx * n2x + dpy * n2y
        )
        determinant = k11 * k22 - k12 * k21
        theta1dd = (g1 * k22 - k12 * g2) / determinant
        theta2dd = (k11 * g2 - k21 * g1) / determinant
        return (xd, yd, theta1d, theta2d, ld, axx, axy, theta1dd, theta2dd, ldd)

    return equations, equations_given_trig


equations_math = make_equations(math.sin, math.cos, math.sqrt)[0]
equations_numpy = make_equations(np.sin, np.cos, np.sqrt)[0]


@functools.lru_cache(maxsize=None)
def casadi_equations():
    """:func:`make_equations`' ``equations`` over CasADi's functions: ``(state, control, wind, wind_rate, p)``
    with any of them symbolic, ``p`` a :data:`PARAM_VECTOR_NAMES` vector (symbols too, where an estimator or a
    parametric NLP takes the parameters as unknowns); returns the 10 components as a tuple."""
    import casadi

    return make_equations(casadi.sin, casadi.cos, casadi.sqrt)[0]


def is_casadi(*values: Any) -> bool:
    """Whether any of ``values`` is a CasADi object (``SX``, ``MX``, ``DM``): the symbolic path of the equations."""
    return any(type(v).__module__.startswith("casadi") for v in values)


def state_derivative(state, control, wind=(0.0, 0.0), wind_rate=(0.0, 0.0), params: CableParams | None = None):
    """Time derivative of the 10-state vector (SI units, docs/model.md's order).

    Accepts

    * one state: ``state`` of shape ``(10,)``, ``control`` ``(3,)``, ``wind`` and
      ``wind_rate`` ``(2,)``; returns shape ``(10,)``;
    * a batch: ``state`` ``(n, 10)``, ``control`` ``(n, 3)`` (or ``(3,)``), ``wind``
      and ``wind_rate`` ``(n, 2)`` (or ``(2,)``); returns ``(n, 10)``;
    * CasADi ``SX``/``MX`` (any argument symbolic): returns a ``10 x 1`` column.

    ``control = (xdd, ydd, ldd)`` is the air-relative aircraft acceleration and the
    reel acceleration; ``wind`` the uniform wind and ``wind_rate`` the acceleration it
    gives the aircraft, ``d(w_a)/dt`` of docs/model.md's lagged response (the wind's own
    time derivative when the aircraft follows it instantly).
    """
    p = (params or DEFAULT_PARAMS).as_vector()
    if is_casadi(state, control, wind, wind_rate):
        import casadi

        result = casadi_equations()(state, control, wind, wind_rate, p)
        return casadi.vertcat(*result)

    state, control, wind, wind_rate = derivative_inputs(state, control, wind, wind_rate, STATE_DIM)
    if state.ndim == 1:
        return np.array(equations_math(state.tolist(), control.tolist(), wind.tolist(), wind_rate.tolist(), p.tolist()))
    result = equations_numpy(state.T, control.T, wind.T, wind_rate.T, p)
    return np.stack(np.broadcast_arrays(*result), axis=-1)


def derivative_inputs(state, control, wind, wind_rate, state_dim: int) -> tuple[np.ndarray, ...]:
    """A state derivative's NumPy arguments, checked: ``state`` ``(state_dim,)`` or ``(n, state_dim)``, the others
    ``(size,)`` or the state's batch (broadcast); ``ValueError`` naming a wrong shape."""
    state = as_float_array(state, "state", state_dim)
    batch = state.shape[:-1]
    return (state, as_float_array(control, "control", CONTROL_DIM, batch), as_float_array(wind, "wind", 2, batch),
            as_float_array(wind_rate, "wind_rate", 2, batch))


def as_float_array(value, name: str, size: int, batch: tuple[int, ...] | None = None) -> np.ndarray:
    """``value`` as a float array of shape ``(size,)`` or ``(n, size)`` (``batch`` None), or of ``(size,)`` broadcast
    to / equal to ``(*batch, size)``; ``ValueError`` naming ``name`` and the allowed shapes otherwise."""
    array = np.asarray(value, dtype=float)
    if batch is None:
        if array.ndim not in (1, 2) or array.shape[-1] != size:
            raise ValueError(f"{name} must have shape ({size},) or (n, {size}), got {array.shape}")
        return array
    if array.shape not in ((size,), (*batch, size)):
        allowed = f"({size},)" + (f" or {(*batch, size)}" if batch else "")
        raise ValueError(f"{name} must have shape {allowed}, got {array.shape}")
    if batch and array.ndim == 1:
        array = np.broadcast_to(array, (*batch, size))
    return array


# ---------------------------------------------------------------------------
# Kinematics everybody needs.

def _make_tip_kinematics(sin, cos):
    """Tip (payload) position and velocity over the given ``sin``/``cos``, like the equations."""

    def tip_kinematics(state, lower_link_length):
        x, y, theta1, theta2, l = state[0], state[1], state[2], state[3], state[4]
        xd, yd, theta1d, theta2d, ld = state[5], state[6], state[7], state[8], state[9]
        s1, c1, s2, c2 = sin(theta1), cos(theta1), sin(theta2), cos(theta2)
        # C = A + l e1 + l2 e2, e_i = (-sin, -cos); its rate adds ld e1 + l theta1d n1 + l2 theta2d n2.
        tip_x = x - l * s1 - lower_link_length * s2
        tip_y = y - l * c1 - lower_link_length * c2
        tip_vx = xd - ld * s1 - l * theta1d * c1 - lower_link_length * theta2d * c2
        tip_vy = yd - ld * c1 + l * theta1d * s1 + lower_link_length * theta2d * s2
        return tip_x, tip_y, tip_vx, tip_vy

    return tip_kinematics


tip_kinematics_math = _make_tip_kinematics(math.sin, math.cos)
_tip_kinematics_numpy = _make_tip_kinematics(np.sin, np.cos)


def tip_kinematics_casadi(state, lower_link_length: float):
    """Tip position and velocity ``(x, y, vx, vy)`` of CasADi states, for the optimizer.

    ``state`` is ``10 x k`` (a column per state; rows are components);
    ``lower_link_length`` in the state's length unit (the formula is homogeneous
    in length, so non-dimensional states with ``l2 / 1000`` give the
    non-dimensional tip).
    """
    import casadi

    rows = [state[i, :] for i in range(STATE_DIM)]
    return _make_tip_kinematics(casadi.sin, casadi.cos)(rows, lower_link_length)


def link_vectors(theta):
    """Unit vector along a link, ``e = (-sin theta, -cos theta)``, and its normal ``n``."""
    theta = np.asarray(theta, dtype=float)
    e = np.stack([-np.sin(theta), -np.cos(theta)], axis=-1)
    n = np.stack([-np.cos(theta), np.sin(theta)], axis=-1)
    return e, n


def tip_position(state, params: CableParams | None = None) -> np.ndarray:
    """Payload position ``C = A + l e1 + l2 e2`` (m); ``state`` of shape ``(..., 10)``."""
    state = np.asarray(state, dtype=float)
    kinematics = _tip_kinematics_numpy(np.moveaxis(state, -1, 0), (params or DEFAULT_PARAMS).lower_link_length)
    return np.stack(kinematics[:2], axis=-1)


def tip_velocity(state, params: CableParams | None = None) -> np.ndarray:
    """Payload velocity (m/s); ``state`` of shape ``(..., 10)``."""
    state = np.asarray(state, dtype=float)
    kinematics = _tip_kinematics_numpy(np.moveaxis(state, -1, 0), (params or DEFAULT_PARAMS).lower_link_length)
    return np.stack(kinematics[2:], axis=-1)


def joint_position(state) -> np.ndarray:
    """Joint ``B = A + l e1`` between the links (m)."""
    state = np.asarray(state, dtype=float)
    e1, _ = link_vectors(state[..., 2])
    return state[..., 0:2] + state[..., 4:5] * e1


def joint_velocity(state) -> np.ndarray:
    state = np.asarray(state, dtype=float)
    e1, n1 = link_vectors(state[..., 2])
    return state[..., 5:7] + state[..., 9:10] * e1 + state[..., 4:5] * state[..., 7:8] * n1


def link_centre_positions(state, params: CableParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Centres of the upper and the lower link (m)."""
    params = params or DEFAULT_PARAMS
    state = np.asarray(state, dtype=float)
    e1, _ = link_vectors(state[..., 2])
    e2, _ = link_vectors(state[..., 3])
    return state[..., 0:2] + 0.5 * state[..., 4:5] * e1, joint_position(state) + 0.5 * params.lower_link_length * e2


def link_centre_velocities(state, params: CableParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Velocities of the material points at the link centres (m/s)."""
    params = params or DEFAULT_PARAMS
    state = np.asarray(state, dtype=float)
    e1, n1 = link_vectors(state[..., 2])
    _, n2 = link_vectors(state[..., 3])
    upper = state[..., 5:7] + state[..., 9:10] * e1 + 0.5 * state[..., 4:5] * state[..., 7:8] * n1
    lower = joint_velocity(state) + 0.5 * params.lower_link_length * state[..., 8:9] * n2
    return upper, lower


def pull_out_margin(state, ground_height: float = GROUND_HEIGHT, max_climb_acceleration: float = MAX_CLIMB_ACCELERATION):
    """Aircraft altitude above ground minus its stopping distance when descending (m).

    docs/model.md's operational constraint asks this to stay at least 100 m: with
    ``ydd`` limited to ``max_climb_acceleration`` the aircraft can still pull out.
    """
    state = np.asarray(state, dtype=float)
    altitude = state[..., 1] - ground_height
    descent_rate = np.minimum(state[..., 6], 0.0)
    return altitude - descent_rate**2 / (2.0 * max_climb_acceleration)


def to_nondimensional(state) -> np.ndarray:
    """SI state to docs/model.md's non-dimensional state (lengths / 1000 m, speeds / 65 m/s)."""
    return np.asarray(state, dtype=float) / STATE_SCALE


def to_si(nondimensional_state) -> np.ndarray:
    """Inverse of :func:`to_nondimensional`."""
    return np.asarray(nondimensional_state, dtype=float) * STATE_SCALE
