"""The rendezvous optimum by the Legendre-Gauss-Lobatto pseudospectral method.

The optimal-control problem of ``docs/model.md`` ("The rendezvous scenario"),
transcribed as the paper did (Sgarioto and Trivailo, IFAC 2005): states and
controls at the N+1 LGL nodes, the dynamics collocated with the LGL
differentiation matrix, the cost integrated by LGL quadrature, a free final time,
mesh continuation N = 30 -> 50 -> 70 -> 90 and several final-time guesses.

Everything is non-dimensional inside the NLP (docs/model.md's scales: length 1000 m,
speed 65 m/s, time L/V0, acceleration V0^2/L), so that every unknown is of order
one. The equations of motion are :func:`towcable_env.model.state_derivative`,
called once on CasADi symbols; nothing here restates them.

    >>> solution = solve_rendezvous()                      # doctest: +SKIP
    >>> solution.final_time, solution.cost, solution.verify()["max_error_percent"]
"""
from __future__ import annotations

import concurrent.futures
import dataclasses
import json
import math
import multiprocessing
import os
import time
from collections.abc import Sequence
from typing import Any

import casadi
import numpy as np
from scipy.integrate import solve_ivp
from tqdm.auto import tqdm

from baselines import lgl
from towcable_env import model

__all__ = ["SolverError", "RendezvousSolution", "solve_rendezvous", "CONSTRAINT_SETS"]

CONSTRAINT_SETS = ("operational", "paper")

# docs/model.md's operational constraints (SI), defined with the model.
MIN_ALTITUDE = model.MIN_ALTITUDE
PULL_OUT_ACCELERATION = model.MAX_CLIMB_ACCELERATION
CABLE_LENGTH_RANGE = model.CABLE_LENGTH_RANGE
SPEED_RANGE = model.SPEED_RANGE
# The optimum rides the pull-out bound at t_f, and the environment checks it exactly at
# touchdown: a solution on the bound to IPOPT's tolerance (99.99998 m) replayed there
# (0.1 s holds, gusts) fails the check half the time. The aircraft's bounds are
# tightened by this much (m) unless solve_rendezvous is told otherwise.
DEFAULT_SAFETY_MARGIN = 1.0
# Not constraints of the problem but the box the search happens in: the final time,
# and (paper problem) an upper link of at least 1 m, where the model is defined at all.
FINAL_TIME_RANGE = (1.0, 300.0)  # s
MIN_CABLE_LENGTH_PAPER = 1.0  # m

SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

# IPOPT, every stage: quiet, MUMPS with approximate minimum degree ordering
# (measured 2.7x faster per factorization than MUMPS' automatic choice on the
# nearly dense N = 90 KKT system), exact Hessian.
BASE_IPOPT_OPTIONS = {
    "print_level": 0,
    "sb": "yes",
    "linear_solver": "mumps",
    "mumps_pivot_order": 0,
    "hessian_approximation": "exact",
    "tol": 1e-8,
    "max_iter": 300,  # successful stages took at most ~100; a failing one then retries
}
# Stages after the first start at the interpolated solution of the previous one,
# already near the optimum: a small initial barrier and no push away from the
# bounds keep IPOPT there (6 iterations at N = 90 instead of 66).
WARM_IPOPT_OPTIONS = {
    "warm_start_init_point": "yes",
    "mu_init": 1e-5,
    "warm_start_bound_push": 1e-9,
    "warm_start_bound_frac": 1e-9,
    "warm_start_slack_bound_push": 1e-9,
    "warm_start_slack_bound_frac": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
}
# A first stage that fails is retried with the adaptive barrier update; over final-
# time guesses 25..45 s it solved every start where the monotone update ran out of
# iterations (it is not the default: from some guesses it ends in worse optima).
FIRST_STAGE_FALLBACK = {"mu_strategy": "adaptive"}


class SolverError(RuntimeError):
    """IPOPT did not solve a stage (or no start solved the problem).

    ``status`` is IPOPT's return status string, ``stage`` the node count N of the
    stage that failed, ``starts`` the record of every start when all of them failed.
    """

    def __init__(self, message: str, *, status: str, stage: int | None = None, starts: list | None = None):
        super().__init__(message)
        self.status = status
        self.stage = stage
        self.starts = starts or []


# ---------------------------------------------------------------------------
# The continuous solution


@dataclasses.dataclass(eq=False)
class RendezvousSolution:
    """The pseudospectral optimum: node values in SI units and how it was found.

    ``nodes`` are the LGL points ``tau`` in [-1, 1], ``times = (tau + 1) t_f / 2``;
    ``states`` (N+1, 10) and ``controls`` (N+1, 3) are the values there. Between
    the nodes the solution is the Lagrange polynomial through them (the method's
    own representation): :meth:`state_at`, :meth:`control_at`.

    ``cost = cost_time + cost_effort`` (docs/model.md's units). ``stages``: one dict per
    mesh of the best start (``node_count, status, iterations, build_time,
    solve_time``; ``build_time`` is that NLP's, built once per process and reused
    by later starts; ``first_status`` where a failed attempt was retried).
    ``starts``: one dict per final-time guess (``final_time_guess, success,
    status, stage`` (N of the failed stage, or None), ``final_time, cost,
    wall_time``).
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

    _ARRAYS = ("nodes", "times", "states", "controls", "target", "initial_state")
    _FLOATS = ("final_time", "cost", "cost_time", "cost_effort")

    def _tau(self, t) -> np.ndarray:
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.final_time)
        return 2.0 * t / self.final_time - 1.0

    def state_at(self, t) -> np.ndarray:
        """State (SI) at time(s) ``t`` (s), clipped to [0, t_f]; shape ``t.shape + (10,)``."""
        return lgl.interpolate(self.nodes, self.states, self._tau(t))

    def control_at(self, t) -> np.ndarray:
        """Control (m/s^2) at time(s) ``t`` (s), clipped to [0, t_f]; shape ``t.shape + (3,)``."""
        return lgl.interpolate(self.nodes, self.controls, self._tau(t))

    def as_policy(self, control_period: float = 0.1):
        """This optimum replayed open loop: a :class:`baselines.policies.OpenLoopPolicy`."""
        from baselines.policies import OpenLoopPolicy

        return OpenLoopPolicy(self, control_period)

    def verify(self, rtol: float = 1e-10) -> dict:
        """Re-integrate the dynamics under the interpolated controls (the paper's check).

        DOP853 with relative tolerance ``rtol`` (absolute ``rtol`` times each
        state's scale) from the initial state, no wind. Returns

        * ``error_percent``: per state, the largest difference from the
          pseudospectral states at the nodes, in percent of that state's range
          over the nodes (of its scale where the range is zero);
        * ``max_error_percent``: the largest of those (the paper reports 1.04 %);
        * ``tip_miss``: distance (m) of the integrated tip from the target at t_f;
        * ``states``: the integrated states at the node times.
        """
        if not (isinstance(rtol, (int, float)) and 0 < rtol < 1):
            raise ValueError(f"rtol must be a number in (0, 1), got {rtol!r}")
        params = self.params
        weights = lgl.barycentric_weights(self.nodes)

        def rhs(t, state):
            tau = 2.0 * min(max(t, 0.0), self.final_time) / self.final_time - 1.0
            control = lgl.interpolate(self.nodes, self.controls, tau, weights)
            return model.state_derivative(state, control, params=params)

        result = solve_ivp(
            rhs, (0.0, self.final_time), self.initial_state, method="DOP853",
            t_eval=self.times, rtol=rtol, atol=rtol * model.STATE_SCALE,
        )
        if not result.success:
            raise RuntimeError(f"re-integration failed: {result.message}")
        integrated = result.y.T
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
        """Write to ``.npz`` (no pickles: records and parameters as JSON strings)."""
        arrays = {name: getattr(self, name) for name in self._ARRAYS}
        arrays.update({name: np.array(getattr(self, name)) for name in self._FLOATS})
        np.savez(
            path,
            **arrays,
            constraints=np.array(self.constraints),
            stages=np.array([json.dumps(stage) for stage in self.stages], dtype=str),
            starts=np.array([json.dumps(start) for start in self.starts], dtype=str),
            params=np.array(json.dumps(dataclasses.asdict(self.params))),
        )

    @classmethod
    def load(cls, path) -> "RendezvousSolution":
        with np.load(path, allow_pickle=False) as data:
            return cls(
                **{name: data[name] for name in cls._ARRAYS},
                **{name: float(data[name]) for name in cls._FLOATS},
                constraints=str(data["constraints"]),
                stages=[json.loads(text) for text in data["stages"]],
                starts=[json.loads(text) for text in data["starts"]],
                params=model.CableParams(**json.loads(str(data["params"]))),
            )


# ---------------------------------------------------------------------------
# The transcription


def _tip(state, lower_link):
    """Tip position (2 x k) of non-dimensional states (10 x k), from the model's kinematics."""
    return casadi.vertcat(*model.tip_kinematics_casadi(state, lower_link)[:2])


def _nondimensional_dynamics(params: model.CableParams) -> casadi.Function:
    """``f_nd(x_nd, u_nd) = f(x_nd S, u_nd a) T / S``: docs/model.md's dynamics in its units, no wind."""
    x = casadi.SX.sym("x", model.STATE_DIM)
    u = casadi.SX.sym("u", model.CONTROL_DIM)
    scale = model.STATE_SCALE
    f = model.state_derivative(x * scale, u * model.ACCELERATION_SCALE, params=params)
    return casadi.Function("f_nd", [x, u], [f * model.TIME_SCALE / scale], ["x", "u"], ["f"])


@dataclasses.dataclass
class _Transcription:
    """One NLP at one node count; target and initial state enter only as bounds."""

    node_count: int
    nodes: np.ndarray
    weights: np.ndarray
    solver: casadi.Function
    constraints: str
    params: model.CableParams

    @property
    def n(self) -> int:
        return self.node_count + 1

    def pack(self, states_nd, controls_nd, final_time_nd) -> np.ndarray:
        return np.concatenate([np.ravel(states_nd), np.ravel(controls_nd), [final_time_nd]])

    def unpack(self, z):
        z = np.asarray(z, dtype=float).ravel()
        n = self.n
        return z[: 10 * n].reshape(n, 10), z[10 * n : 13 * n].reshape(n, 3), float(z[-1])

    def bounds(self, initial_state, target, safety_margin: float = 0.0) -> dict:
        """``lbx, ubx, lbg, ubg`` (non-dimensional) for this initial state and target.

        ``safety_margin`` (m) raises the aircraft's altitude and pull-out floors.
        """
        floor = model.GROUND_HEIGHT + MIN_ALTITUDE + safety_margin
        n, L = self.n, model.LENGTH_SCALE
        state_lower = np.full((n, 10), -np.inf)
        state_upper = np.full((n, 10), np.inf)
        state_lower[0] = state_upper[0] = initial_state / model.STATE_SCALE
        state_lower[-1, 7:] = state_upper[-1, 7:] = 0.0  # theta1d = theta2d = ld = 0 at t_f
        if self.constraints == "operational":
            state_lower[1:, 1] = floor / L
            state_lower[1:, 4], state_upper[1:, 4] = np.array(CABLE_LENGTH_RANGE) / L
        else:
            state_lower[1:, 4] = MIN_CABLE_LENGTH_PAPER / L
        control_bound = np.tile(model.CONTROL_BOUNDS / model.ACCELERATION_SCALE, (n, 1))
        time_range = np.array(FINAL_TIME_RANGE) / model.TIME_SCALE
        lbx = self.pack(state_lower, -control_bound, time_range[0])
        ubx = self.pack(state_upper, control_bound, time_range[1])

        tip_target = np.asarray(target, dtype=float) / L
        lbg, ubg = [np.zeros(10 * n), tip_target], [np.zeros(10 * n), tip_target]
        if self.constraints == "operational":
            N = self.node_count
            ground = model.GROUND_HEIGHT / L
            lbg += [np.full(N - 1, ground), np.full(N, (SPEED_RANGE[0] / model.SPEED_SCALE) ** 2),
                    np.full(N, floor / L)]
            ubg += [np.full(N - 1, np.inf), np.full(N, (SPEED_RANGE[1] / model.SPEED_SCALE) ** 2),
                    np.full(N, np.inf)]
        return {"lbx": lbx, "ubx": ubx, "lbg": np.concatenate(lbg), "ubg": np.concatenate(ubg)}

    def costs(self, controls_nd, final_time_nd) -> tuple[float, float]:
        """Time term ``t_f / (L/V0)`` and effort term ``1/2 int |u_nd|^2 dt_nd`` by LGL quadrature."""
        effort = 0.5 * (final_time_nd / 2.0) * float(self.weights @ np.sum(np.square(controls_nd), axis=1))
        return final_time_nd, effort


def _transcribe(node_count: int, constraints: str, params: model.CableParams, ipopt_options: dict) -> _Transcription:
    """Write the rendezvous NLP at N+1 LGL nodes, as it reads on paper."""
    N, n = node_count, node_count + 1
    nodes, weights = lgl.nodes_and_weights(N)
    D = lgl.differentiation_matrix(nodes)
    L, V = model.LENGTH_SCALE, model.SPEED_SCALE
    lower_link = params.lower_link_length / L

    # Variables: non-dimensional states (10 x n) and controls (3 x n) at the nodes, t_f.
    z = casadi.MX.sym("z", 13 * n + 1)
    X = casadi.reshape(z[: 10 * n], 10, n)
    U = casadi.reshape(z[10 * n : 13 * n], 3, n)
    t_f = z[-1]

    # Dynamics, collocated at every node: D X = (t_f / 2) f(X, U), i.e. X D^T in
    # CasADi's column-per-node layout; f is mapped over the nodes, built once.
    derivative_at_nodes = casadi.vec(casadi.mtimes(X, D.T))
    dynamics_at_nodes = casadi.vec(t_f / 2 * _nondimensional_dynamics(params).map(n)(X, U))

    # Boundary conditions: X[:, 0] and the final rates are fixed by bounds; the tip
    # at t_f is on the target.
    groups = [derivative_at_nodes - dynamics_at_nodes, _tip(X[:, -1], lower_link)]

    if constraints == "operational":
        # Path constraints at nodes 1..N (node 0 is the given initial state); the tip
        # at N is already pinned to the target, so "not below ground" runs to N-1.
        after = X[:, 1:]
        tip_height = _tip(after[:, :-1], lower_link)[1, :]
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
    effort = 0.5 * (t_f / 2) * casadi.dot(casadi.sum1(U**2).T, casadi.DM(weights))
    objective = t_f + effort

    # The Jacobian, assembled per group: CasADi colours a Jacobian as a whole, and
    # the dense D X term would force ~N directional derivatives through the mapped
    # dynamics (80 ms per evaluation at N = 90); differentiated apart, the linear
    # term costs one product and the dynamics ~14 directions (5 ms).
    jacobian = casadi.vertcat(
        casadi.jacobian(derivative_at_nodes, z) - casadi.jacobian(dynamics_at_nodes, z),
        *[casadi.jacobian(group, z) for group in groups[1:]],
    )
    p = casadi.MX.sym("p", 0)
    jac_g = casadi.Function("nlp_jac_g", [z, p], [constraint_vector, jacobian], ["x", "p"], ["g", "jac_g_x"])

    options = {"print_time": False, "jac_g": jac_g}
    options.update({f"ipopt.{key}": value for key, value in ipopt_options.items()})
    solver = casadi.nlpsol(f"rendezvous_{N}", "ipopt", {"x": z, "f": objective, "g": constraint_vector}, options)
    return _Transcription(N, nodes, weights, solver, constraints, params)


# Built solvers, per process, with the seconds each took to build: a multi-start
# reuses them (target and initial state are only bounds).
_TRANSCRIPTIONS: dict[tuple, tuple[_Transcription, float]] = {}


def _transcription(node_count, constraints, params, ipopt_options) -> tuple[_Transcription, float]:
    """The NLP at ``node_count`` nodes and the time its build took (when it was built)."""
    key = (node_count, constraints, params, repr(sorted(ipopt_options.items())))
    if key not in _TRANSCRIPTIONS:
        start = time.perf_counter()
        transcription = _transcribe(node_count, constraints, params, ipopt_options)
        _TRANSCRIPTIONS[key] = transcription, time.perf_counter() - start
    return _TRANSCRIPTIONS[key]


# ---------------------------------------------------------------------------
# Continuation over the meshes, for one final-time guess


@dataclasses.dataclass(frozen=True)
class _Problem:
    """Everything a start needs; picklable, so that it can go to a worker process."""

    node_counts: tuple
    constraints: str
    target: tuple
    initial_state: tuple
    params: model.CableParams
    ipopt_options: tuple  # (key, value) pairs, user options over the defaults
    safety_margin: float = DEFAULT_SAFETY_MARGIN


def _zero_control_guess(nodes, final_time, initial_state, params):
    """The paper's initial guess: the dynamics under zero control, sampled at the nodes."""
    times = (nodes + 1.0) * final_time / 2.0
    result = solve_ivp(
        lambda t, state: model.state_derivative(state, np.zeros(3), params=params),
        (0.0, final_time), initial_state, t_eval=times, rtol=1e-8, atol=1e-8 * model.STATE_SCALE,
    )
    if not result.success:
        raise RuntimeError(f"initial guess integration failed: {result.message}")
    return result.y.T / model.STATE_SCALE, np.zeros((nodes.size, 3)), final_time / model.TIME_SCALE


def _solve_stage(transcription, bounds, guess):
    start = time.perf_counter()
    result = transcription.solver(x0=transcription.pack(*guess), **bounds)
    stats = transcription.solver.stats()
    return result, stats, time.perf_counter() - start


def _continuation(problem: _Problem, final_time_guess: float, on_stage=None):
    """Solve on each mesh in turn, each stage started from the previous optimum.

    Returns the last stage's (transcription, states_nd, controls_nd, t_f_nd, objective)
    and the stage records; raises :class:`SolverError` if a stage fails.
    """
    user = dict(problem.ipopt_options)
    initial_state = np.array(problem.initial_state)
    stages, previous = [], None
    for node_count in problem.node_counts:
        first = previous is None
        options = {**BASE_IPOPT_OPTIONS, **({} if first else WARM_IPOPT_OPTIONS), **user}
        transcription, build_time = _transcription(node_count, problem.constraints, problem.params, options)
        bounds = transcription.bounds(initial_state, problem.target, problem.safety_margin)
        if first:
            guess = _zero_control_guess(transcription.nodes, final_time_guess, initial_state, problem.params)
        else:
            # The previous optimum is a polynomial in tau: evaluate it on the new nodes.
            old, states_nd, controls_nd, final_time_nd, _ = previous
            guess = (lgl.interpolate(old.nodes, states_nd, transcription.nodes),
                     lgl.interpolate(old.nodes, controls_nd, transcription.nodes), final_time_nd)
        result, stats, solve_time = _solve_stage(transcription, bounds, guess)
        status = stats["return_status"]
        record = {"node_count": node_count, "status": status, "iterations": int(stats["iter_count"]),
                  "build_time": build_time, "solve_time": solve_time}
        if status not in SUCCESS_STATUSES:
            # One retry from the same guess: a first stage with the adaptive barrier
            # update, a warm stage that went astray as IPOPT starts by default.
            fallback = {**BASE_IPOPT_OPTIONS, **(FIRST_STAGE_FALLBACK if first else {}), **user}
            transcription, extra_build = _transcription(node_count, problem.constraints, problem.params, fallback)
            result, stats, extra_solve = _solve_stage(transcription, bounds, guess)
            record.update(first_status=status, status=stats["return_status"],
                          iterations=record["iterations"] + int(stats["iter_count"]),
                          build_time=build_time + extra_build, solve_time=solve_time + extra_solve)
            status = stats["return_status"]
        stages.append(record)
        if on_stage is not None:
            on_stage()
        if status not in SUCCESS_STATUSES:
            raise SolverError(
                f"IPOPT failed at N={node_count} (final-time guess {final_time_guess} s): {status}",
                status=status, stage=node_count,
            )
        states_nd, controls_nd, final_time_nd = transcription.unpack(result["x"])
        previous = (transcription, states_nd, controls_nd, final_time_nd, float(result["f"]))
    return previous, stages


def _run_start(problem: _Problem, final_time_guess: float, on_stage=None) -> dict:
    """One start; a failure is recorded, not raised (the multi-start decides)."""
    record = {"final_time_guess": final_time_guess}
    started = time.perf_counter()
    try:
        (transcription, states_nd, controls_nd, final_time_nd, objective), stages = _continuation(
            problem, final_time_guess, on_stage)
    except SolverError as error:
        record.update(success=False, status=error.status, stage=error.stage,
                      final_time=None, cost=None, wall_time=time.perf_counter() - started)
        return {"record": record, "stages": None}
    cost_time, cost_effort = transcription.costs(controls_nd, final_time_nd)
    record.update(success=True, status=stages[-1]["status"], stage=None,
                  final_time=final_time_nd * model.TIME_SCALE, cost=objective,
                  wall_time=time.perf_counter() - started)
    return {
        "record": record,
        "stages": stages,
        "nodes": transcription.nodes,
        "states": states_nd * model.STATE_SCALE,
        "controls": controls_nd * model.ACCELERATION_SCALE,
        "final_time": final_time_nd * model.TIME_SCALE,
        "cost": objective,
        "cost_time": cost_time,
        "cost_effort": cost_effort,
    }


def _worker_initializer() -> None:
    # Each worker gets a core: one BLAS thread (read when IPOPT's MUMPS and its
    # OpenBLAS load, at the first solver built in this process).
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


# ---------------------------------------------------------------------------
# The public entry point


def _validated(node_counts, constraints, target, initial_state, final_time_guesses, params, processes, progress,
               ipopt_options, safety_margin):
    try:
        counts = tuple(node_counts)
    except TypeError:
        counts = None
    if (not counts or any(isinstance(c, bool) or not isinstance(c, (int, np.integer)) or c < 3 for c in counts)
            or any(b <= a for a, b in zip(counts, counts[1:]))):
        raise ValueError(f"node_counts must be a non-empty increasing sequence of integers >= 3, got {node_counts!r}")
    if constraints not in CONSTRAINT_SETS:
        raise ValueError(f"constraints must be one of {CONSTRAINT_SETS}, got {constraints!r}")
    target = np.asarray(target, dtype=float)
    if target.shape != (2,) or not np.all(np.isfinite(target)):
        raise ValueError(f"target must be a finite (x, y) pair in m, got {target!r}")
    initial_state = np.asarray(initial_state, dtype=float)
    if initial_state.shape != (model.STATE_DIM,) or not np.all(np.isfinite(initial_state)):
        raise ValueError(f"initial_state must be 10 finite numbers (docs/model.md's state), got {initial_state!r}")
    try:
        guesses = tuple(float(g) for g in final_time_guesses)
    except (TypeError, ValueError):
        guesses = ()
    low, high = FINAL_TIME_RANGE
    if not guesses or not all(math.isfinite(g) and low <= g <= high for g in guesses):
        raise ValueError(f"final_time_guesses must be a non-empty sequence of seconds in [{low:g}, {high:g}], got "
                         f"{final_time_guesses!r}")
    if params is None:
        params = model.DEFAULT_PARAMS
    elif not isinstance(params, model.CableParams):
        raise ValueError(f"params must be a towcable_env.model.CableParams or None, got {params!r}")
    if processes is not None and (isinstance(processes, bool) or not isinstance(processes, int) or processes < 1):
        raise ValueError(f"processes must be None or an integer >= 1, got {processes!r}")
    if not isinstance(progress, bool):
        raise ValueError(f"progress must be True or False, got {progress!r}")
    if ipopt_options is None:
        ipopt_options = {}
    elif not isinstance(ipopt_options, dict) or not all(isinstance(k, str) for k in ipopt_options):
        raise ValueError(f"ipopt_options must be a dict of IPOPT option names to values, got {ipopt_options!r}")
    if (isinstance(safety_margin, bool) or not isinstance(safety_margin, (int, float))
            or not math.isfinite(safety_margin) or safety_margin < 0):
        raise ValueError(f"safety_margin must be a finite number of metres >= 0, got {safety_margin!r}")
    problem = _Problem(
        node_counts=tuple(int(c) for c in counts), constraints=constraints, target=tuple(target.tolist()),
        initial_state=tuple(initial_state.tolist()), params=params,
        ipopt_options=tuple(sorted(ipopt_options.items())), safety_margin=float(safety_margin),
    )
    return problem, guesses


def solve_rendezvous(
    *,
    node_counts: Sequence[int] = (30, 50, 70, 90),
    constraints: str = "operational",
    target=model.TARGET_POSITION,
    initial_state=model.INITIAL_STATE,
    final_time_guesses: Sequence[float] = (25.0, 30.0, 35.0, 40.0, 45.0),
    params: model.CableParams | None = None,
    processes: int | None = None,
    progress: bool = True,
    ipopt_options: dict[str, Any] | None = None,
    safety_margin: float = DEFAULT_SAFETY_MARGIN,
) -> RendezvousSolution:
    """Solve the rendezvous problem (docs/model.md) by LGL pseudospectral collocation.

    For each final-time guess (s): the dynamics under zero control give the first
    guess at ``node_counts[0]`` nodes, and each later mesh starts from the
    previous optimum. The best successful start is returned; every start is
    recorded in ``solution.starts``.

    ``constraints="operational"`` (default) adds docs/model.md's operational
    constraints to the paper's control bounds; ``"paper"`` is the paper's bare
    problem. ``processes`` > 1 runs the starts in that many worker processes
    (``spawn``ed: a script calling this needs the ``if __name__ == "__main__":``
    guard). The default, None, runs them here one after another: on the shared
    2-core development machine two workers were no faster (multi-start 20.5 s in
    one process, 19.1 to 23.1 s in two; two continuations run at once each took
    twice as long), see ``benchmarks/bench_pseudospectral.py``. ``ipopt_options`` (names without
    the ``ipopt.`` prefix) override the defaults of every stage. ``safety_margin``
    (m, default 1) raises the operational altitude and pull-out floors above
    docs/model.md's 100 m, so that the optimum, which rides the pull-out bound, still
    meets the environment's exact check when replayed; 0 gives docs/model.md's problem.

    Raises :class:`SolverError` if no start succeeds; ``ValueError`` for invalid
    arguments.
    """
    problem, guesses = _validated(node_counts, constraints, target, initial_state, final_time_guesses, params,
                                  processes, progress, ipopt_options, safety_margin)
    processes = 1 if processes is None else min(processes, len(guesses))
    bar = tqdm(total=len(guesses) * len(problem.node_counts), desc="rendezvous stages", disable=not progress)
    try:
        if processes == 1:
            outcomes = [_run_start(problem, guess, on_stage=lambda: bar.update(1)) for guess in guesses]
        else:
            context = multiprocessing.get_context("spawn")  # no fork of a threaded process
            with concurrent.futures.ProcessPoolExecutor(
                    max_workers=processes, mp_context=context, initializer=_worker_initializer) as pool:
                futures = [pool.submit(_run_start, problem, guess) for guess in guesses]
                for future in concurrent.futures.as_completed(futures):
                    bar.update(len(problem.node_counts))
                outcomes = [future.result() for future in futures]
    finally:
        bar.close()

    starts = [outcome["record"] for outcome in outcomes]
    successful = [outcome for outcome in outcomes if outcome["record"]["success"]]
    if not successful:
        statuses = ", ".join(f"{s['final_time_guess']:g} s: {s['status']} at N={s['stage']}" for s in starts)
        raise SolverError(f"no start solved the {problem.constraints} rendezvous problem ({statuses})",
                          status=starts[0]["status"], stage=starts[0]["stage"], starts=starts)
    best = min(successful, key=lambda outcome: outcome["cost"])
    nodes = best["nodes"]
    return RendezvousSolution(
        nodes=nodes,
        times=(nodes + 1.0) * best["final_time"] / 2.0,
        states=best["states"],
        controls=best["controls"],
        final_time=best["final_time"],
        cost=best["cost"],
        cost_time=best["cost_time"],
        cost_effort=best["cost_effort"],
        stages=best["stages"],
        starts=starts,
        constraints=problem.constraints,
        target=np.array(problem.target),
        initial_state=np.array(problem.initial_state),
        params=problem.params,
    )
