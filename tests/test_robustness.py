"""The robustness study: its cells, its kept results (resumable), its tables and figure."""
import math

import pytest

from agents import robustness
from agents.robustness import markdown_table, robustness_study, summarize
from towcable_env.files import csv_text


def _row(policy, level, physics, seed, success, speed=5.0):
    return {"policy": policy, "turbulence": level, "physics": physics, "seed": seed, "success": success,
            "miss_m": 1.0 + seed, "touchdown": True, "touchdown_speed_m_s": speed, "end_time_s": 40.0,
            "termination_reason": "touchdown", "cost_J": 3.0 + seed}


def test_summary_and_table():
    rows = [_row("a", "none", "off", s, s < 3) for s in range(4)] + [_row("a", "severe", "off", 0, False, math.nan)]
    summary = summarize(rows)
    first = next(s for s in summary if s["turbulence"] == "none")
    assert first["episodes"] == 4 and first["success_rate"] == 0.75
    assert first["success_ci_low"] == pytest.approx(0.3006, abs=1e-4)  # Wilson, 3 of 4
    assert first["cost_J_mean"] == pytest.approx(4.5) and first["miss_median_m"] == pytest.approx(2.5)
    severe = next(s for s in summary if s["turbulence"] == "severe")
    assert math.isnan(severe["touchdown_speed_median_m_s"]) and severe["success_rate"] == 0.0
    table = markdown_table(summary)
    assert "| a | 75.0 % [30, 95] | 0.0 % [0, 79] |" in table


def test_bad_cells_raise():
    with pytest.raises(ValueError, match="turbulence level must be one of"):
        robustness_study(levels=("stormy",), episodes=1, include_shipped=False, include_nmpc=False)
    with pytest.raises(ValueError, match="physics must be one of"):
        robustness_study(physics=("maybe",), episodes=1, include_shipped=False, include_nmpc=False)
    with pytest.raises(ValueError, match="episodes must be an integer >= 1"):
        robustness_study(episodes=0, include_shipped=False, include_nmpc=False)


def test_study_flies_every_policy_and_resumes_from_its_kept_cells(tmp_path, monkeypatch):
    kwargs = dict(levels=("moderate",), physics=("off",), episodes=2, include_shipped=False, include_nmpc=False,
                  processes=1, output_dir=tmp_path, progress=False)
    rows = robustness_study(**kwargs)
    assert sorted({r["policy"] for r in rows}) == ["LQR", "open loop"]
    assert [r["seed"] for r in rows if r["policy"] == "LQR"] == [3000, 3001]
    assert all(r["turbulence"] == "moderate" for r in rows)
    kept = sorted(p.name for p in (tmp_path / "cells").iterdir())
    assert kept == ["lqr__moderate_physics-off__3000-3002.csv", "open-loop__moderate_physics-off__3000-3002.csv"]

    def must_not_run(*args, **kwargs):
        raise AssertionError("a kept cell was flown again")

    monkeypatch.setattr(robustness, "run_job", must_not_run)
    again = robustness_study(**kwargs)
    columns = robustness.EPISODE_COLUMNS
    assert csv_text(again, columns) == csv_text(rows, columns)  # NaN speeds compare too
