"""The pseudospectral optimum as it is kept: node values, their interpolants, the check, the file.

:class:`RendezvousSolution` is what :func:`baselines.pseudospectral.solve_rendezvous` and
:class:`~baselines.pseudospectral.RendezvousProblem` return: the flight from an initial
time to touchdown on one or several LGL mesh segments, interpolated between the nodes
as the method represents it, re-integrated by :meth:`RendezvousSolution.verify`, saved
and loaded as ``.npz`` without pickles.
"""
from __future__ import annotations

import dataclasses
import json
import math
import zipfile

import numpy as np
from scipy.integrate import solve_ivp

from baselines import lgl
from baselines.known_wind import KnownWind
from towcable_env import model
from towcable_env.gusts import Gust, GustSchedule
from towcable_env.validation import real_number

__all__ = ["RendezvousSolution"]


def _gusts_to_json(wind: GustSchedule | KnownWind | None) -> str:
    if wind is None:
        return "null"
    if isinstance(wind, KnownWind):
        return json.dumps(wind.as_dict())
    return json.dumps({"gusts": [dataclasses.asdict(gust) for gust in wind.gusts],
                       "aircraft_lag": list(wind.aircraft_lag)})


def _gusts_from_json(text: str) -> GustSchedule | KnownWind | None:
    """The wind :func:`_gusts_to_json` wrote (older files: a list of gusts, felt instantly)."""
    value = json.loads(text)
    if value is None:
        return None
    if isinstance(value, dict) and value.get("kind") == "known_wind":
        return KnownWind.from_dict(value)
    rows, lag = (value, (0.0, 0.0)) if isinstance(value, list) else (value["gusts"], tuple(value["aircraft_lag"]))
    return GustSchedule(tuple(Gust(tuple(row["amplitude"]), row["onset"], row["duration"], row["shape"])
                              for row in rows), lag)


@dataclasses.dataclass(eq=False)
class RendezvousSolution:
    """The pseudospectral optimum: node values in SI units and how it was found.

    The flight runs from ``initial_time`` (s, 0 for an episode's start) to
    ``final_time`` (s, absolute: the touchdown time) over one or several mesh
    segments; ``segment_starts`` indexes each segment's first node (``[0]``: one
    segment, the paper's mesh). ``nodes`` are each segment's LGL points ``tau`` in
    [-1, 1], ``times`` the absolute times of the nodes; ``states`` (n, 10) and
    ``controls`` (n, 3) are the values there (the nodes at a segment edge appear
    twice, once per segment). Between the nodes the solution is the Lagrange
    polynomial through its segment's nodes (the method's own representation):
    :meth:`state_at`, :meth:`control_at`.

    ``cost = cost_time + cost_effort`` (docs/model.md's units) of the flight from
    ``initial_time``: its time term is ``(t_f - t_0) / (L/V0)``. ``wind``: the gusts the
    optimizer knew (None: calm air), or a :class:`~baselines.known_wind.KnownWind` (gusts and
    a turbulence realization, saved with the file). ``touchdown``: ``"fly-through"`` (the paper's terminal
    rates) or ``"soft"`` (the tip's speed at t_f at most ``max_touchdown_speed``, m/s). ``stages``: one dict per mesh of the best start
    (``node_count, status, iterations, build_time, solve_time``; ``build_time`` is that
    NLP's, built once per process and reused by later starts and solves;
    ``first_status`` where a failed attempt was retried). ``starts``: one dict per
    start (``final_time_guess, success, status, stage`` (N of the failed stage, or
    None), ``final_time, cost, wall_time``).
    """

    nodes: np.ndarray = dataclasses.field(repr=False)
    times: np.ndarray = dataclasses.field(repr=False)
    states: np.ndarray = dataclasses.field(repr=False)
    controls: np.ndarray = dataclasses.field(repr=False)
    final_time: float
    cost: float
    cost_time: float
    cost_effort: float
    stages: list = dataclasses.field(repr=False)
    starts: list = dataclasses.field(repr=False)
    constraints: str
    target: np.ndarray
    initial_state: np.ndarray = dataclasses.field(repr=False)
    params: model.CableParams = dataclasses.field(default_factory=model.CableParams, repr=False)
    initial_time: float = 0.0
    segment_starts: np.ndarray = dataclasses.field(default_factory=lambda: np.array([0]), repr=False)
    wind: GustSchedule | KnownWind | None = dataclasses.field(default=None, repr=False)
    touchdown: str = "fly-through"
    max_touchdown_speed: float | None = None  # the speed bound met at t_f (m/s; inf: none), soft only; None: fly-through

    _ARRAYS = ("nodes", "times", "states", "controls", "target", "initial_state")
    _FLOATS = ("final_time", "cost", "cost_time", "cost_effort")

    def __post_init__(self) -> None:
        self.segment_starts = np.asarray(self.segment_starts, dtype=int)
        ends = [*self.segment_starts[1:], self.nodes.size]
        self._segments = [slice(int(a), int(b)) for a, b in zip(self.segment_starts, ends)]
        self._edges = np.array([self.times[s.start] for s in self._segments] + [self.final_time])
        self._weights = [lgl.barycentric_weights(self.nodes[s]) for s in self._segments]

    @property
    def segment_edges(self) -> np.ndarray:
        """The segments' start times and the final time (s, absolute), ascending."""
        return self._edges.copy()

    def _interpolate(self, values: np.ndarray, t) -> np.ndarray:
        t = np.clip(np.asarray(t, dtype=float), self.initial_time, self.final_time)
        flat = t.reshape(-1)
        segment = np.clip(np.searchsorted(self._edges, flat, side="right") - 1, 0, len(self._segments) - 1)
        result = np.empty((flat.size, values.shape[1]))
        for k, columns in enumerate(self._segments):
            rows = segment == k
            if rows.any():
                start, end = self._edges[k], self._edges[k + 1]
                tau = 2.0 * (flat[rows] - start) / (end - start) - 1.0
                result[rows] = lgl.interpolate(self.nodes[columns], values[columns], tau, self._weights[k])
        return result.reshape(t.shape + (values.shape[1],))

    def state_at(self, t) -> np.ndarray:
        """State (SI) at absolute time(s) ``t`` (s), clipped to [t_0, t_f]; shape ``t.shape + (10,)``."""
        return self._interpolate(self.states, t)

    def control_at(self, t) -> np.ndarray:
        """Control (m/s^2) at absolute time(s) ``t`` (s), clipped to [t_0, t_f]; shape ``t.shape + (3,)``."""
        return self._interpolate(self.controls, t)

    def as_policy(self, control_period: float = 0.1):
        """This optimum replayed open loop: a :class:`baselines.policies.OpenLoopPolicy`."""
        from baselines.policies import OpenLoopPolicy

        return OpenLoopPolicy(self, control_period)

    def verify(self, rtol: float = 1e-10) -> dict:
        """Re-integrate the dynamics under the interpolated controls (the paper's check).

        DOP853 with relative tolerance ``rtol`` (absolute ``rtol`` times each
        state's scale) from the initial state at ``initial_time``, segment by segment,
        in the wind the optimizer knew (a turbulence realization exactly, its own
        function between knots). Returns

        * ``error_percent``: per state, the largest difference from the
          pseudospectral states at the nodes, in percent of that state's range
          over the nodes (of its scale where the range is zero);
        * ``max_error_percent``: the largest of those (the paper reports 1.04 %);
        * ``tip_miss``: distance (m) of the integrated tip from the target at t_f;
        * ``states``: the integrated states at the node times.
        """
        rtol = real_number(rtol, "rtol", above=0.0, maximum=0.5)
        params, wind = self.params, self.wind
        integrated, state = [], np.asarray(self.initial_state, dtype=float)
        for k, columns in enumerate(self._segments):
            start, end = self._edges[k], self._edges[k + 1]
            nodes, values, weights = self.nodes[columns], self.controls[columns], self._weights[k]

            def rhs(t, x, start=start, end=end, nodes=nodes, values=values, weights=weights):
                tau = 2.0 * (min(max(t, start), end) - start) / (end - start) - 1.0
                control = lgl.interpolate(nodes, values, tau, weights)
                if wind is None:
                    return model.state_derivative(x, control, params=params)
                middle = min(max(t, start), end) if start < t < end else 0.5 * (start + end)
                return model.state_derivative(x, control, wind.wind(t), wind.aircraft_acceleration(t, middle),
                                              params=params)

            result = solve_ivp(rhs, (start, end), state, method="DOP853", t_eval=np.clip(self.times[columns], start, end),
                               rtol=rtol, atol=rtol * model.STATE_SCALE, dense_output=True)
            if not result.success:
                raise RuntimeError(f"re-integration failed: {result.message}")
            integrated.append(result.y.T)
            state = result.sol(end)
        integrated = np.concatenate(integrated)
        spread = np.ptp(self.states, axis=0)
        spread = np.where(spread > 0, spread, model.STATE_SCALE)
        percent = 100.0 * np.max(np.abs(integrated - self.states), axis=0) / spread
        tip = model.tip_position(integrated[-1], params)
        return {
            "error_percent": dict(zip(model.STATE_NAMES, percent.tolist())),
            "max_error_percent": float(percent.max()),
            "tip_miss": float(np.linalg.norm(tip - self.target)),
            "states": integrated,
        }

    def save(self, path) -> None:
        """Write to ``.npz`` (no pickles: records, parameters and gusts as JSON strings)."""
        arrays = {name: getattr(self, name) for name in self._ARRAYS}
        arrays.update({name: np.array(getattr(self, name)) for name in self._FLOATS})
        np.savez(
            path,
            **arrays,
            constraints=np.array(self.constraints),
            stages=np.array([json.dumps(stage) for stage in self.stages], dtype=str),
            starts=np.array([json.dumps(start) for start in self.starts], dtype=str),
            params=np.array(json.dumps(dataclasses.asdict(self.params))),
            initial_time=np.array(self.initial_time),
            segment_starts=self.segment_starts,
            wind=np.array(_gusts_to_json(self.wind)),
            touchdown=np.array(self.touchdown),
            # NaN: no bound (None, the fly-through); inf stays inf (the soft ending with the speed free).
            max_touchdown_speed=np.array(np.nan if self.max_touchdown_speed is None else self.max_touchdown_speed),
        )

    @classmethod
    def load(cls, path) -> "RendezvousSolution":
        """Read a file :meth:`save` wrote (files from before segments and initial times: one segment from 0 s).

        Anything else (not an ``.npz``, truncated, another program's arrays, wrong shapes,
        non-finite values) raises ``ValueError`` naming the file.
        """
        try:
            with np.load(path, allow_pickle=False) as data:
                contents = {name: data[name] for name in data.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
            raise ValueError(f"{path} is not a rendezvous solution file (.npz): {error}") from None
        required = (*cls._ARRAYS, *cls._FLOATS, "constraints", "stages", "starts", "params")
        missing = [name for name in required if name not in contents]
        if missing:
            raise ValueError(f"{path} is not a rendezvous solution file: it lacks {missing}")
        try:
            n = contents["nodes"].shape[0]
            shapes = {"nodes": (n,), "times": (n,), "states": (n, model.STATE_DIM),
                      "controls": (n, model.CONTROL_DIM), "target": (2,), "initial_state": (model.STATE_DIM,)}
            for name, shape in shapes.items():
                if contents[name].shape != shape or not np.all(np.isfinite(contents[name])):
                    raise ValueError(f"{name} must be {shape} finite numbers, got shape {contents[name].shape}")
            floats = {name: float(contents[name]) for name in cls._FLOATS}
            if not all(math.isfinite(value) for value in floats.values()):
                raise ValueError(f"{list(cls._FLOATS)} must be finite, got {floats}")
            segment_starts = contents.get("segment_starts", np.array([0]))
            if segment_starts.ndim != 1 or segment_starts[0] != 0 or np.any(np.diff(segment_starts) < 2) \
                    or segment_starts[-1] > n - 2:
                raise ValueError(f"segment_starts must index each segment's first node, got {segment_starts}")
            # NaN (and files from before the soft ending: no entry) is None; inf is kept.
            speed_bound = float(contents["max_touchdown_speed"]) if "max_touchdown_speed" in contents else math.nan
            if not (math.isnan(speed_bound) or speed_bound > 0.0):
                raise ValueError(f"max_touchdown_speed must be NaN (no bound) or above 0 m/s, got {speed_bound!r}")
            return cls(
                **{name: contents[name] for name in cls._ARRAYS}, **floats,
                constraints=str(contents["constraints"]),
                stages=[json.loads(text) for text in contents["stages"]],
                starts=[json.loads(text) for text in contents["starts"]],
                params=model.CableParams(**json.loads(str(contents["params"]))),
                initial_time=float(contents["initial_time"]) if "initial_time" in contents else 0.0,
                segment_starts=segment_starts,
                wind=_gusts_from_json(str(contents["wind"])) if "wind" in contents else None,
                touchdown=str(contents["touchdown"]) if "touchdown" in contents else "fly-through",
                max_touchdown_speed=None if math.isnan(speed_bound) else speed_bound,
            )
        except (TypeError, ValueError, KeyError, IndexError) as error:
            raise ValueError(f"{path} is not a valid rendezvous solution: {error}") from None
