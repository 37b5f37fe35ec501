"""The soft-touchdown optimum (touchdown="soft"): its arguments, accuracy, replay and tracking in CableDelivery-v0."""
import math
from pathlib import Path

import numpy as np
import pytest

import towcable_env  # noqa: F401  (registers the ids)
from baselines.experiment import fly
from baselines.lqr import LQRPolicy
from baselines.pseudospectral import solve_rendezvous
from baselines.solution import RendezvousSolution
from baselines.transcription import SOFT_FREE_FRACTIONS
from towcable_env import model

SHIPPED_SOFT_OPTIMUM = Path(__file__).resolve().parents[1] / "agents" / "trained" / "solution_soft5.npz"


@pytest.fixture(scope="module")
def soft():
    return RendezvousSolution.load(SHIPPED_SOFT_OPTIMUM)


def _tip_speed(state):
    return float(np.linalg.norm(model.tip_velocity(state)))


def _fly(policy, gusts):
    return fly(policy, "policy", gusts=gusts, env_id="CableDelivery-v0").info


@pytest.mark.parametrize("kwargs, match", [
    ({"touchdown": "gentle"}, "touchdown must be one of"),
    ({"touchdown": "soft", "max_touchdown_speed": -1.0}, "max_touchdown_speed"),
    ({"touchdown": "soft", "max_touchdown_speed": 0.0}, "max_touchdown_speed"),
    ({"touchdown": "soft", "max_touchdown_speed": float("nan")}, "max_touchdown_speed"),
    ({"touchdown": "soft", "max_touchdown_speed": "5"}, "max_touchdown_speed"),
    ({"touchdown": "fly-through", "max_touchdown_speed": 5.0}, "applies to touchdown='soft' only"),
    ({"touchdown": "soft", "max_touchdown_speed": 5.0, "speed_margin": 5.0}, "speed_margin must be below"),
    ({"touchdown": "soft", "max_touchdown_speed": 5.0, "speed_margin": -0.1}, "speed_margin"),
])
def test_bad_touchdown_arguments_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        solve_rendezvous(progress=False, **kwargs)


def test_free_segment_parts_cover_it():
    assert math.fsum(SOFT_FREE_FRACTIONS) == pytest.approx(1.0, abs=1e-15)
    assert min(SOFT_FREE_FRACTIONS) > 0


def test_soft_optimum_meets_its_terminal_conditions_and_reintegrates(soft):
    assert soft.touchdown == "soft" and soft.max_touchdown_speed == pytest.approx(4.5)  # 5 m/s less the 0.5 margin
    final = soft.states[-1]
    assert np.linalg.norm(model.tip_position(final) - soft.target) < 1e-6
    assert _tip_speed(final) <= 4.5 + 2e-5  # IPOPT met it to 4.7e-6 m/s (its tolerance on the squared speed)
    assert np.max(np.abs(final[7:])) > 0.01  # the rates are free: not the fly-through's zeros
    check = soft.verify()
    assert check["max_error_percent"] < 0.01  # reached 0.0014 % (issue bar 0.1 %)
    assert check["tip_miss"] < 1e-5


def test_warm_solve_from_the_shipped_soft_optimum_stays_there(soft):
    again = solve_rendezvous(touchdown="soft", max_touchdown_speed=5.0, node_counts=(90,), guess=soft,
                             progress=False)
    assert again.cost == pytest.approx(soft.cost, abs=1e-7)
    assert again.final_time == pytest.approx(soft.final_time, abs=1e-4)


def test_soft_optimum_replayed_in_calm_air_delivers(soft):
    info = _fly(soft.as_policy(), "none")
    assert info["is_success"]
    assert info["touchdown_speed"] <= 5.0  # reached 4.53 m/s
    assert info["miss_distance"] < 0.3  # reached 0.07 m


def test_tracked_soft_optimum_delivers_through_the_paper_gusts(soft):
    policy = LQRPolicy(soft, terminal_tip_weight=1e6, terminal_tip_velocity_weight=1e4)
    info = _fly(policy, "paper")
    assert info["is_success"]
    assert info["miss_distance"] < 0.05 and info["touchdown_speed"] <= 5.0  # reached 0.00 m, 4.50 m/s


def test_soft_nmpc_delivers_through_the_paper_gusts(soft):
    from baselines.mpc import NMPCPolicy

    policy = NMPCPolicy(touchdown="soft", max_touchdown_speed=5.0, nominal=soft)
    info = _fly(policy, "paper")
    assert info["is_success"]
    assert info["miss_distance"] < 0.01 and info["touchdown_speed"] <= 5.0  # reached 0.0002 m, 4.50 m/s
    assert policy.solve_statistics()["solves"] >= 40  # it re-solved all the way down (51 here)


def test_nmpc_refuses_a_nominal_of_the_other_touchdown(soft):
    from baselines.mpc import NMPCPolicy

    with pytest.raises(ValueError, match="nominal is a 'soft' optimum"):
        NMPCPolicy(nominal=soft)


def test_summary_counts_and_intervals():
    from baselines.delivery import rows_csv, summarize

    rows = [{"policy": "a", "seed": -1, "success": True, "miss_m": 0.5, "touchdown_speed_m_s": 4.0, "cost_J": 4.0,
             "end_s": 50.0, "end": "touchdown", "wall_s": 1.0}]
    rows += [{"policy": "a", "seed": seed, "success": seed < 3, "miss_m": float(seed), "touchdown_speed_m_s": 4.0 + seed,
              "cost_J": 4.0 + seed, "end_s": 50.0, "end": "touchdown", "wall_s": 2.0} for seed in range(4)]
    (entry,) = summarize(rows)
    assert entry["episodes"] == 4 and entry["success_rate"] == 0.75
    assert entry["success_low"] == pytest.approx(0.1941, abs=1e-4) and entry["success_high"] == pytest.approx(0.9937, abs=1e-4)
    assert entry["mean_J_successes"] == pytest.approx(5.0) and entry["median_miss_m"] == pytest.approx(1.5)
    assert entry["paper_success"] and entry["paper_miss_m"] == 0.5 and entry["wall_s_per_episode"] == 2.0
    assert rows_csv(rows[:1], list(rows[0])).splitlines()[1] == "a,-1,True,0.5,4,4,50,touchdown,1"


def test_tradeoff_row_of_the_shipped_soft_optimum(soft):
    from baselines.delivery import tradeoff_row

    row = tradeoff_row(soft, 5.0)
    assert row["touchdown"] == "soft" and row["limit_m_s"] == 5.0
    assert row["touchdown_speed_m_s"] == pytest.approx(4.5, abs=2e-5)
    assert row["cost_J"] == soft.cost and row["max_cable_m"] > 1400.0  # it reels out to about 1500 m
