"""The rendezvous optimum on an N-link cable: docs/model.md's problem on :mod:`towcable_env.chain`'s model.

The same problem as :func:`baselines.pseudospectral.solve_rendezvous` solves on two links, in calm air:
minimise ``t_f + 1/2 int |u|^2 dt`` (docs/model.md's units) from the given start to the tip on the target,
every link's rate and the reel's zero at ``t_f`` (the paper's fly-through), under the operational
constraints (the aircraft's altitude and pull-out floors raised by ``safety_margin``, its speed range, the
upper link's length range, the tip above the ground before ``t_f``). The cable is the upper link, reeled,
and ``N - 1`` equal rigid links sharing the lower 500 m; the equations are
:func:`towcable_env.chain.chain_state_derivative`, called once on CasADi symbols.

LGL collocation on segments of the flight, each a fixed fraction of ``t_f`` (:func:`chain_mesh`): the first
tenth in ``2 (N - 1)`` short segments, where the hanging start rings the lower links' zigzag, the rest in three.
The start is the optimum on half as many links (down to the kept two-link optimum), its controls flown on N links
(:func:`refine_links` maps states between link counts): a point that meets the dynamics, so that one warm solve
only mends the ending. From the coarser optimum's states, or from coarser meshes first, IPOPT ended in poor optima
at four links (docs/model.md, "The rendezvous optimum on N links", has the measurements)::

    from baselines.chain_optimum import solve_chain_rendezvous

    solution = solve_chain_rendezvous(4)
    solution.final_time, solution.cost, solution.verify()["max_error_percent"]

The result is a :class:`ChainSolution`: a :class:`baselines.solution.RendezvousSolution` whose states have
``2 N + 6`` entries (:func:`towcable_env.chain.chain_state_names`), re-integrated on the N-link model by
:meth:`ChainSolution.verify`.
"""
from __future__ import annotations

import dataclasses
import functools
import time

import casadi
import numpy as np
from scipy.integrate import solve_ivp
from tqdm.auto import tqdm

from baselines import lgl
from baselines.nlp_solve import SolverError
from baselines.solution import RendezvousSolution
from baselines.solver_defaults import BASE_IPOPT_OPTIONS, DEFAULT_SAFETY_MARGIN, SUCCESS_STATUSES, WARM_IPOPT_OPTIONS
from baselines.transcription import CABLE_LENGTH_RANGE, FINAL_TIME_RANGE, MIN_ALTITUDE, PULL_OUT_ACCELERATION, \
    SPEED_RANGE
from towcable_env import model
from towcable_env.chain import (chain_state_derivative, chain_state_dim, chain_state_from_two_link,
                                chain_state_names, chain_tip_position, links_of_state, make_chain_kinematics)
from towcable_env.validation import integer, real_number

__all__ = ["chain_state_scale", "chain_dynamics_nd", "refine_links", "ChainTranscription", "transcribe_chain", "ChainSolution",
           "solve_chain_rendezvous", "check_mesh", "chain_mesh", "fly_controls", "guess_point",
           "START_LAYER", "SEGMENT_NODES", "CHAIN_IPOPT_OPTIONS", "optimum_table", "TABLE_COLUMNS"]

#: The part of the flight (a fraction of t_f) where the hanging start's transient rings the lower links' zigzag.
START_LAYER = 0.1
#: Every segment's node count N_k.
SEGMENT_NODES = 30
#: IPOPT's options on the chain per ``ending``, over :data:`~baselines.solver_defaults.BASE_IPOPT_OPTIONS`.
#: ``"strict"``: the monotone barrier to ``tol``. At eight links it stalls at a barrier of 1e-5 once J is reached
#: (the dual infeasibility stays at 5e-4 to 1e-2, every step cut by backtracking: 279 iterations in 35 minutes, no
#: convergence). ``"acceptable"``: the adaptive barrier, ending at the acceptable level (constraints and
#: complementarity met to 1e-6, J changing by less than 1e-6 an iteration for 10 iterations, the dual
#: infeasibility below 1e-2), which ends eight links in 65 iterations (233 s) and four in 115; J is then
#: known to about the ending's 1e-6 a step, times the steps left (three links: 6.9e-9 above the strict ending's).
CHAIN_IPOPT_OPTIONS = {
    "strict": {},
    "acceptable": {
        "mu_strategy": "adaptive",
        "acceptable_tol": 1e-2,
        "acceptable_dual_inf_tol": 1e-2,
        "acceptable_constr_viol_tol": 1e-6,
        "acceptable_compl_inf_tol": 1e-6,
        "acceptable_obj_change_tol": 1e-6,
        "acceptable_iter": 10,
    },
}

_casadi_kinematics = make_chain_kinematics(casadi.sin, casadi.cos)


def _ending_options(ending: str) -> dict:
    """``ending``'s :data:`CHAIN_IPOPT_OPTIONS`; ``ValueError`` naming the endings for any other."""
    if ending not in CHAIN_IPOPT_OPTIONS:
        raise ValueError(f"ending must be one of {', '.join(map(repr, CHAIN_IPOPT_OPTIONS))}, got {ending!r}")
    return CHAIN_IPOPT_OPTIONS[ending]


def chain_state_scale(links) -> np.ndarray:
    """Each N-link state entry's scale (docs/model.md's units): lengths 1000 m, speeds 65 m/s, angles 1,
    angular rates ``V0 / L``; at two links :data:`towcable_env.model.STATE_SCALE`."""
    n = integer(links, "links", minimum=2)
    L, V, rate = model.LENGTH_SCALE, model.SPEED_SCALE, 1.0 / model.TIME_SCALE
    return np.array([L, L, *([1.0] * n), L, V, V, *([rate] * n), V])


def refine_links(state, links) -> np.ndarray:
    """N-link state(s) ``(..., 2 links + 6)`` of state(s) on fewer (or as many) links ``(..., 2 M + 6)``: the
    aircraft, the upper link and the reel as they are, each new lower link at the angle and rate of the old
    lower link its middle lies on (a straight link split stays straight)."""
    state = np.asarray(state, dtype=float)
    old, new = links_of_state(state), integer(links, "links", minimum=2)
    if new < old:
        raise ValueError(f"refine_links goes to as many links or more: from {old} to {links!r}")
    middles = (np.arange(new - 1) + 0.5) / (new - 1)  # along the lower cable, 0 at the upper link's end
    source = np.minimum((middles * (old - 1)).astype(int), old - 2)
    angles, rates = state[..., 3:old + 2], state[..., old + 6:2 * old + 5]
    return np.concatenate([state[..., :3], angles[..., source], state[..., old + 2:old + 6], rates[..., source],
                           state[..., -1:]], axis=-1)


@dataclasses.dataclass(frozen=True)
class ChainTranscription:
    """One N-link NLP on LGL segments of equal duration (``segment_node_counts``: each segment's N_k, N_k + 1
    nodes, the edges' nodes duplicated): the unknowns ``z`` are the non-dimensional states (``2 N + 6`` per
    node), controls (3 per node) and the time to go; the initial state and the target enter as bounds."""

    links: int
    segment_node_counts: tuple
    segment_fractions: tuple
    nodes: np.ndarray
    weights: np.ndarray
    solver: casadi.Function
    params: model.CableParams

    @property
    def n(self) -> int:
        return int(sum(self.segment_node_counts) + len(self.segment_node_counts))

    @property
    def segment_starts(self) -> np.ndarray:
        return np.cumsum([0, *(count + 1 for count in self.segment_node_counts[:-1])])

    @property
    def state_dim(self) -> int:
        return chain_state_dim(self.links)

    def pack(self, states_nd, controls_nd, duration_nd) -> np.ndarray:
        return np.concatenate([np.ravel(states_nd), np.ravel(controls_nd), [duration_nd]])

    def unpack(self, z):
        z, n, d = np.asarray(z, dtype=float).ravel(), self.n, self.state_dim
        return z[:d * n].reshape(n, d), z[d * n:(d + 3) * n].reshape(n, 3), float(z[-1])

    def local_times(self, duration: float) -> np.ndarray:
        """The nodes' times (s) after the start for a time to go of ``duration`` (s)."""
        lengths = duration * np.array(self.segment_fractions)
        begins = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
        return np.concatenate([begin + (self.nodes[start:start + count + 1] + 1.0) * length / 2.0
                               for begin, length, start, count in zip(begins, lengths, self.segment_starts,
                                                                      self.segment_node_counts)])

    def bounds(self, initial_state, target, safety_margin: float) -> dict:
        """``lbx, ubx, lbg, ubg`` (non-dimensional) from this start to this target."""
        n, d, links, L = self.n, self.state_dim, self.links, model.LENGTH_SCALE
        scale = chain_state_scale(links)
        floor = model.GROUND_HEIGHT + MIN_ALTITUDE + safety_margin
        lower, upper = np.full((n, d), -np.inf), np.full((n, d), np.inf)
        lower[0] = upper[0] = np.asarray(initial_state, dtype=float) / scale
        lower[-1, links + 5:] = upper[-1, links + 5:] = 0.0  # every link's rate and the reel's at t_f
        lower[1:, 1] = floor / L
        lower[1:, links + 2], upper[1:, links + 2] = np.array(CABLE_LENGTH_RANGE) / L
        control = np.tile(model.CONTROL_BOUNDS / model.ACCELERATION_SCALE, (n, 1))
        times = np.array(FINAL_TIME_RANGE) / model.TIME_SCALE
        tip = np.asarray(target, dtype=float) / L
        speeds = (np.array(SPEED_RANGE) / model.SPEED_SCALE) ** 2
        continuity = np.zeros(d * (len(self.segment_node_counts) - 1))
        lbg = np.concatenate([np.zeros(d * n), continuity, tip, np.full(n - 2, model.GROUND_HEIGHT / L),
                              np.full(n - 1, speeds[0]), np.full(n - 1, floor / L)])
        ubg = np.concatenate([np.zeros(d * n), continuity, tip, np.full(n - 2, np.inf), np.full(n - 1, speeds[1]),
                              np.full(n - 1, np.inf)])
        return {"lbx": self.pack(lower, -control, times[0]), "ubx": self.pack(upper, control, times[1]),
                "lbg": lbg, "ubg": ubg}

    def costs(self, controls_nd, duration_nd) -> tuple[float, float]:
        """Time term ``t_f / (L/V0)`` and effort term ``1/2 int |u_nd|^2 dt_nd`` by LGL quadrature."""
        halves = np.repeat(duration_nd * np.array(self.segment_fractions) / 2.0,
                           np.array(self.segment_node_counts) + 1)
        return duration_nd, 0.5 * float((halves * self.weights) @ np.sum(np.square(controls_nd), axis=1))

    def solution(self, result, initial_state, target, stages: list, initial_time: float = 0.0) -> "ChainSolution":
        """The :class:`ChainSolution` (SI) of IPOPT's ``result`` (``x``, ``f``), flown from ``initial_state`` at
        ``initial_time`` (s)."""
        states_nd, controls_nd, duration_nd = self.unpack(result["x"])
        cost_time, cost_effort = self.costs(controls_nd, duration_nd)
        duration = duration_nd * model.TIME_SCALE
        return ChainSolution(
            nodes=self.nodes.copy(), times=initial_time + self.local_times(duration),
            states=states_nd * chain_state_scale(self.links), controls=controls_nd * model.ACCELERATION_SCALE,
            final_time=initial_time + duration, cost=float(result["f"]), cost_time=cost_time,
            cost_effort=cost_effort, stages=list(stages), starts=[], constraints="operational",
            target=np.array(target, dtype=float), initial_state=np.array(initial_state, dtype=float),
            params=self.params, initial_time=initial_time, segment_starts=self.segment_starts, links=self.links)


def chain_mesh(links, refinement: float = 1.0) -> tuple:
    """The mesh ``((fraction of t_f, N_k), ...)`` of an N-link optimum: the first :data:`START_LAYER` of the
    flight in ``2 (N - 1)`` equal segments, the rest in 3, each of :data:`SEGMENT_NODES` nodes, both counts
    times ``refinement`` (rounded, at least one). The start's segments follow the zigzag, whose frequency grows
    as ``N - 1`` (:func:`towcable_env.chain.highest_link_frequency`); docs/model.md gives the measurements."""
    links = integer(links, "links", minimum=2)
    refinement = real_number(refinement, "refinement", above=0.0)
    layer, rest = max(1, round(2 * (links - 1) * refinement)), max(1, round(3 * refinement))
    return ((START_LAYER / layer, SEGMENT_NODES),) * layer + (((1.0 - START_LAYER) / rest, SEGMENT_NODES),) * rest


def check_mesh(mesh) -> tuple[tuple, tuple]:
    """``(fractions, node_counts)`` of a mesh ``((fraction of t_f, N_k), ...)``: fractions > 0 summing to 1 (to
    1e-9), node counts integers >= 2; ``ValueError`` naming the bad entry otherwise."""
    try:
        pairs = [(float(fraction), count) for fraction, count in mesh]
    except (TypeError, ValueError):
        raise ValueError(f"a mesh is a sequence of (fraction of t_f, node count) pairs, got {mesh!r}") from None
    if not pairs or any(not np.isfinite(f) or f <= 0.0 for f, _ in pairs) or abs(sum(f for f, _ in pairs) - 1) > 1e-9:
        raise ValueError(f"a mesh's fractions of t_f must be > 0 and sum to 1, got {[f for f, _ in pairs]}")
    return tuple(f for f, _ in pairs), tuple(integer(c, "a segment's node count", minimum=2) for _, c in pairs)


def chain_dynamics_nd(links: int, params: model.CableParams) -> casadi.Function:
    """``f_nd(x_nd, u_nd)``: the N-link dynamics in docs/model.md's units."""
    d = chain_state_dim(links)
    x, u = casadi.SX.sym("x", d), casadi.SX.sym("u", 3)
    scale = chain_state_scale(links)
    f = chain_state_derivative(x * scale, u * model.ACCELERATION_SCALE, params=params, links=links)
    return casadi.Function("f_chain_nd", [x, u], [f * model.TIME_SCALE / scale], ["x", "u"], ["f"])


@functools.lru_cache(maxsize=None)
def transcribe_chain(links: int, mesh: tuple, params: model.CableParams = model.DEFAULT_PARAMS,
                     warm: bool = False, ending: str = "acceptable", ipopt_options: tuple = ()) -> ChainTranscription:
    """The N-link rendezvous NLP on the LGL segments of ``mesh``, ``((fraction of t_f, N_k), ...)`` (built once
    per process and arguments), IPOPT's options :data:`~baselines.solver_defaults.BASE_IPOPT_OPTIONS` and
    ``ending``'s :data:`CHAIN_IPOPT_OPTIONS`, with ``warm`` also
    :data:`~baselines.solver_defaults.WARM_IPOPT_OPTIONS` (a start near the optimum), and last
    ``ipopt_options``, ``(name, value)`` pairs (hashable: the NLP is kept per arguments), e.g. a re-solve's
    iteration budget."""
    links = integer(links, "links", minimum=2)
    ending_options = _ending_options(ending)
    fractions, counts = check_mesh(mesh)
    d, n, K = chain_state_dim(links), sum(counts) + len(counts), len(counts)
    L, V = model.LENGTH_SCALE, model.SPEED_SCALE
    meshes = [lgl.nodes_and_weights(c) for c in counts]
    z = casadi.MX.sym("z", (d + 3) * n + 1)
    X = casadi.reshape(z[:d * n], d, n)
    U = casadi.reshape(z[d * n:(d + 3) * n], 3, n)
    t_f = z[-1]
    f = chain_dynamics_nd(links, params)
    # Collocation per segment, D X_k = (h / 2) f(X_k, U_k), the states continuous across the edges.
    derivatives, dynamics, continuity, effort, column = [], [], [], 0, 0
    for k, (nodes, weights) in enumerate(meshes):
        size = counts[k] + 1
        Xk, Uk = X[:, column:column + size], U[:, column:column + size]
        derivatives.append(casadi.vec(casadi.mtimes(Xk, lgl.differentiation_matrix(nodes).T)))
        half = t_f * fractions[k] / 2  # the segment's half-length, non-dimensional
        dynamics.append(casadi.vec(half * f.map(size)(Xk, Uk)))
        effort += 0.5 * half * casadi.dot(casadi.sum1(Uk ** 2).T, casadi.DM(weights))
        if k < K - 1:
            continuity.append(Xk[:, -1] - X[:, column + size])
        column += size
    derivative, dynamic = casadi.vertcat(*derivatives), casadi.vertcat(*dynamics)
    lower_link = params.lower_link_length / L
    rows = [X[i, :] for i in range(d)]  # the kinematics index a state by entry: here each entry's row over the nodes
    xs, ys, _, _ = _casadi_kinematics(rows, links, lower_link)
    tip_end = casadi.vertcat(xs[-1][0, n - 1], ys[-1][0, n - 1])
    # The operational constraints at nodes 1..n-1 (node 0 is the start; the tip at the last is on the target).
    tip_height = casadi.vec(ys[-1][0, 1:n - 1])
    speed_squared = casadi.vec(X[links + 3, 1:] ** 2 + X[links + 4, 1:] ** 2)
    descent = casadi.fmin(X[links + 4, 1:] * V, 0.0)
    pull_out = casadi.vec((X[1, 1:] * L - descent ** 2 / (2 * PULL_OUT_ACCELERATION)) / L)
    groups = [*continuity, tip_end, tip_height, speed_squared, pull_out]
    constraints = casadi.vertcat(derivative - dynamic, *groups)
    objective = t_f + effort
    # The Jacobian by groups, as baselines.transcription assembles it: the dense D X terms apart from the mapped
    # dynamics, whose colouring they would otherwise spoil.
    jacobian = casadi.vertcat(casadi.jacobian(derivative, z) - casadi.jacobian(dynamic, z),
                              *[casadi.jacobian(group, z) for group in groups])
    p = casadi.MX.sym("p", 0)
    options = {"print_time": False, "jac_g": casadi.Function("jac_g", [z, p], [constraints, jacobian],
                                                             ["x", "p"], ["g", "jac_g_x"])}
    ipopt = {**BASE_IPOPT_OPTIONS, **ending_options, **(WARM_IPOPT_OPTIONS if warm else {}), **dict(ipopt_options)}
    options.update({f"ipopt.{k}": v for k, v in ipopt.items()})
    solver = casadi.nlpsol(f"chain_{links}_{len(counts)}_segments_{sum(counts)}", "ipopt",
                           {"x": z, "f": objective, "g": constraints}, options)
    return ChainTranscription(links, counts, fractions, np.concatenate([m[0] for m in meshes]),
                              np.concatenate([m[1] for m in meshes]), solver, params)


def fly_controls(solution, links: int, params: model.CableParams, initial_state, times, rtol: float,
                 what: str) -> np.ndarray:
    """The states ``(len(times), 2 links + 6)`` of the N-link flight from ``initial_state`` at ``times[0]`` under
    ``solution``'s interpolated controls (DOP853, relative tolerance ``rtol``, absolute ``rtol`` times each state's
    scale); ``RuntimeError`` naming ``what`` if the integration fails."""
    def rhs(t, x):
        return chain_state_derivative(x, solution.control_at(t), params=params, links=links)

    times = np.asarray(times, dtype=float)
    flown = solve_ivp(rhs, (times[0], times[-1]), initial_state, method="DOP853", rtol=rtol,
                      atol=rtol * chain_state_scale(links), dense_output=True)
    if not flown.success:
        raise RuntimeError(f"{what} failed: {flown.message}")
    return flown.sol(times).T  # the mesh's edge nodes appear twice: t_eval would refuse them


@dataclasses.dataclass
class ChainSolution(RendezvousSolution):
    """A :class:`~baselines.solution.RendezvousSolution` on ``links`` links: ``states`` ``(n, 2 links + 6)``."""

    links: int = 2

    def verify(self, rtol: float = 1e-10) -> dict:
        """Re-integrate the N-link dynamics under the interpolated controls (DOP853, relative tolerance
        ``rtol``, absolute ``rtol`` times each state's scale): ``error_percent`` (per state, the largest
        difference from the nodes' states in percent of its range over the nodes), ``max_error_percent``,
        ``tip_miss`` (m, the integrated tip's distance from the target at t_f) and ``states``."""
        rtol = real_number(rtol, "rtol", above=0.0, maximum=0.5)
        scale = chain_state_scale(self.links)
        integrated = fly_controls(self, self.links, self.params, self.initial_state, self.times, rtol, "re-integration")
        spread = np.ptp(self.states, axis=0)
        spread = np.where(spread > 0, spread, scale)
        percent = 100.0 * np.max(np.abs(integrated - self.states), axis=0) / spread
        tip = chain_tip_position(integrated[-1], self.links, self.params)
        return {"error_percent": dict(zip(chain_state_names(self.links), percent.tolist())),
                "max_error_percent": float(percent.max()),
                "tip_miss": float(np.linalg.norm(tip - self.target)), "states": integrated}


def guess_point(transcription: ChainTranscription, guess: RendezvousSolution, initial_state, fly: bool = False,
                start_time: float | None = None) -> np.ndarray:
    """``guess`` at the transcription's nodes, from ``start_time`` (s; default its own start) to its end: its
    controls, and its states refined to the transcription's links (:func:`refine_links`), the first
    ``initial_state``, or with ``fly`` the states of the N-link flight from ``initial_state`` under its
    controls (a point that meets the dynamics, so that the solve only mends the ending)."""
    start_time = guess.initial_time if start_time is None else start_time
    duration = guess.final_time - start_time
    times = start_time + transcription.local_times(duration)
    links = transcription.links
    if fly:
        states = fly_controls(guess, links, transcription.params, initial_state, times, 1e-10,
                              f"the guess's flight on {links} links")
    else:
        states = refine_links(guess.state_at(times), links)
        states[0] = initial_state
    return transcription.pack(states / chain_state_scale(links), guess.control_at(times) / model.ACCELERATION_SCALE,
                              duration / model.TIME_SCALE)


def _coarser_guess(links: int, params, safety_margin, ending, progress) -> RendezvousSolution:
    """The optimum on half as many links (two: the kept two-link optimum), the start of ``links``'."""
    if links <= 4:
        from baselines.optimum_cache import nominal_optimum

        return nominal_optimum(params=params, safety_margin=safety_margin)
    return solve_chain_rendezvous(max(2, links // 2), params=params, safety_margin=safety_margin, ending=ending,
                                  progress=progress)


def solve_chain_rendezvous(cable_links: int, *, meshes=None, target=model.TARGET_POSITION,
                           initial_state=None, params: model.CableParams | None = None,
                           safety_margin: float = DEFAULT_SAFETY_MARGIN, guess: RendezvousSolution | None = None,
                           ending: str = "acceptable", progress: bool = True) -> ChainSolution:
    """The calm-air rendezvous optimum on ``cable_links`` links (the module's docstring).

    ``initial_state``: an N-link state (``2 N + 6``) or a two-link one (10: every lower link at its lower
    link's angle, :func:`towcable_env.chain.chain_state_from_two_link`); default: the paper's start, every link
    hanging. ``guess``: a solution on as many links or fewer to start from, its final time the first stage's:
    one on fewer links is flown under its controls on N links from ``initial_state``, one on as many read at the
    new nodes (default: the optimum on half as many
    links from the paper's start, down to the kept two-link optimum, whatever ``initial_state`` and
    ``target``). ``meshes``: the stages, each a mesh of :func:`check_mesh`'s form, each stage from the last
    (default: one, :func:`chain_mesh`). ``ending``: IPOPT's ending, ``"acceptable"`` or ``"strict"``
    (:data:`CHAIN_IPOPT_OPTIONS`; the optimum on fewer links that starts it ends as this one).
    ``solution.stages`` records each stage's mesh, IPOPT's status, iterations and solve time (s).
    ``SolverError`` (IPOPT's status) if a stage fails; ``ValueError`` for bad arguments.
    """
    links = integer(cable_links, "cable_links", minimum=2)
    params = params or model.DEFAULT_PARAMS
    meshes = (chain_mesh(links),) if meshes is None else meshes
    meshes = tuple(tuple((float(f), int(c)) for f, c in zip(*check_mesh(mesh))) for mesh in meshes)
    if not meshes:
        raise ValueError("meshes must name at least one mesh, got ()")
    safety_margin = real_number(safety_margin, "safety_margin", minimum=0.0)
    start = model.INITIAL_STATE if initial_state is None else np.asarray(initial_state, dtype=float)
    if start.shape == (10,) and links != 2:
        start = chain_state_from_two_link(start, links)
    if start.shape != (chain_state_dim(links),) or not np.all(np.isfinite(start)):
        raise ValueError(f"initial_state must be {chain_state_dim(links)} finite entries for {links} links (or a "
                         f"two-link state of 10), got shape {start.shape}")
    target = np.asarray(target, dtype=float)
    _ending_options(ending)  # a bad ending fails before the coarser optimum is solved
    previous = _coarser_guess(links, params, safety_margin, ending, progress) if guess is None else guess
    stages = []
    for k, mesh in enumerate(tqdm(meshes, desc=f"{links}-link optimum stages", disable=not progress)):
        transcription = transcribe_chain(links, mesh, params, warm=True, ending=ending)
        # A guess on fewer links is flown (its states do not meet this cable's dynamics); one on as many is read.
        z0 = guess_point(transcription, previous, start, fly=links_of_state(previous.states) < links)
        began = time.perf_counter()
        result = transcription.solver(x0=z0, **transcription.bounds(start, target, safety_margin))
        stats = transcription.solver.stats()
        stages.append({"mesh": mesh, "status": stats["return_status"], "iterations": stats["iter_count"],
                       "solve_time": time.perf_counter() - began})
        if stats["return_status"] not in SUCCESS_STATUSES:
            raise SolverError(f"the {links}-link rendezvous on segments {mesh} failed: {stats['return_status']} "
                              f"after {stats['iter_count']} iterations", status=stats["return_status"],
                              stage=sum(c for _, c in mesh))
        previous = transcription.solution(result, start, target, stages)
    return previous


#: ``python -m baselines.chain_optimum``'s table, one row per link count.
TABLE_COLUMNS = ("links", "final_time_s", "cost_J", "cost_time", "cost_effort", "segments", "nodes", "unknowns",
                 "iterations", "solve_time_s", "reintegration_max_error_percent", "reintegration_tip_miss_m",
                 "refined_final_time_s", "refined_cost_J", "refined_segments")
DEFAULT_TABLE = "docs/results/chain_optimum.csv"


def optimum_table(links=(2, 4, 8), refine: bool = True, progress: bool = True) -> list[dict]:
    """One row per link count: the optimum on :func:`chain_mesh`, its re-integration (:meth:`ChainSolution.verify`)
    and, with ``refine``, the optimum on the mesh refined 1.5 times (solved from the same start), so that a reader
    sees J and t_f converged. Each count starts from the previous one's optimum when that has at least half as many links."""
    rows, previous = [], None
    for count in links:
        count = integer(count, "links", minimum=2)
        guess = previous if previous is not None and 2 * previous.links >= count else None
        solution = solve_chain_rendezvous(count, guess=guess, progress=progress)
        check = solution.verify()
        row = {"links": count, "final_time_s": solution.final_time, "cost_J": solution.cost,
               "cost_time": solution.cost_time, "cost_effort": solution.cost_effort,
               "segments": len(solution.segment_starts), "nodes": solution.nodes.size,
               "unknowns": solution.nodes.size * (chain_state_dim(count) + 3) + 1,
               "iterations": sum(stage["iterations"] for stage in solution.stages),
               "solve_time_s": sum(stage["solve_time"] for stage in solution.stages),
               "reintegration_max_error_percent": check["max_error_percent"],
               "reintegration_tip_miss_m": check["tip_miss"],
               "refined_final_time_s": float("nan"), "refined_cost_J": float("nan"), "refined_segments": 0}
        if refine:
            mesh = chain_mesh(count, refinement=1.5)
            # From the same start as the first, not from it: two independent solves on two meshes agree or not.
            refined = solve_chain_rendezvous(count, meshes=(mesh,), guess=guess, progress=progress)
            row.update(refined_final_time_s=refined.final_time, refined_cost_J=refined.cost, refined_segments=len(mesh))
        rows.append(row)
        previous = solution
    return rows


def main(argv=None) -> None:
    """``python -m baselines.chain_optimum [--links 2 4 8] [--no-refine] [--output PATH]``: the table of t_f and J
    against the link count, written atomically, and printed."""
    import argparse

    from towcable_env.files import write_rows_atomically

    parser = argparse.ArgumentParser(prog="python -m baselines.chain_optimum", description=__doc__.splitlines()[0])
    parser.add_argument("--links", type=int, nargs="+", default=[2, 4, 8])
    parser.add_argument("--no-refine", action="store_true", help="leave out the 1.5x refined mesh's solve")
    parser.add_argument("--output", default=DEFAULT_TABLE)
    arguments = parser.parse_args(argv)
    rows = optimum_table(arguments.links, refine=not arguments.no_refine)
    write_rows_atomically(arguments.output, rows, TABLE_COLUMNS)
    print("| links | t_f (s) | J | refined t_f (s) | refined J | re-integration (max %) | unknowns | solve (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for row in rows:
        print(f"| {row['links']} | {row['final_time_s']:.4f} | {row['cost_J']:.6f} | {row['refined_final_time_s']:.4f} "
              f"| {row['refined_cost_J']:.6f} | {row['reintegration_max_error_percent']:.2g} | {row['unknowns']} | "
              f"{row['solve_time_s']:.0f} |")
    print(f"wrote {arguments.output}")


if __name__ == "__main__":
    main()
