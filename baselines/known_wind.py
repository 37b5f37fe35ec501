"""A whole episode's wind known in advance: its gusts and its turbulence realization, for the optimizer.

The clairvoyant optimum (:mod:`baselines.clairvoyant`) knows everything an episode's
:class:`~towcable_env.scenario.Scenario` holds, the Dryden turbulence realization included.
:class:`KnownWind` is that wind as the pseudospectral solver takes it
(``solve_rendezvous(wind=KnownWind(...))``): the gust schedule, the realization, and how
finely the mesh must resolve it (``segment_spacing``).

Why the mesh is built as it is (:class:`baselines.transcription.WindLayout`): turbulence
is rough (its processes are continuous, nowhere differentiable; the realization is C1
between knots 0.25 s apart), so no single polynomial follows it. The mesh is split at the
gusts' onsets and ends (their kinks) and at regular edges every ``segment_spacing`` s from
the start, each segment at least ``MIN_SEGMENT_NODES`` (20) nodes; every segment but the
last has fixed node times, so the wind and the push it gives the aircraft at its nodes are
constants taken from the exact realization (:meth:`TurbulenceRealization.sample`, the
environment's own function).

Which constants (:meth:`KnownWind.segment_turbulence`, ``forcing``): the realization at the
nodes (``"sampled"``) makes the optimizer pay for what the mesh cannot resolve. A segment's
states are polynomials; where the forcing at its nodes holds more than their derivatives can
follow, the collocation balances the rest with the control, node by node (the controls
zig-zag between nodes and jump at the edges), and that effort is counted in J. On one
moderate episode (seed 3001, one gust) J* fell from 3.1029 to 3.0808 when the segments went
from 2 s to 1.33 s (first order in the spacing, extrapolating to about 3.04), and the next
refinement ran out of IPOPT's iterations. So the default (``"projected"``) gives each segment
the realization's L2 projection onto the polynomials of half the degree its states can
follow (:data:`PROJECTION_DEGREE_FRACTION` of ``k - 2``, ``k`` its nodes; the half leaves
room for the products the drag and the cable's equations make of it), computed from the
exact realization by :data:`PROJECTION_POINTS`-point Gauss-Legendre quadrature: what the mesh
resolves it sees exactly, the rest (above about 1 Hz at the default 3 s segments) it does not
see at all. On the same episode J* is then 3.00776 at 3 s and 3.00765 at 2 s. The flight it
plans is re-integrated in the exact wind (:meth:`baselines.solution.RendezvousSolution.verify`)
to about 0.1 % of each state's range and 1 cm at the tip, the unresolved wind's effect.

The last segment ends at the free final time, so its node times are unknowns: there the
realization is :meth:`KnownWind.turbulence_function`, a CasADi cubic B-spline through the
exact realization sampled :data:`INTERPOLANT_SUBDIVISIONS` times per knot interval (its error,
:meth:`KnownWind.interpolant_error`: about 1e-3 m/s in the wind and 1e-3 m/s^2 in the
aircraft's push at severe turbulence, sigma 7 m/s), projected the same way by quadrature at
points that move with the final time.

A kept optimum's key (:mod:`baselines.optimum_cache`) holds the wind by
:meth:`KnownWind.key_fields`: the gusts, the realization's knots as their SHA-256 with
their shape, spacing, lags and Dryden parameters, and the segment spacing, so an optimum
is never reused for another realization. Two KnownWinds are equal when those are.
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import json

import casadi
import numpy as np

from baselines import lgl
from towcable_env.gusts import Gust, GustSchedule
from towcable_env.turbulence import DrydenParameters, TurbulenceRealization
from towcable_env.validation import real_number

__all__ = ["KnownWind", "FORCINGS", "DEFAULT_SEGMENT_SPACING", "INTERPOLANT_SUBDIVISIONS", "MIN_SEGMENT_SPACING",
           "PROJECTION_POINTS"]

#: How a segment's collocation sees the turbulence (:meth:`KnownWind.segment_turbulence`).
FORCINGS = ("projected", "sampled")

#: Seconds between the regular edges of a turbulent mesh (each segment at least MIN_SEGMENT_NODES nodes): at 3 s
#: a 41 s flight has about 315 nodes and its optimum takes a median of 3-7 s on one core; at 2 s (1.5x) J* moved
#: by at most 7e-4 in light and moderate turbulence, 6e-3 in severe (seeds 3000-3002), for 2-5x the time.
DEFAULT_SEGMENT_SPACING = 3.0
#: The shortest segment spacing accepted (s): every segment holds at least 20 nodes.
MIN_SEGMENT_SPACING = 0.25
#: Samples per knot interval of the free segment's interpolant.
INTERPOLANT_SUBDIVISIONS = 16
#: Gauss-Legendre points of a segment's projection integrals.
PROJECTION_POINTS = 256
#: The projection's polynomial degree, as a fraction of ``k - 2`` (``k`` the segment's nodes).
PROJECTION_DEGREE_FRACTION = 0.5
# The interpolant reaches this far beyond the realization's last knot (s), where the air is constant and the
# aircraft's lagged wind relaxes; later times are clamped to its end.
_INTERPOLANT_TAIL = 10.0


@functools.lru_cache(maxsize=64)
def _projection(count: int) -> tuple[np.ndarray, np.ndarray]:
    """The matrix (count x Q) that takes a function's values at Q Gauss-Legendre points of [-1, 1] to its L2
    projection onto the polynomials of degree ``count - 2``, at the ``count`` LGL nodes; and those points."""
    points, weights = np.polynomial.legendre.leggauss(PROJECTION_POINTS)
    degree = max(0, int(round(PROJECTION_DEGREE_FRACTION * (count - 2))))
    nodes = lgl.lgl_nodes(count - 1)
    scale = (2.0 * np.arange(degree + 1) + 1.0) / 2.0
    at_nodes = np.polynomial.legendre.legvander(nodes, degree)  # count x (degree + 1)
    at_points = np.polynomial.legendre.legvander(points, degree)  # Q x (degree + 1)
    return at_nodes @ (scale[:, None] * (at_points * weights[:, None]).T), points


@dataclasses.dataclass(frozen=True, eq=False)
class KnownWind:
    """An episode's gusts and turbulence realization, known in advance (``Scenario.gusts``, ``.turbulence``).

    ``segment_spacing`` (s): the regular edges of the mesh that resolves the turbulence (the
    module's docstring). The turbulence's aircraft lags must be the gusts' (the env's aircraft:
    one lag for one wind). ``wind(t)`` and ``aircraft_acceleration(t, active_time)`` are the
    total, as :class:`~towcable_env.gusts.GustSchedule`'s are for gusts alone.
    """

    gusts: GustSchedule
    turbulence: TurbulenceRealization | None = None
    segment_spacing: float = DEFAULT_SEGMENT_SPACING
    forcing: str = "projected"

    def __post_init__(self) -> None:
        if not isinstance(self.gusts, GustSchedule):
            raise ValueError(f"gusts must be a towcable_env.gusts.GustSchedule, got {type(self.gusts).__name__}")
        if self.turbulence is not None:
            if not isinstance(self.turbulence, TurbulenceRealization):
                raise ValueError(f"turbulence must be a towcable_env.turbulence.TurbulenceRealization or None, got "
                                 f"{type(self.turbulence).__name__}")
            lags = tuple(float(lag) for lag in self.turbulence.aircraft_lag)
            if lags != tuple(float(lag) for lag in self.gusts.aircraft_lag):
                raise ValueError(f"the turbulence's aircraft_lag {lags} must be the gusts' "
                                 f"{tuple(self.gusts.aircraft_lag)} (one aircraft)")
        spacing = real_number(self.segment_spacing, "segment_spacing (s)", minimum=MIN_SEGMENT_SPACING)
        object.__setattr__(self, "segment_spacing", spacing)
        if self.forcing not in FORCINGS:
            raise ValueError(f"forcing must be one of {FORCINGS}, got {self.forcing!r}")

    @classmethod
    def of(cls, scenario, segment_spacing: float = DEFAULT_SEGMENT_SPACING, forcing: str = "projected") -> "KnownWind":
        """The wind of a :class:`~towcable_env.scenario.Scenario`."""
        return cls(scenario.gusts, scenario.turbulence, segment_spacing, forcing)

    @property
    def aircraft_lag(self) -> tuple:
        return tuple(self.gusts.aircraft_lag)

    # -- the wind, numerically (the checks, the zero-control guess) ---------------------

    def wind(self, time: float) -> np.ndarray:
        """The total wind ``(wx, wy)`` at ``time`` (m/s)."""
        value = self.gusts.wind(time)
        return value if self.turbulence is None else value + self.turbulence.wind(time)

    def aircraft_acceleration(self, time: float, active_time: float | None = None) -> np.ndarray:
        """The acceleration the whole wind gives the aircraft at ``time`` (m/s^2); ``active_time`` picks the
        side of a gust's edge (:meth:`GustSchedule.aircraft_acceleration`)."""
        value = self.gusts.aircraft_acceleration(time, active_time)
        return value if self.turbulence is None else value + self.turbulence.aircraft_acceleration(time)

    # -- the turbulence, for the transcription ----------------------------------------

    @functools.cached_property
    def _interpolant(self) -> tuple[casadi.Function, float, float]:
        realization = self.turbulence
        end = (realization.knots.shape[0] - 1) * realization.spacing + _INTERPOLANT_TAIL
        step = realization.spacing / INTERPOLANT_SUBDIVISIONS
        grid = np.arange(int(np.ceil(end / step)) + 1) * step
        function = casadi.interpolant("turbulence", "bspline", [grid], realization.sample(grid).ravel())
        return function, float(grid[0]), float(grid[-1])

    def turbulence_function(self) -> casadi.Function:
        """``(u, w, a_u, a_w)`` (4 x 1, SI) of a time (s): the cubic B-spline through the realization sampled
        :data:`INTERPOLANT_SUBDIVISIONS` times per knot interval (times outside its grid clamped to it)."""
        if self.turbulence is None:
            raise ValueError("this wind has no turbulence")
        function, start, end = self._interpolant
        time = casadi.MX.sym("t")
        return casadi.Function("turbulence_of_time", [time], [function(casadi.fmin(casadi.fmax(time, start), end))],
                               ["t"], ["turbulence"])

    def segment_turbulence(self, times):
        """The turbulence ``(u, w, a_u, a_w)`` (4 x k, SI) that a mesh segment's collocation sees at its LGL
        node ``times`` (1 x k, s, from the segment's start ``times[0]`` to its end ``times[-1]``).

        ``forcing="projected"`` (default): the realization's L2 projection onto the polynomials of degree
        ``k - 2`` on the segment, at the nodes: what the segment's polynomial states can follow (the
        derivative of a degree ``k - 1`` state), so that no control is spent on turbulence the mesh cannot
        resolve (the module's docstring). ``"sampled"``: the realization at the nodes. Numbers (a fixed
        segment's nodes): a ``casadi.DM`` from the exact realization; symbols (the free segment's): the
        interpolant's CasADi expression (:meth:`turbulence_function`).
        """
        if self.turbulence is None:
            raise ValueError("this wind has no turbulence")
        numeric = isinstance(times, (casadi.DM, np.ndarray))
        count = int(times.shape[1]) if len(times.shape) == 2 else int(np.size(times))
        if self.forcing == "sampled":
            if numeric:
                return casadi.DM(self.turbulence.sample(np.asarray(casadi.DM(times)).ravel()).T)
            return self.turbulence_function().map(count)(times)
        projection, points = _projection(count)
        start, end = times[0], times[count - 1]
        quadrature_times = start + (casadi.DM(points).T + 1.0) * ((end - start) / 2.0)  # 1 x Q
        if numeric:
            values = self.turbulence.sample(np.asarray(casadi.DM(quadrature_times)).ravel())  # Q x 4
            return casadi.DM((projection @ values).T)
        return casadi.mtimes(self.turbulence_function().map(points.size)(quadrature_times), casadi.DM(projection.T))

    def interpolant_error(self, until: float | None = None, samples: int = 20000, seed: int = 0) -> np.ndarray:
        """The interpolant's largest error (4,: m/s, m/s, m/s^2, m/s^2) against the exact realization at
        ``samples`` random times in ``[0, until]`` (default: two knot intervals before the last knot)."""
        if self.turbulence is None:
            raise ValueError("this wind has no turbulence")
        realization = self.turbulence
        until = (realization.knots.shape[0] - 3) * realization.spacing if until is None else float(until)
        times = np.random.default_rng(seed).uniform(0.0, until, samples)
        function, _, _ = self._interpolant
        approximate = np.asarray(function.map(samples)(times[None, :])).T
        return np.max(np.abs(approximate - realization.sample(times)), axis=0)

    # -- identity: the cache keys, equality, the file -------------------------------

    def key_fields(self) -> dict:
        """What identifies this wind in a key (JSON values; floats exact through ``json``): the gusts, the
        realization (its knots by SHA-256 of their float64 bytes, their shape and spacing, the lags, the Dryden
        parameters) and the segment spacing."""
        turbulence = None
        if self.turbulence is not None:
            knots = np.ascontiguousarray(self.turbulence.knots, dtype=np.float64)
            turbulence = {"knots_sha256": hashlib.sha256(knots.tobytes()).hexdigest(), "shape": list(knots.shape),
                          "spacing": float(self.turbulence.spacing),
                          "aircraft_lag": [float(lag) for lag in self.turbulence.aircraft_lag],
                          "parameters": dataclasses.asdict(self.turbulence.parameters)}
        gusts = {"gusts": [dataclasses.asdict(gust) for gust in self.gusts.gusts],
                 "aircraft_lag": [float(lag) for lag in self.gusts.aircraft_lag]}
        return {"gusts": gusts, "turbulence": turbulence, "segment_spacing": self.segment_spacing,
                "forcing": self.forcing}

    @functools.cached_property
    def digest(self) -> str:
        """The SHA-256 of :meth:`key_fields`."""
        return hashlib.sha256(json.dumps(self.key_fields(), sort_keys=True).encode()).hexdigest()

    def __eq__(self, other) -> bool:
        return isinstance(other, KnownWind) and self.digest == other.digest

    def __hash__(self) -> int:
        return hash(self.digest)

    def __repr__(self) -> str:
        knots = "none" if self.turbulence is None else f"{self.turbulence.knots.shape[0]} knots"
        return (f"KnownWind({len(self.gusts.gusts)} gusts, turbulence {knots}, segment_spacing="
                f"{self.segment_spacing:g} s, forcing {self.forcing!r}, digest {self.digest[:12]})")

    def as_dict(self) -> dict:
        """JSON values that :meth:`from_dict` reads back exactly (floats by ``repr``, through JSON)."""
        turbulence = None
        if self.turbulence is not None:
            turbulence = {"knots": np.asarray(self.turbulence.knots, dtype=float).tolist(),
                          "parameters": dataclasses.asdict(self.turbulence.parameters),
                          "spacing": float(self.turbulence.spacing),
                          "aircraft_lag": list(self.turbulence.aircraft_lag)}
        return {"kind": "known_wind", "gusts": [dataclasses.asdict(gust) for gust in self.gusts.gusts],
                "aircraft_lag": list(self.gusts.aircraft_lag), "turbulence": turbulence,
                "segment_spacing": self.segment_spacing, "forcing": self.forcing}

    @classmethod
    def from_dict(cls, value: dict) -> "KnownWind":
        """The wind :meth:`as_dict` wrote."""
        gusts = GustSchedule(tuple(Gust(tuple(row["amplitude"]), row["onset"], row["duration"], row["shape"])
                                   for row in value["gusts"]), tuple(value["aircraft_lag"]))
        turbulence = value["turbulence"]
        if turbulence is not None:
            knots = np.array(turbulence["knots"], dtype=float)
            if knots.ndim != 2 or knots.shape[1] != 2 or not np.all(np.isfinite(knots)):
                raise ValueError(f"the turbulence's knots must be (M, 2) finite numbers, got shape {knots.shape}")
            knots.flags.writeable = False
            turbulence = TurbulenceRealization(knots, DrydenParameters(**turbulence["parameters"]),
                                               float(turbulence["spacing"]), tuple(turbulence["aircraft_lag"]))
        return cls(gusts, turbulence, float(value["segment_spacing"]), str(value["forcing"]))
