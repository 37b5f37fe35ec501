"""The rendezvous NLP: LGL collocation on one or several mesh segments, as it reads on paper.

States and controls at the LGL nodes of each segment, the dynamics collocated with
each segment's differentiation matrix, the states continuous across segment edges,
the cost by LGL quadrature, a free final time. Everything is non-dimensional
(docs/model.md's scales: length 1000 m, speed 65 m/s, time L/V0, acceleration
V0^2/L), so that every unknown is of order one.

One segment without wind is the paper's transcription. A known wind (a
:class:`towcable_env.gusts.GustSchedule`) is not smooth at a gust's onset and end:
one global polynomial cannot follow it, so the mesh is split at those edges and the
wind enters each segment as the smooth sum of the gusts active there
(:func:`towcable_env.gusts.gust_shape`, the environment's own formula, here on CasADi
symbols). The last segment ends at the free final time; the wind at its nodes
depends on it.

A *parametric* NLP (``parametric=True``, what an adaptive receding-horizon controller
re-solves) takes :data:`PARAMETER_NAMES` as CasADi parameters instead of constants: the
payload-mass and drag-factor scales an estimator identifies, the wind it estimates now
(held over the horizon: a random walk's prediction) with the aircraft's lagged wind, which
relaxes towards it, ``w_a(s) = w - (w - w_a(0)) exp(-s / tau)``, so the aircraft is pushed
by ``(w - w_a(0)) exp(-s / tau) / tau`` (docs/model.md's lag, solved exactly), and the
target. Its ``terminal="penalty"`` ends the flight with a weighted penalty on the tip's
distance from the target and on the final rates instead of hard terminal conditions,
the paper's "final state penalty term in the cost function", so that a re-solve from a
state the wind has pushed stays feasible.

The equations of motion are :func:`towcable_env.model.state_derivative` (or, with
parameters as symbols, :func:`towcable_env.model.casadi_equations`), called once on
CasADi symbols; nothing here restates them.
"""
from __future__ import annotations

import dataclasses
import math
import types

import casadi
import numpy as np

from baselines import lgl
from baselines.known_wind import KnownWind
from towcable_env import model
from towcable_env.gusts import GUST_SHAPES, GustSchedule, gust_response, gust_response_after, lagged_push
from towcable_env.jit import with_callees

__all__ = ["nondimensional_dynamics", "parametric_dynamics", "WindLayout", "Transcription", "transcribe",
           "CONSTRAINT_SETS", "TOUCHDOWNS", "TERMINALS", "PARAMETER_NAMES", "DEFAULT_TERMINAL_WEIGHTS"]

CONSTRAINT_SETS = ("operational", "paper")
#: How a plan's terminal conditions are imposed: as constraints, or as a weighted penalty (parametric NLPs).
TERMINALS = ("hard", "penalty")
#: A parametric NLP's parameters, in order (wind in units of 65 m/s, target in units of 1000 m).
PARAMETER_NAMES = ("payload_mass_scale", "drag_scale", "wind_x", "wind_y", "aircraft_wind_x", "aircraft_wind_y",
                   "target_x", "target_y")
#: ``terminal="penalty"``'s weights (non-dimensional): on the tip's squared distance from the target (units of
#: 1000 m: a 1 m miss costs 1e-6 times the weight, 0.01 here, against J ~ 3) and on the final link and reel
#: rates squared.
DEFAULT_TERMINAL_WEIGHTS = (1e4, 10.0)
#: How the flight ends: the paper's (tip on the target, link and reel rates zero: the tip
#: crosses the ground at the aircraft's speed) or a delivery (tip on the target, its
#: ground-frame speed bounded, the rates free).
TOUCHDOWNS = ("fly-through", "soft")
# A soft touchdown frees the link and reel rates, and the optimizer then uses the fast
# short-upper-link and hanging-start dynamics: on one segment to t_f (N = 90) the
# re-integration missed by 26-75 % of a state's range (the whip fell between nodes);
# with the free segment split at these fractions of its duration (at least
# MIN_SEGMENT_NODES each) it agrees to 0.0014 % (5 m/s), the first parts short for the
# hanging cable's start, the last for the touchdown.
SOFT_FREE_FRACTIONS = (0.05, 0.075) + (0.125,) * 6 + (0.095, 0.03)


def free_fractions(touchdown: str) -> tuple:
    """How the segment that ends at the free final time is split (fractions of its duration)."""
    if touchdown not in TOUCHDOWNS:
        raise ValueError(f"touchdown must be one of {TOUCHDOWNS}, got {touchdown!r}")
    return SOFT_FREE_FRACTIONS if touchdown == "soft" else (1.0,)

# docs/model.md's operational constraints (SI), defined with the model.
MIN_ALTITUDE = model.MIN_ALTITUDE
PULL_OUT_ACCELERATION = model.MAX_CLIMB_ACCELERATION
CABLE_LENGTH_RANGE = model.CABLE_LENGTH_RANGE
SPEED_RANGE = model.SPEED_RANGE
# Not constraints of the problem but the box the search happens in: the time to go,
# and (paper problem) an upper link of at least 1 m, where the model is defined at all.
FINAL_TIME_RANGE = (0.1, 300.0)  # s (a receding-horizon plan may have little time to go)
MIN_CABLE_LENGTH_PAPER = 1.0  # m
# The last segment of a segmented mesh lasts at least this long (s): it holds nodes.
MIN_LAST_SEGMENT = 0.05
# A wind-split mesh starts with a segment this long (s), see WindLayout.of.
INITIAL_LAYER = 2.5

# The gusts and the aircraft's response to them, as towcable_env.gusts writes them, on CasADi symbols
# (their `math.` calls redirected).
_casadi_math = types.SimpleNamespace(sin=casadi.sin, cos=casadi.cos, exp=casadi.exp, pi=math.pi)
_gust_response_casadi = with_callees(gust_response, math=_casadi_math,
                                     lagged_push=with_callees(lagged_push, math=_casadi_math))
_gust_response_after_casadi = with_callees(gust_response_after, math=_casadi_math)


def nondimensional_dynamics(params: model.CableParams, wind: bool = False) -> casadi.Function:
    """``f_nd(x_nd, u_nd[, w_nd, wd_nd]) = f(x_nd S, u_nd a[, w_nd V, wd_nd a]) T / S``: docs/model.md's dynamics in its units.

    Without ``wind`` the function takes ``(x, u)``; with it also the wind (in units of
    65 m/s) and its rate (in units of V0^2/L).
    """
    x = casadi.SX.sym("x", model.STATE_DIM)
    u = casadi.SX.sym("u", model.CONTROL_DIM)
    scale = model.STATE_SCALE
    if not wind:
        f = model.state_derivative(x * scale, u * model.ACCELERATION_SCALE, params=params)
        return casadi.Function("f_nd", [x, u], [f * model.TIME_SCALE / scale], ["x", "u"], ["f"])
    w = casadi.SX.sym("w", 2)
    wd = casadi.SX.sym("wd", 2)
    f = model.state_derivative(x * scale, u * model.ACCELERATION_SCALE, w * model.SPEED_SCALE,
                               wd * model.ACCELERATION_SCALE, params=params)
    return casadi.Function("f_nd_wind", [x, u, w, wd], [f * model.TIME_SCALE / scale], ["x", "u", "w", "wd"], ["f"])


def parametric_dynamics(params: model.CableParams) -> casadi.Function:
    """``f_nd(x_nd, u_nd, w_nd, wd_nd, scales)``: :func:`nondimensional_dynamics` with the wind, the payload
    mass and both drag factors of ``params`` multiplied by ``scales = (payload_mass_scale, drag_scale)``
    (symbols: what an estimator identifies, :mod:`baselines.estimation`)."""
    x = casadi.SX.sym("x", model.STATE_DIM)
    u = casadi.SX.sym("u", model.CONTROL_DIM)
    w = casadi.SX.sym("w", 2)
    wd = casadi.SX.sym("wd", 2)
    scales = casadi.SX.sym("scales", 2)
    p = model.scaled_parameter_vector(params, scales[0], scales[1])
    scale = model.STATE_SCALE
    f = casadi.vertcat(*model.casadi_equations()(
        casadi.vertcat(*[x[i] * scale[i] for i in range(model.STATE_DIM)]), u * model.ACCELERATION_SCALE,
        w * model.SPEED_SCALE, wd * model.ACCELERATION_SCALE, p))
    return casadi.Function("f_nd_parametric", [x, u, w, wd, scales], [f * model.TIME_SCALE / scale],
                           ["x", "u", "w", "wd", "scales"], ["f"])


def tip_nd(state, lower_link):
    """Tip position (2 x k) of non-dimensional states (10 x k), from the model's kinematics."""
    return casadi.vertcat(*model.tip_kinematics_casadi(state, lower_link)[:2])


@dataclasses.dataclass(frozen=True)
class WindLayout:
    """Where a known wind splits the mesh, from ``initial_time`` (s, absolute).

    ``edges``: the gust onsets and ends strictly after ``initial_time`` and before the
    expected final time, and ``initial_time + INITIAL_LAYER`` (absolute, ascending); segment ``k`` runs from edge ``k-1``
    (or ``initial_time``) to edge ``k`` (or the free final time). ``active[k]``: the
    gust rows ``(Wx, Wy, onset, duration, shape code, ended)`` acting throughout segment ``k``:
    blowing (``ended`` 0) or, with an aircraft lag, ended but still accelerating the
    aircraft while its lagged wind relaxes (``ended`` 1). ``aircraft_lag``: the wind's.
    ``turbulence``: a :class:`baselines.known_wind.KnownWind` whose realization every segment
    adds (None: gusts only); its mesh also has an edge every ``segment_spacing`` s from
    ``initial_time``, less those within a quarter spacing of a gust's edge.
    """

    initial_time: float
    edges: tuple
    active: tuple
    aircraft_lag: tuple = (0.0, 0.0)
    turbulence: KnownWind | None = None

    @classmethod
    def of(cls, wind: GustSchedule | KnownWind, initial_time: float, final_time: float) -> "WindLayout":
        """The layout of ``wind`` (gusts, or gusts and turbulence) over ``(initial_time, final_time)``."""
        margin = 1e-6
        turbulent = wind if isinstance(wind, KnownWind) and wind.turbulence is not None else None
        if isinstance(wind, KnownWind):
            wind = wind.gusts
        candidates = {edge for gust in wind.gusts for edge in (gust.onset, gust.onset + gust.duration)}
        if turbulent is not None:
            spacing = turbulent.segment_spacing
            regular = initial_time + spacing * np.arange(1, int((final_time - initial_time) / spacing) + 2)
            candidates |= {float(edge) for edge in regular
                           if not any(abs(edge - gust_edge) < 0.25 * spacing for gust_edge in candidates)}
        # The hanging cable's fast start needs nodes of its own (one global mesh clusters
        # them there by itself): an edge INITIAL_LAYER after the start, unless a gust's is near.
        if not any(abs(edge - initial_time - INITIAL_LAYER) < 1.0 for edge in candidates):
            candidates.add(initial_time + INITIAL_LAYER)
        edges = sorted(edge for edge in candidates if initial_time + margin < edge < final_time - MIN_LAST_SEGMENT)
        bounds = [initial_time, *edges, max(final_time, (edges[-1] if edges else initial_time) + 1.0)]
        lagged = any(lag > 0.0 for lag in wind.aircraft_lag)
        active = []
        for start, end in zip(bounds[:-1], bounds[1:]):
            middle = 0.5 * (start + end)
            active.append(tuple(
                (*gust.amplitude, gust.onset, gust.duration, GUST_SHAPES.index(gust.shape),
                 int(middle > gust.onset + gust.duration))
                for gust in wind.gusts
                if gust.onset <= middle and (lagged or middle <= gust.onset + gust.duration)))
        return cls(float(initial_time), tuple(float(e) for e in edges), tuple(active), tuple(wind.aircraft_lag),
                   turbulent)

    def matches(self, wind: GustSchedule | KnownWind, final_time: float) -> bool:
        """Whether ``final_time`` leaves the same edges inside the horizon (else re-split and re-solve)."""
        return self == WindLayout.of(wind, self.initial_time, final_time)


def _segment_wind(times, rows, aircraft_lag, turbulence=None):
    """Wind (2 x k, units of 65 m/s) and the acceleration it gives the aircraft (2 x k, units of V0^2/L)
    at SI ``times`` (1 x k), the gust ``rows`` of a :class:`WindLayout` segment, plus the ``turbulence``
    of its :class:`~baselines.known_wind.KnownWind` (None: none): constants from the exact realization
    at a fixed segment's nodes (numbers), its interpolant at the free segment's (symbols)."""
    wind = [casadi.DM.zeros(1, times.shape[1]) for _ in range(2)]
    push = [casadi.DM.zeros(1, times.shape[1]) for _ in range(2)]
    for wx, wy, onset, duration, code, ended in rows:
        if ended:
            for axis, amplitude in enumerate((wx, wy)):
                push[axis] = push[axis] + amplitude * _gust_response_after_casadi(
                    int(code), times - onset, duration, aircraft_lag[axis])
            continue
        value, *pushes = _gust_response_casadi(int(code), times - onset, duration, *aircraft_lag)
        wind = [wind[0] + wx * value, wind[1] + wy * value]
        push = [push[0] + wx * pushes[0], push[1] + wy * pushes[1]]
    if turbulence is not None:
        air = turbulence.segment_turbulence(times)  # (u, w, a_u, a_w) x k, SI
        wind = [wind[0] + air[0, :], wind[1] + air[1, :]]
        push = [push[0] + air[2, :], push[1] + air[3, :]]
    return (casadi.vertcat(*wind) / model.SPEED_SCALE, casadi.vertcat(*push) / model.ACCELERATION_SCALE)


def _held_wind(times, wind, aircraft_wind, aircraft_lag):
    """A held wind (2 x 1, units of 65 m/s) and the push it gives the aircraft (2 x k, units of V0^2/L) at
    ``times`` (1 x k, s after now), its lagged wind ``aircraft_wind`` now relaxing towards it (lag 0: none)."""
    push = []
    for axis, lag in enumerate(aircraft_lag):
        if lag > 0.0:
            gap = (wind[axis] - aircraft_wind[axis]) * model.SPEED_SCALE  # m/s
            push.append(gap / lag * casadi.exp(-times / lag) / model.ACCELERATION_SCALE)
        else:
            push.append(casadi.MX.zeros(1, times.shape[1]))
    return wind, casadi.vertcat(*push)


@dataclasses.dataclass
class Transcription:
    """One NLP: its mesh, its solver; initial state and target enter only as bounds.

    ``segment_node_counts`` (N_k, each segment N_k + 1 LGL nodes, the edges' nodes
    duplicated), ``nodes`` and ``weights`` (every segment's LGL points on [-1, 1] and
    quadrature weights, concatenated), ``fixed_durations`` (s, every segment but the
    last), ``wind`` (a :class:`WindLayout` or None). The unknowns ``z`` are the
    non-dimensional states (10 per node), controls (3 per node) and the time to go.
    ``parametric``: the NLP takes :data:`PARAMETER_NAMES` (:meth:`parameters` makes the vector), its
    aircraft pushed through ``aircraft_lag``; ``terminal``: one of :data:`TERMINALS`.
    """

    segment_node_counts: tuple
    nodes: np.ndarray
    weights: np.ndarray
    fixed_durations: tuple
    solver: casadi.Function
    constraints: str
    params: model.CableParams
    wind: WindLayout | None = None
    touchdown: str = "fly-through"
    parametric: bool = False
    terminal: str = "hard"
    aircraft_lag: tuple = (0.0, 0.0)

    def parameters(self, target, payload_mass_scale: float = 1.0, drag_scale: float = 1.0, wind=(0.0, 0.0),
                   aircraft_wind=(0.0, 0.0)) -> np.ndarray:
        """The parameter vector (:data:`PARAMETER_NAMES`) of a parametric NLP, from SI values: the scales, the
        wind and the aircraft's lagged wind now (m/s), the target (m)."""
        if not self.parametric:
            raise ValueError("this NLP is not parametric (transcribe(..., parametric=True))")
        values = np.array([payload_mass_scale, drag_scale, *np.asarray(wind, dtype=float) / model.SPEED_SCALE,
                           *np.asarray(aircraft_wind, dtype=float) / model.SPEED_SCALE,
                           *np.asarray(target, dtype=float) / model.LENGTH_SCALE], dtype=float)
        if values.shape != (len(PARAMETER_NAMES),) or not np.all(np.isfinite(values)):
            raise ValueError(f"parameters must be finite: scales, wind (2), aircraft_wind (2), target (2); got "
                             f"{dict(zip(PARAMETER_NAMES, values))}")
        if values[0] <= 0.0 or values[1] <= 0.0:
            raise ValueError(f"payload_mass_scale and drag_scale must be > 0, got {values[0]!r}, {values[1]!r}")
        return values

    @property
    def node_count(self) -> int:
        """N of a one-segment mesh (the total node count minus one)."""
        return self.n - 1

    @property
    def n(self) -> int:
        return int(sum(self.segment_node_counts) + len(self.segment_node_counts))

    @property
    def segment_starts(self) -> np.ndarray:
        return np.cumsum([0, *(count + 1 for count in self.segment_node_counts[:-1])])

    def pack(self, states_nd, controls_nd, duration_nd) -> np.ndarray:
        return np.concatenate([np.ravel(states_nd), np.ravel(controls_nd), [duration_nd]])

    def unpack(self, z):
        z = np.asarray(z, dtype=float).ravel()
        n = self.n
        return z[: 10 * n].reshape(n, 10), z[10 * n : 13 * n].reshape(n, 3), float(z[-1])

    @property
    def free_fractions(self) -> tuple:
        return free_fractions(self.touchdown)

    def segment_durations(self, duration: float) -> np.ndarray:
        """Every segment's duration (s) for a time to go of ``duration`` (s)."""
        free = duration - sum(self.fixed_durations)
        return np.array([*self.fixed_durations, *(fraction * free for fraction in self.free_fractions)])

    def local_times(self, duration: float) -> np.ndarray:
        """Every node's time (s) after the initial time, for a time to go of ``duration`` (s)."""
        times, start = [], 0.0
        for k, length in enumerate(self.segment_durations(duration)):
            nodes = self.nodes[self.segment_starts[k]: self.segment_starts[k] + self.segment_node_counts[k] + 1]
            times.append(start + (nodes + 1.0) * length / 2.0)
            start += length
        return np.concatenate(times)

    def bounds(self, initial_state, target, safety_margin: float = 0.0,
               max_touchdown_speed: float | None = None) -> dict:
        """``lbx, ubx, lbg, ubg`` (non-dimensional) for this initial state and target.

        ``safety_margin`` (m) raises the aircraft's altitude and pull-out floors;
        ``max_touchdown_speed`` (m/s) bounds the tip's speed at t_f (``touchdown="soft"`` only).
        """
        if (self.touchdown == "soft") != (max_touchdown_speed is not None):
            raise ValueError(f"max_touchdown_speed goes with touchdown='soft' (this NLP's: {self.touchdown!r}), "
                             f"got {max_touchdown_speed!r}")
        floor = model.GROUND_HEIGHT + MIN_ALTITUDE + safety_margin
        n, L = self.n, model.LENGTH_SCALE
        state_lower = np.full((n, 10), -np.inf)
        state_upper = np.full((n, 10), np.inf)
        state_lower[0] = state_upper[0] = np.asarray(initial_state, dtype=float) / model.STATE_SCALE
        if self.touchdown == "fly-through" and self.terminal == "hard":
            state_lower[-1, 7:] = state_upper[-1, 7:] = 0.0  # theta1d = theta2d = ld = 0 at t_f
        if self.constraints == "operational":
            state_lower[1:, 1] = floor / L
            state_lower[1:, 4], state_upper[1:, 4] = np.array(CABLE_LENGTH_RANGE) / L
        else:
            state_lower[1:, 4] = MIN_CABLE_LENGTH_PAPER / L
        control_bound = np.tile(model.CONTROL_BOUNDS / model.ACCELERATION_SCALE, (n, 1))
        shortest = max(FINAL_TIME_RANGE[0], sum(self.fixed_durations) + MIN_LAST_SEGMENT)
        time_range = np.array([shortest, FINAL_TIME_RANGE[1]]) / model.TIME_SCALE
        lbx = self.pack(state_lower, -control_bound, time_range[0])
        ubx = self.pack(state_upper, control_bound, time_range[1])

        tip_target = np.asarray(target, dtype=float) / L
        continuity = np.zeros(10 * (len(self.segment_node_counts) - 1))
        # A penalty ending puts the tip on the ground (its height, as a constraint) and the rest in the cost.
        end = tip_target if self.terminal == "hard" else tip_target[1:]
        lbg = [np.zeros(10 * n), continuity, end]
        ubg = [np.zeros(10 * n), continuity, end]
        if self.touchdown == "soft":  # |v_tip(t_f)|^2 <= v_max^2
            lbg.append(np.zeros(1))
            ubg.append(np.array([(max_touchdown_speed / model.SPEED_SCALE) ** 2]))
        if self.constraints == "operational":
            ground = model.GROUND_HEIGHT / L
            lbg += [np.full(n - 2, ground), np.full(n - 1, (SPEED_RANGE[0] / model.SPEED_SCALE) ** 2),
                    np.full(n - 1, floor / L)]
            ubg += [np.full(n - 2, np.inf), np.full(n - 1, (SPEED_RANGE[1] / model.SPEED_SCALE) ** 2),
                    np.full(n - 1, np.inf)]
        return {"lbx": lbx, "ubx": ubx, "lbg": np.concatenate(lbg), "ubg": np.concatenate(ubg)}

    def costs(self, controls_nd, duration_nd) -> tuple[float, float]:
        """Time term ``(t_f - t_0) / (L/V0)`` and effort term ``1/2 int |u_nd|^2 dt_nd`` by LGL quadrature."""
        lengths = self.segment_durations(duration_nd * model.TIME_SCALE) / model.TIME_SCALE
        effort = 0.0
        for k, length in enumerate(lengths):
            columns = slice(self.segment_starts[k], self.segment_starts[k] + self.segment_node_counts[k] + 1)
            effort += 0.5 * (length / 2.0) * float(self.weights[columns] @ np.sum(np.square(controls_nd[columns]), axis=1))
        return duration_nd, effort


def transcribe(segment_node_counts, constraints: str, params: model.CableParams, ipopt_options: dict,
               wind: WindLayout | None = None, touchdown: str = "fly-through", *, parametric: bool = False,
               terminal: str = "hard", aircraft_lag=(0.0, 0.0),
               terminal_weights=DEFAULT_TERMINAL_WEIGHTS) -> Transcription:
    """Write the rendezvous NLP on LGL segments of ``segment_node_counts`` (one count per segment).

    ``wind``: the layout of a known wind (its edges fix every segment but the free one,
    which ends at t_f); None: no wind. ``touchdown``: one of :data:`TOUCHDOWNS`; the free
    segment is split at :func:`free_fractions` of its duration. ``parametric``: the scales, the
    wind now and the target as parameters (the module's docstring), the aircraft's lags
    ``aircraft_lag`` (s, x and y; 0: no push from a held wind); ``terminal``: one of :data:`TERMINALS`
    (``"penalty"``: parametric, fly-through only, ``terminal_weights`` on the tip's squared miss and the
    final rates squared).
    """
    if terminal not in TERMINALS:
        raise ValueError(f"terminal must be one of {TERMINALS}, got {terminal!r}")
    if parametric and wind is not None:
        raise ValueError("a parametric NLP holds its wind as parameters: give no known wind (wind=None)")
    if terminal == "penalty" and (not parametric or touchdown != "fly-through"):
        raise ValueError(f"terminal='penalty' is for a parametric fly-through NLP, got parametric={parametric!r}, "
                         f"touchdown={touchdown!r}")
    lags = tuple(float(lag) for lag in aircraft_lag)
    if len(lags) != 2 or any(not math.isfinite(lag) or lag < 0.0 for lag in lags):
        raise ValueError(f"aircraft_lag must be two lags >= 0 (s), got {aircraft_lag!r}")
    weights_terminal = tuple(float(w) for w in terminal_weights)
    if len(weights_terminal) != 2 or any(not math.isfinite(w) or w <= 0.0 for w in weights_terminal):
        raise ValueError(f"terminal_weights must be two weights > 0, got {terminal_weights!r}")
    counts = tuple(int(c) for c in segment_node_counts)
    fractions = free_fractions(touchdown)
    edge_count = 0 if wind is None else len(wind.edges)
    if len(counts) != edge_count + len(fractions):
        raise ValueError(f"{edge_count} wind edges and a free segment in {len(fractions)} parts need "
                         f"{edge_count + len(fractions)} segments, got node counts {counts}")
    L, V, T = model.LENGTH_SCALE, model.SPEED_SCALE, model.TIME_SCALE
    lower_link = params.lower_link_length / L
    sizes = [c + 1 for c in counts]
    n = sum(sizes)
    meshes = [lgl.nodes_and_weights(c) for c in counts]
    start_time = 0.0 if wind is None else wind.initial_time
    bounds = [start_time, *([] if wind is None else wind.edges)]
    fixed_durations = tuple(b - a for a, b in zip(bounds[:-1], bounds[1:]))  # s

    # Variables: non-dimensional states (10 x n) and controls (3 x n) at the nodes, the time to go.
    z = casadi.MX.sym("z", 13 * n + 1)
    X = casadi.reshape(z[: 10 * n], 10, n)
    U = casadi.reshape(z[10 * n : 13 * n], 3, n)
    t_f = z[-1]
    P = casadi.MX.sym("p", len(PARAMETER_NAMES) if parametric else 0)

    # Dynamics, collocated at every node of every segment: D X = (h / 2) f(X, U, wind),
    # i.e. X D^T in CasADi's column-per-node layout; f is mapped over the nodes.
    derivatives, dynamics, continuity, efforts = [], [], [], []
    column = 0
    f_plain = nondimensional_dynamics(params)
    f_wind = nondimensional_dynamics(params, wind=True) if wind is not None else None
    f_parametric = parametric_dynamics(params) if parametric else None
    # Each segment's start (SI) and length (non-dimensional): the fixed ones between the wind's
    # edges, then the parts of the free one, which ends at t_f.
    free = t_f - sum(fixed_durations) / T
    starts, lengths = list(bounds[:len(fixed_durations)]), [d / T for d in fixed_durations]
    for j, fraction in enumerate(fractions):
        starts.append(bounds[-1] + sum(fractions[:j]) * free * T)
        lengths.append(fraction * free)
    for k, ((nodes, weights), size) in enumerate(zip(meshes, sizes)):
        Xk, Uk = X[:, column: column + size], U[:, column: column + size]
        last = k == len(sizes) - 1
        h = lengths[k]
        derivatives.append(casadi.vec(casadi.mtimes(Xk, lgl.differentiation_matrix(nodes).T)))
        if parametric:
            times = starts[k] + (casadi.DM(nodes).T + 1.0) * (h * T) / 2.0  # s after the initial time, 1 x size
            w, wd = _held_wind(times, P[2:4], P[4:6], lags)
            dynamics.append(casadi.vec(h / 2 * f_parametric.map(size)(Xk, Uk, casadi.repmat(w, 1, size), wd,
                                                                      casadi.repmat(P[0:2], 1, size))))
        elif wind is None:
            dynamics.append(casadi.vec(h / 2 * f_plain.map(size)(Xk, Uk)))
        else:
            times = starts[k] + (casadi.DM(nodes).T + 1.0) * (h * T) / 2.0  # SI, 1 x size
            w, wd = _segment_wind(times, wind.active[min(k, len(wind.active) - 1)], wind.aircraft_lag,
                                  wind.turbulence)
            dynamics.append(casadi.vec(h / 2 * f_wind.map(size)(Xk, Uk, w, wd)))
        if not last:
            continuity.append(Xk[:, -1] - X[:, column + size])
        efforts.append(0.5 * (h / 2) * casadi.dot(casadi.sum1(Uk**2).T, casadi.DM(weights)))
        column += size
    derivative_at_nodes = casadi.vertcat(*derivatives)
    dynamics_at_nodes = casadi.vertcat(*dynamics)

    # Boundary conditions: X[:, 0] and the final rates are fixed by bounds; the tip
    # at t_f is on the target.
    tip_end = tip_nd(X[:, -1], lower_link)
    groups = [derivative_at_nodes - dynamics_at_nodes, *continuity, tip_end if terminal == "hard" else tip_end[1]]
    if touchdown == "soft":  # the tip's ground-frame speed at t_f, squared (units of 65 m/s)
        _, _, tip_vx, tip_vy = model.tip_kinematics_casadi(X[:, -1], lower_link)
        groups.append(tip_vx**2 + tip_vy**2)

    if constraints == "operational":
        # Path constraints at nodes 1..n-1 (node 0 is the given initial state); the tip
        # at the last node is already pinned to the target, so "not below ground" stops before it.
        after = X[:, 1:]
        tip_height = tip_nd(after[:, :-1], lower_link)[1, :]
        speed_squared = after[5, :] ** 2 + after[6, :] ** 2
        # Altitude minus the stopping distance yd^2/(2 a) when descending. min(yd, 0)^2
        # is continuously differentiable, which is all IPOPT needs. The continuous
        # problem only needs it at t_f (earlier it follows from the altitude bound at
        # later times), so asking it at every node changes nothing but robustness.
        descent = casadi.fmin(after[6, :] * V, 0.0)
        pull_out = (after[1, :] * L - descent**2 / (2 * PULL_OUT_ACCELERATION)) / L
        groups += [tip_height.T, speed_squared.T, pull_out.T]
    constraint_vector = casadi.vertcat(*groups)

    # Objective (paper eq. 10, docs/model.md's units): t_f + 1/2 int |u|^2 dt, LGL quadrature.
    objective = t_f + sum(efforts[1:], efforts[0])
    if terminal == "penalty":  # the paper's "final state penalty term": the miss along x and the final rates
        objective = (objective + weights_terminal[0] * (tip_end[0] - P[6]) ** 2
                     + weights_terminal[1] * casadi.sumsqr(X[7:, -1]))

    # The Jacobian, assembled per group: CasADi colours a Jacobian as a whole, and
    # the dense D X term would force ~N directional derivatives through the mapped
    # dynamics (80 ms per evaluation at N = 90); differentiated apart, the linear
    # term costs one product and the dynamics ~14 directions (5 ms).
    jacobian = casadi.vertcat(
        casadi.jacobian(derivative_at_nodes, z) - casadi.jacobian(dynamics_at_nodes, z),
        *[casadi.jacobian(group, z) for group in groups[1:]],
    )
    jac_g = casadi.Function("nlp_jac_g", [z, P], [constraint_vector, jacobian], ["x", "p"], ["g", "jac_g_x"])

    options = {"print_time": False, "jac_g": jac_g}
    options.update({f"ipopt.{key}": value for key, value in ipopt_options.items()})
    name = "rendezvous_" + "_".join(str(c) for c in counts)
    if parametric:
        name += f"_parametric_{terminal}"
    solver = casadi.nlpsol(name, "ipopt", {"x": z, "p": P, "f": objective, "g": constraint_vector}, options)
    return Transcription(counts, np.concatenate([m[0] for m in meshes]), np.concatenate([m[1] for m in meshes]),
                         fixed_durations, solver, constraints, params, wind, touchdown, parametric, terminal, lags)
