"""The robustness study: its cells, its kept results (resumable, keyed), its paired statistics, tables and figure."""
import csv
import json
import math
import re
import shutil
from pathlib import Path

import pytest

from agents import robustness
from agents.loading import model_sha256, update_metadata
from agents.robustness import markdown_table, robustness_study, summarize
from agents.statistics import mcnemar_exact
from towcable import cli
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
    assert [re.sub("__[0-9a-f]{16}[.]", "__KEY.", name) for name in kept] == [
        "lqr__moderate_physics-off__3000-3002__KEY.csv", "lqr__moderate_physics-off__3000-3002__KEY.json",
        "open-loop__moderate_physics-off__3000-3002__KEY.csv", "open-loop__moderate_physics-off__3000-3002__KEY.json"]
    key = json.loads((tmp_path / "cells" / kept[1]).read_text())  # the key beside each kept CSV, its digest its name
    assert kept[1] == f"lqr__moderate_physics-off__3000-3002__{robustness.key_digest(key)}.json"
    assert (key["label"], key["seeds"], key["env_id"]) == ("LQR", [3000, 3001], "CableRendezvous-v0")
    assert key["env_kwargs"]["turbulence"] == "moderate" and key["env_kwargs"]["randomize_physics"] is False
    assert key["policy"]["repr"].startswith("ScenarioPolicy(kind='lqr'")
    assert key["sources_sha256"] == robustness.source_sha256() and key["versions"]["towcable"]

    def must_not_run(*args, **kwargs):
        raise AssertionError("a kept cell was flown again")

    monkeypatch.setattr(robustness, "run_job", must_not_run)
    again = robustness_study(**kwargs)
    columns = robustness.EPISODE_COLUMNS
    assert csv_text(again, columns) == csv_text(rows, columns)  # NaN speeds compare too


# -- kept cells under their key ----------------------------------------------------------------------------------
TRAINED = Path(robustness.__file__).resolve().parent / "trained"
RUN_JOB = robustness.run_job
CALM = dict(levels=("none",), physics=("off",), episodes=2, include_shipped=False, include_nmpc=False, processes=1,
            progress=False)


def _spy_on_jobs(monkeypatch):
    """Every job flown, as (label, cell seeds), still flown by the real ``run_job``."""
    flown = []
    real = RUN_JOB

    def spy(label, level, physics, seeds, *args, **kwargs):
        flown.append((label, list(seeds)))
        return real(label, level, physics, seeds, *args, **kwargs)

    monkeypatch.setattr(robustness, "run_job", spy)
    return flown


def test_a_retrained_model_at_the_same_path_is_flown_again(tmp_path, monkeypatch):
    model = tmp_path / "agent.zip"
    shutil.copyfile(TRAINED / "sac.zip", model)
    flown = _spy_on_jobs(monkeypatch)
    study = dict(CALM, models=[model], output_dir=tmp_path / "study")
    first = robustness_study(**study)
    assert sorted(label for label, _ in flown) == ["LQR", "agent", "open loop"]
    kept = sorted((tmp_path / "study" / "cells").glob("agent__*.csv"))
    assert len(kept) == 1 and {r["policy"] for r in first} == {"LQR", "agent", "open loop"}

    flown.clear()
    robustness_study(**study)
    assert flown == []  # the same file, the same code: every cell kept

    update_metadata(model, {"retrained": True})  # a valid agent with other bytes, at the same path
    robustness_study(**study)
    assert flown == [("agent", [3000, 3001])]  # its rows only, flown again
    again = sorted((tmp_path / "study" / "cells").glob("agent__*.csv"))
    assert len(again) == 1 and again != kept  # under its new key; the stale file removed
    assert json.loads(again[0].with_suffix(".json").read_text())["policy"]["model_sha256"] == model_sha256(model)


def test_a_failing_job_is_named_and_the_finished_jobs_are_kept(tmp_path, monkeypatch):
    real = RUN_JOB

    def failing(label, level, physics, seeds, *args, **kwargs):
        if label == "LQR":
            raise FloatingPointError("the tracker diverged")
        return real(label, level, physics, seeds, *args, **kwargs)

    monkeypatch.setattr(robustness, "run_job", failing)
    with pytest.raises(RuntimeError, match=r"1 of 2 jobs failed(.|\n)*'LQR' on none_physics-off, seeds 3000..3001: "
                                           r"FloatingPointError: the tracker diverged") as error:
        robustness_study(**CALM, output_dir=tmp_path)
    assert isinstance(error.value.__cause__, FloatingPointError)
    kept = sorted(p.name for p in (tmp_path / "cells").glob("*.csv"))
    assert len(kept) == 1 and kept[0].startswith("open-loop__none_physics-off__3000-3002__")

    flown = _spy_on_jobs(monkeypatch)
    rows = robustness_study(**CALM, output_dir=tmp_path)
    assert flown == [("LQR", [3000, 3001])] and len(rows) == 4  # the re-run flies only the failed job


def test_two_models_with_one_label_are_an_error(tmp_path):
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        shutil.copyfile(TRAINED / "sac.zip", tmp_path / folder / "agent.zip")
    with pytest.raises(ValueError, match=r"labels must be distinct, repeated: \['agent'\]"):
        robustness_study(**CALM, models=[tmp_path / "a" / "agent.zip", tmp_path / "b" / "agent.zip"],
                         output_dir=tmp_path / "study")


def test_an_agent_of_another_env_is_refused_before_any_episode(tmp_path, monkeypatch):
    flown = _spy_on_jobs(monkeypatch)
    with pytest.raises(ValueError, match="SAC .delivery. was trained on CableDelivery-v0 .*cannot fly "
                                         "CableRendezvous-v0"):
        robustness_study(**CALM, models=[TRAINED / "sac_delivery.zip"], output_dir=tmp_path)
    assert flown == [] and not list((tmp_path / "cells").glob("*.csv"))


# -- paired statistics --------------------------------------------------------------------------------------------
def test_every_policy_is_paired_by_seed_with_the_reference():
    successes = {"ref": [1, 1, 0, 1, 0], "a": [0, 1, 0, 0, 0]}
    rows = [_row(label, "none", "off", seed, bool(flag)) for label, flags in successes.items()
            for seed, flag in zip(range(5), flags)]
    for row in rows:  # a's misses 2 m longer, its J 0.1 larger, in another seed order
        if row["policy"] == "a":
            row["miss_m"] += 2.0 + 0.1 * row["seed"]
            row["cost_J"] += 0.1
    rows = rows[:5] + rows[5:][::-1]
    summary = summarize(rows, reference="ref")
    ref, a = summary
    assert ref["reference"] == "ref" and ref["mcnemar_p"] is None and ref["pairs"] is None
    test = mcnemar_exact(successes["a"], successes["ref"])
    assert (a["reference"], a["pairs"], a["policy_only"], a["reference_only"]) == ("ref", 5, 0, 2)
    assert a["mcnemar_p"] == pytest.approx(test.p_value) and a["success_diff"] == pytest.approx(-0.4)
    assert a["miss_diff_mean_m"] == pytest.approx(2.2) and a["miss_diff_low_m"] < 2.2 < a["miss_diff_high_m"]
    assert a["cost_J_diff_mean"] == pytest.approx(0.1) and a["cost_J_diff_low"] == pytest.approx(0.1)
    assert set(robustness.PAIRED_COLUMNS) <= set(a) and tuple(a) == robustness.SUMMARY_COLUMNS
    table = robustness.paired_markdown_table(summary)
    assert "| a | none, physics off | ref | 5 | 20.0 % / 60.0 % | -40.0 pp | 0 / 2 |" in table
    assert not any(line.startswith("| ref |") for line in table.splitlines())  # not paired with itself
    assert all(s["reference"] is None for s in summarize(rows))  # no reference: the columns stay empty

    with pytest.raises(ValueError, match="'a' and the reference 'ref' flew other seeds in none_physics-off"):
        summarize(rows[:-1] + [_row("a", "none", "off", 9, True)], reference="ref")
    with pytest.raises(ValueError, match="reference 'NMPC' is none of the policies"):
        summarize(rows, reference="NMPC")


def test_the_reference_defaults_to_nmpc_else_the_first_policy():
    assert robustness.study_reference(include_shipped=False, include_nmpc=False) == "open loop"
    assert robustness.study_reference("lqr", include_shipped=False, include_nmpc=False) == "LQR"
    assert robustness.study_reference(include_shipped=False, include_nmpc=True).startswith("NMPC")
    with pytest.raises(ValueError, match="reference 'PPO' matches none"):
        robustness.study_reference("PPO", include_shipped=False, include_nmpc=False)


def test_robustness_cli_writes_the_paired_columns_and_table(tmp_path, capsys):
    assert cli.main(["robustness", "--episodes", "3", "--levels", "none", "--physics", "off", "--no-nmpc",
                     "--no-shipped", "--processes", "1", "--reference", "LQR", "--no-progress-bar",
                     "--output-dir", str(tmp_path)]) == 0
    with open(tmp_path / "robustness.csv") as handle:
        reader = csv.DictReader(handle)
        assert tuple(reader.fieldnames) == robustness.SUMMARY_COLUMNS
        summary = {row["policy"]: row for row in reader}
    with open(tmp_path / "episodes.csv") as handle:
        episodes = list(csv.DictReader(handle))

    def successes(label):
        return [e["success"] == "True" for e in sorted(episodes, key=lambda e: int(e["seed"])) if e["policy"] == label]

    open_loop = summary["open loop"]
    assert open_loop["reference"] == "LQR" and open_loop["pairs"] == "3"
    assert float(open_loop["mcnemar_p"]) == pytest.approx(mcnemar_exact(successes("open loop"),
                                                                        successes("LQR")).p_value)
    assert summary["LQR"]["reference"] == "LQR" and summary["LQR"]["mcnemar_p"] == ""
    text = (tmp_path / "robustness.md").read_text()
    assert "Paired against LQR on the same seeds" in text and "| open loop | none, physics off | LQR | 3 |" in text
    assert "McNemar p" in capsys.readouterr().out


def test_a_job_checks_its_key_against_the_studys():
    """A worker's policy that is not the one the study keyed (a model file rewritten meanwhile) flies nothing."""
    with pytest.raises(ValueError, match="'LQR' on none_physics-off: the policy this process loaded is not the one"):
        robustness.run_job("LQR", "none", "off", range(3000, 3002), include_shipped=False, include_nmpc=False,
                           digest="0" * 16)
