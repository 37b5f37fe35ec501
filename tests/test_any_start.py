"""The optimum from any start: initial time, known wind, warm starts, the reusable problem.

(``baselines/pseudospectral.py``, ``baselines/transcription.py``.)
"""
from pathlib import Path

import numpy as np
import pytest

from baselines.nlp_solve import SolverError
from baselines.pseudospectral import solve_rendezvous
from baselines.rendezvous_problem import RendezvousProblem
from baselines.solution import RendezvousSolution
from baselines.transcription import INITIAL_LAYER, WindLayout
from towcable_env import model
from towcable_env.gusts import Gust, GustSchedule

SHIPPED_OPTIMUM = Path(__file__).resolve().parents[1] / "agents" / "trained" / "solution.npz"


@pytest.fixture(scope="module")
def problem():
    return RendezvousProblem(20)


def test_default_call_keeps_the_optimum_solved_before_segments_and_initial_times():
    """The shipped optimum was solved by the one-segment code; the default call (one 35 s start) finds it again."""
    shipped = RendezvousSolution.load(SHIPPED_OPTIMUM)
    again = solve_rendezvous(final_time_guesses=(35.0,), progress=False)
    assert again.initial_time == 0.0 and list(again.segment_starts) == [0] and again.wind is None
    assert again.cost == pytest.approx(shipped.cost, abs=1e-9)
    assert again.final_time == pytest.approx(shipped.final_time, abs=1e-6)
    assert np.all(np.abs(again.states - shipped.states) <= 1e-6 * model.STATE_SCALE)


def test_mid_flight_solve_has_absolute_times(problem, solution):
    t0 = 20.0
    start = solution.state_at(t0)
    plan = problem.solve(start, initial_time=t0, guess=solution)
    assert plan.initial_time == t0 and plan.times[0] == t0 and plan.times[-1] == pytest.approx(plan.final_time)
    assert np.all(np.abs(plan.state_at(t0) - start) <= 1e-9 * model.STATE_SCALE)
    np.testing.assert_allclose(plan.state_at(plan.final_time)[7:], 0.0, atol=1e-7)
    # From the optimum's own state at 20 s, the rest of the optimum (Bellman): same touchdown time.
    assert plan.final_time == pytest.approx(solution.final_time, abs=0.01)  # 0.003 s reached
    check = plan.verify()
    assert check["tip_miss"] < 1e-6 and check["max_error_percent"] < 1e-3  # 1e-8 m, 2e-4 % reached
    # Its policy replays from mid-flight: the hold at 20 s is the plan's control there.
    action, _ = plan.as_policy().predict(_observation_at(plan, t0))
    np.testing.assert_allclose(action, np.clip(plan.as_policy().nominal_control(t0) / model.CONTROL_BOUNDS, -1, 1),
                               atol=1e-5)


def _observation_at(solution, t):
    from towcable_env.observation import observation_from_state

    return observation_from_state(solution.state_at(t), t, solution.target).astype(np.float32)


def test_warm_start_from_the_previous_plan_takes_fewer_iterations(problem, solution):
    start = solution.state_at(10.0)
    cold = problem.solve(start, initial_time=10.0)
    warm = problem.solve(start, initial_time=10.0, guess=solution)
    assert warm.cost == pytest.approx(cold.cost, abs=1e-10)  # 3e-13 reached
    assert warm.stages[0]["iterations"] < cold.stages[0]["iterations"]
    assert warm.stages[0]["build_time"] > 0 and warm.stages[0]["solve_time"] > 0


def test_wind_layout_splits_at_gust_edges_and_after_the_start():
    layout = WindLayout.of(GustSchedule.paper(), 0.0, 41.4)
    assert layout.edges == (2.5, 10.0, 15.0, 20.0)  # 2.5 s is both the first onset and the initial layer
    assert [len(active) for active in layout.active] == [0, 1, 0, 1, 0]
    late = WindLayout.of(GustSchedule((Gust((1.0, 0.0), 30.0, 20.0),)), 0.0, 41.4)
    assert late.edges == (INITIAL_LAYER, 30.0)  # the gust's end lies after touchdown
    assert late.matches(GustSchedule((Gust((1.0, 0.0), 30.0, 20.0),)), 45.0)
    assert not late.matches(GustSchedule((Gust((1.0, 0.0), 30.0, 20.0),)), 55.0)


def test_optimum_through_known_gusts_replays_within_ten_micrometres(solution):
    wind = GustSchedule.paper()
    known = solve_rendezvous(node_counts=(60,), wind=wind, guess=solution, progress=False)
    np.testing.assert_allclose(known.segment_edges[:-1], [0.0, 2.5, 10.0, 15.0, 20.0])
    check = known.verify()  # segment by segment, in the wind
    assert check["tip_miss"] < 1e-5 and check["max_error_percent"] < 5e-3  # 8e-7 m, 1.1e-3 % reached
    # The same controls flown in calm air miss: the optimum used the wind it knew.
    calm = RendezvousSolution(**{**{f: getattr(known, f) for f in known.__dataclass_fields__}, "wind": None})
    assert calm.verify()["tip_miss"] > 5.0  # 10.2 m


def test_segmented_solution_round_trips_through_npz(tmp_path, solution):
    known = solve_rendezvous(node_counts=(40,), wind=GustSchedule.paper(), guess=solution, progress=False)
    known.save(tmp_path / "known.npz")
    back = RendezvousSolution.load(tmp_path / "known.npz")
    assert back.wind == known.wind and back.initial_time == known.initial_time
    np.testing.assert_array_equal(back.segment_starts, known.segment_starts)
    times = np.linspace(0.0, known.final_time, 17)
    np.testing.assert_array_equal(back.state_at(times), known.state_at(times))


@pytest.mark.parametrize(
    "arguments, message",
    [({"initial_time": -1.0}, "initial_time"), ({"initial_time": float("nan")}, "initial_time"),
     ({"initial_time": True}, "initial_time"), ({"wind": "paper"}, "wind must be"),
     ({"guess": "last plan"}, "guess must be")],
)
def test_invalid_new_arguments_raise_value_error(arguments, message):
    with pytest.raises(ValueError, match=message):
        solve_rendezvous(node_counts=(10,), final_time_guesses=(33.0,), progress=False, **arguments)


def test_problem_rejects_bad_arguments_and_reports_failures(problem):
    with pytest.raises(ValueError, match="node_count"):
        RendezvousProblem(2)
    with pytest.raises(ValueError, match="final_time_guess"):
        problem.solve(model.INITIAL_STATE, final_time_guess=0.0)
    far = RendezvousProblem(10, ipopt_options={"max_iter": 3})
    with pytest.raises(SolverError) as failure:
        far.solve(model.INITIAL_STATE, target=(100000.0, model.GROUND_HEIGHT))
    assert failure.value.status and failure.value.stage == 10


def test_load_rejects_what_is_not_a_solution(tmp_path, solution):
    solution.save(tmp_path / "good.npz")
    data = (tmp_path / "good.npz").read_bytes()
    (tmp_path / "truncated.npz").write_bytes(data[: len(data) // 2])
    (tmp_path / "empty.npz").write_bytes(b"")
    np.savez(tmp_path / "other.npz", weights=np.ones(3))
    with np.load(tmp_path / "good.npz") as good:
        arrays = dict(good)
    np.savez(tmp_path / "nan.npz", **{**arrays, "states": np.full_like(arrays["states"], np.nan)})
    np.savez(tmp_path / "shape.npz", **{**arrays, "controls": arrays["controls"][:, :2]})
    for name, message in [("truncated", "not a rendezvous solution file"), ("empty", "not a rendezvous solution file"),
                          ("other", r"lacks \['nodes'"), ("nan", "states must be"), ("shape", "controls must be"),
                          ("missing", "not a rendezvous solution file")]:
        with pytest.raises(ValueError, match=message) as error:
            RendezvousSolution.load(tmp_path / f"{name}.npz")
        assert f"{name}.npz" in str(error.value)
