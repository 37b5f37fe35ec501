"""The LGL pseudospectral rendezvous optimum (``baselines/pseudospectral.py``).

Coarse meshes keep this fast; the full N = 30 -> 90 multi-start is in
``benchmarks/bench_pseudospectral.py``.
"""
import dataclasses

import casadi
import numpy as np
import pytest

from baselines import lgl
from baselines.nlp_solve import SolverError
from baselines.pseudospectral import solve_rendezvous
from baselines.solution import RendezvousSolution
from baselines.transcription import MIN_ALTITUDE
from baselines.transcription import tip_nd
from towcable_env import model

# IPOPT stops at a scaled constraint violation of tol = 1e-8 and relaxes bounds by
# bound_relax_factor = 1e-8 (relative), both in the NLP's non-dimensional units:
# allow 5e-8 there, i.e. 5e-5 m on lengths.
ND_TOLERANCE = 5e-8
LENGTH_TOLERANCE = ND_TOLERANCE * model.LENGTH_SCALE


@pytest.fixture(scope="module")
def coarse():
    """One start, N = 20: converges in ~0.3 s (to a coarse local optimum)."""
    return solve_rendezvous(node_counts=(20,), final_time_guesses=(33.0,), processes=1, progress=False)


@pytest.fixture(scope="module")
def refined():
    """Continuation 30 -> 50 from one guess: the smallest meshes that pass the paper's check."""
    return solve_rendezvous(node_counts=(30, 50), final_time_guesses=(33.0,), processes=1, progress=False)


def test_coarse_solve_converges_with_records(coarse):
    assert coarse.constraints == "operational"
    assert coarse.states.shape == (21, 10) and coarse.controls.shape == (21, 3)
    np.testing.assert_array_equal(coarse.nodes, lgl.lgl_nodes(20))
    np.testing.assert_allclose(coarse.times, (coarse.nodes + 1) * coarse.final_time / 2, rtol=0, atol=1e-12)
    [stage] = coarse.stages
    assert stage["node_count"] == 20 and stage["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert stage["iterations"] > 0 and stage["build_time"] > 0 and stage["solve_time"] > 0
    [start] = coarse.starts
    assert start["final_time_guess"] == 33.0 and start["success"]
    assert start["final_time"] == coarse.final_time and start["cost"] == coarse.cost


def test_coarse_solve_meets_boundary_conditions(coarse):
    np.testing.assert_array_equal(coarse.states[0], model.INITIAL_STATE)  # fixed variables
    np.testing.assert_array_equal(coarse.states[-1, 7:], 0.0)  # theta1d = theta2d = ld = 0
    tip = model.tip_position(coarse.states[-1])
    np.testing.assert_allclose(tip, model.TARGET_POSITION, rtol=0, atol=LENGTH_TOLERANCE)


def test_coarse_solve_meets_operational_constraints(coarse):
    states, controls = coarse.states, coarse.controls
    bound = model.CONTROL_BOUNDS * (1 + ND_TOLERANCE)
    assert np.all(np.abs(controls) <= bound)
    altitude = states[:, 1] - model.GROUND_HEIGHT
    assert altitude.min() >= MIN_ALTITUDE - LENGTH_TOLERANCE
    assert model.pull_out_margin(states).min() >= MIN_ALTITUDE - LENGTH_TOLERANCE
    assert model.tip_position(states)[:, 1].min() >= model.GROUND_HEIGHT - LENGTH_TOLERANCE
    assert states[:, 4].min() >= 10.0 - LENGTH_TOLERANCE and states[:, 4].max() <= 3000.0 + LENGTH_TOLERANCE
    speed = np.hypot(states[:, 5], states[:, 6])
    speed_tolerance = ND_TOLERANCE * model.SPEED_SCALE
    assert speed.min() >= 30.0 - speed_tolerance and speed.max() <= 120.0 + speed_tolerance


def test_coarse_solve_satisfies_the_collocated_dynamics(coarse):
    # D X_nd = (t_f_nd / 2) f_nd(X, U), recomputed here from the NumPy model.
    D = lgl.differentiation_matrix(coarse.nodes)
    scale = model.STATE_SCALE
    f_nd = model.state_derivative(coarse.states, coarse.controls) * model.TIME_SCALE / scale
    residual = D @ (coarse.states / scale) - coarse.final_time / model.TIME_SCALE / 2 * f_nd
    assert np.max(np.abs(residual)) < ND_TOLERANCE


def test_cost_is_the_time_term_plus_the_quadrature_of_the_effort(coarse):
    weights = lgl.lgl_weights(20)
    final_time_nd = coarse.final_time / model.TIME_SCALE
    effort = 0.5 * final_time_nd / 2 * weights @ np.sum((coarse.controls / model.ACCELERATION_SCALE) ** 2, axis=1)
    assert coarse.cost_time == pytest.approx(final_time_nd, rel=1e-14)
    assert coarse.cost_effort == pytest.approx(effort, rel=1e-12)
    assert coarse.cost == pytest.approx(coarse.cost_time + coarse.cost_effort, rel=1e-12)


def test_refined_solution_passes_the_papers_reintegration_check(refined):
    assert [stage["node_count"] for stage in refined.stages] == [30, 50]
    check = refined.verify()
    # The paper: LGL solution and re-integrated controls differ by at most 1.04 %; here
    # 0.44 % and a tip 4e-4 m off at N = 50.
    assert check["max_error_percent"] < 0.6
    assert check["tip_miss"] < 1e-3
    assert set(check["error_percent"]) == set(model.STATE_NAMES)
    np.testing.assert_allclose(check["states"][0], model.INITIAL_STATE)


def test_interpolants_hit_the_nodes_and_clip_time(coarse):
    np.testing.assert_allclose(coarse.state_at(coarse.times), coarse.states, rtol=0, atol=1e-9)
    np.testing.assert_allclose(coarse.control_at(coarse.times), coarse.controls, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(coarse.state_at(-5.0), coarse.states[0])
    np.testing.assert_array_equal(coarse.control_at(coarse.final_time + 1.0), coarse.controls[-1])
    assert coarse.state_at(np.zeros((2, 3))).shape == (2, 3, 10)


def test_symbolic_tip_matches_the_model():
    states = np.array([model.INITIAL_STATE, [10.0, -200.0, 0.3, -0.2, 700.0, 60.0, -5.0, 0.01, 0.0, 1.0]])
    symbol = casadi.SX.sym("s", 10, 2)
    tip = casadi.Function("tip", [symbol], [tip_nd(symbol, model.DEFAULT_PARAMS.lower_link_length)])
    np.testing.assert_allclose(np.array(tip(states.T)).T, model.tip_position(states), rtol=1e-15, atol=1e-12)


def test_paper_problem_has_only_the_control_bounds():
    solution = solve_rendezvous(node_counts=(20,), constraints="paper", final_time_guesses=(33.0,), processes=1,
                                progress=False)
    assert solution.constraints == "paper"
    assert np.all(np.abs(solution.controls) <= model.CONTROL_BOUNDS * (1 + ND_TOLERANCE))
    np.testing.assert_allclose(model.tip_position(solution.states[-1]), model.TARGET_POSITION, atol=LENGTH_TOLERANCE)
    # Unconstrained by the operational limits, this optimum flies the aircraft
    # lower than they allow (docs/model.md: through the ground).
    assert model.pull_out_margin(solution.states).min() < MIN_ALTITUDE


def test_impossible_target_raises_solver_error():
    # 100 km in at most 300 s needs more than the 120 m/s the operational problem allows.
    with pytest.raises(SolverError) as raised:
        solve_rendezvous(node_counts=(10,), final_time_guesses=(33.0,), target=(100000.0, -1500.0), processes=1,
                         progress=False, ipopt_options={"max_iter": 100})
    error = raised.value
    assert isinstance(error, RuntimeError)
    assert error.status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level") and error.status
    assert error.stage == 10
    assert len(error.starts) == 1 and not error.starts[0]["success"]
    assert error.status in str(error)


def test_save_load_round_trip(tmp_path, coarse):
    path = tmp_path / "optimum.npz"
    coarse.save(path)
    loaded = RendezvousSolution.load(path)
    for name in ("nodes", "times", "states", "controls", "target", "initial_state"):
        assert np.array_equal(getattr(loaded, name), getattr(coarse, name)), name
    for name in ("final_time", "cost", "cost_time", "cost_effort", "constraints", "stages", "starts", "params"):
        assert getattr(loaded, name) == getattr(coarse, name), name
    with np.load(path, allow_pickle=False) as data:  # no object arrays in the file
        assert all(data[key].dtype != object for key in data.files)


def test_multi_start_in_worker_processes_keeps_the_best():
    solution = solve_rendezvous(node_counts=(20,), final_time_guesses=(30.0, 36.0), processes=2, progress=False)
    assert [start["final_time_guess"] for start in solution.starts] == [30.0, 36.0]
    costs = [start["cost"] for start in solution.starts if start["success"]]
    assert solution.cost == min(costs)


@pytest.mark.parametrize(
    "arguments, message",
    [
        ({"node_counts": ()}, "node_counts"),
        ({"node_counts": (50, 30)}, "node_counts"),
        ({"node_counts": (2,)}, "node_counts"),
        ({"constraints": "strict"}, "constraints must be one of"),
        ({"target": (1.0, 2.0, 3.0)}, "target"),
        ({"initial_state": np.zeros(9)}, "initial_state"),
        ({"final_time_guesses": (30.0, -1.0)}, "final_time_guesses"),
        ({"final_time_guesses": ()}, "final_time_guesses"),
        ({"final_time_guesses": (500.0,)}, r"final_time_guesses must be .* in \[0.1, 300\]"),
        ({"params": {"gravity": 9.81}}, "params"),
        ({"processes": 0}, "processes"),
        ({"progress": "yes"}, "progress"),
        ({"ipopt_options": [("tol", 1e-6)]}, "ipopt_options"),
    ],
)
def test_invalid_arguments_raise_value_error(arguments, message):
    with pytest.raises(ValueError, match=message):
        solve_rendezvous(**arguments)


def test_unknown_argument_is_rejected():
    with pytest.raises(TypeError):
        solve_rendezvous(node_count=(20,))


@pytest.mark.parametrize("touchdown, bound", [("fly-through", None), ("soft", 4.5), ("soft", float("inf"))])
def test_touchdown_speed_bound_round_trips(tmp_path, coarse, touchdown, bound):
    """None (no bound: the fly-through) and inf (a soft ending with the speed free) stay apart."""
    path = tmp_path / "optimum.npz"
    dataclasses.replace(coarse, touchdown=touchdown, max_touchdown_speed=bound).save(path)
    assert RendezvousSolution.load(path).max_touchdown_speed == bound


def test_a_file_from_before_the_speed_bound_loads_without_one(tmp_path, coarse):
    path = tmp_path / "optimum.npz"
    coarse.save(path)
    with np.load(path, allow_pickle=False) as data:
        contents = {name: data[name] for name in data.files if name not in ("touchdown", "max_touchdown_speed")}
    np.savez(path, **contents)
    loaded = RendezvousSolution.load(path)
    assert loaded.touchdown == "fly-through" and loaded.max_touchdown_speed is None


def test_worker_processes_run_every_thread_pool_on_one_thread(monkeypatch):
    """Started with two threads asked for, as a user's environment might: the initializer limits every
    library already loaded (NumPy's, SciPy's and CasADi's OpenBLAS) and sets the variables for later ones."""
    import concurrent.futures
    import multiprocessing
    import os

    import threadpoolctl

    from baselines.worker_processes import THREAD_VARIABLES, worker_initializer

    for name in THREAD_VARIABLES:
        monkeypatch.setenv(name, "2")
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                                                initializer=worker_initializer) as pool:
        pools = pool.submit(threadpoolctl.threadpool_info).result()
        variables = [pool.submit(os.getenv, name).result() for name in THREAD_VARIABLES]
    assert any("casadi" in entry["filepath"] for entry in pools), pools
    assert [entry["num_threads"] for entry in pools] == [1] * len(pools), pools
    assert variables == ["1"] * len(THREAD_VARIABLES)
