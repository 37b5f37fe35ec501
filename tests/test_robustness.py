"""The robustness study: its cells, its kept results (resumable, keyed), its paired statistics, tables and figure."""
import csv
import functools
import json
import math
import re
import shutil
import sys
from pathlib import Path

import pytest

from agents import robustness, study_keys
from agents.loading import model_sha256, update_metadata
from agents.robustness import markdown_table, robustness_study, summarize
from agents.statistics import mcnemar_exact
from towcable import cli
from towcable_env.files import csv_text


def _row(policy, level, physics, seed, success, speed=5.0):
    return {"policy": policy, "turbulence": level, "physics": physics, "seed": seed, "success": success,
            "miss_m": 1.0 + seed, "touchdown": True, "touchdown_speed_m_s": speed, "end_time_s": 40.0,
            "termination_reason": "touchdown", "cost_J": 3.0 + seed, "cost_J_touchdown": 2.99 + seed}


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
    assert kept[1] == f"lqr__moderate_physics-off__3000-3002__{study_keys.key_digest(key)}.json"
    assert (key["label"], key["seeds"], key["env_id"]) == ("LQR", [3000, 3001], "CableRendezvous-v0")
    assert key["env_kwargs"]["turbulence"] == "moderate" and key["env_kwargs"]["randomize_physics"] is False
    assert key["policy"]["repr"].startswith("ScenarioPolicy(kind='lqr'")
    assert key["sources_sha256"] == study_keys.source_sha256(("baselines.scenario_policies",))
    assert key["versions"]["towcable"]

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


def test_a_study_resumes_from_cells_kept_in_another_directory(tmp_path, monkeypatch):
    shared = tmp_path / "kept"
    first = robustness_study(**CALM, output_dir=tmp_path / "one", cells_dir=shared)
    assert sorted(p.suffix for p in shared.iterdir()) == [".csv", ".csv", ".json", ".json"]
    assert not (tmp_path / "one" / "cells").exists()  # the jobs went where they were told
    flown = _spy_on_jobs(monkeypatch)
    again = robustness_study(**CALM, output_dir=tmp_path / "two", cells_dir=shared)
    assert flown == [] and csv_text(again, robustness.EPISODE_COLUMNS) == csv_text(first, robustness.EPISODE_COLUMNS)
    parser = cli.build_parser()
    assert parser.parse_args(["robustness", "--cells-dir", str(shared)]).cells_dir == str(shared)
    assert parser.parse_args(["robustness"]).cells_dir is None


def test_kept_rows_read_the_whole_pairs_and_name_the_others(tmp_path, monkeypatch):
    study = dict(CALM, episodes=3, output_dir=tmp_path)
    monkeypatch.setattr(robustness, "CHUNK", 2)  # jobs of 2 and 1 episodes
    rows = robustness_study(**study)
    lqr_tail = next((tmp_path / "cells").glob("lqr__none_physics-off__3002-3003__*.csv"))
    lqr_tail.unlink()  # one of LQR's two jobs lost: its cell is left out whole
    kept, missing = robustness.kept_rows(("none",), ("off",), 3, include_shipped=False, include_nmpc=False,
                                         cells_dir=tmp_path / "cells")
    assert missing == [("LQR", "none", "off")]
    assert kept == [r for r in rows if r["policy"] == "open loop"] and len(kept) == 3

    def must_not_run(*args, **kwargs):
        raise AssertionError("--kept-only flew a job")

    monkeypatch.setattr(robustness, "run_job", must_not_run)
    arguments = ["robustness", "--levels", "none", "--physics", "off", "--episodes", "3", "--no-nmpc", "--no-shipped",
                 "--output-dir", str(tmp_path / "report"), "--cells-dir", str(tmp_path / "cells"), "--kept-only"]
    assert cli.main(arguments) == 0
    summary = (tmp_path / "report" / "robustness.csv").read_text()
    assert "open loop" in summary and "LQR" not in summary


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


def test_a_cell_flown_again_says_what_its_new_key_moved(tmp_path, monkeypatch, capsys):
    """A job flown again under a new key compares its rows with the cell it replaces, seed by seed, before that
    cell is removed: none moved for a retrained file that acts the same; a moved episode is named."""
    model = tmp_path / "agent.zip"
    shutil.copyfile(TRAINED / "sac.zip", model)
    study = dict(CALM, models=[model], output_dir=tmp_path / "study")
    robustness_study(**study)
    assert "flown again" not in capsys.readouterr().out
    update_metadata(model, {"retrained": True})  # a new key, the same weights
    robustness_study(**study)
    assert ("'agent' on none_physics-off, seeds 3000..3001 flown again under a new key: 2 of 2 episodes as before"
            in capsys.readouterr().out)

    def one_moved(label, level, physics, seeds, *args, **kwargs):
        rows = RUN_JOB(label, level, physics, seeds, *args, **kwargs)
        rows[1] = {**rows[1], "miss_m": rows[1]["miss_m"] + 1.0}
        return rows

    update_metadata(model, {"retrained": "twice"})
    monkeypatch.setattr(robustness, "run_job", one_moved)
    robustness_study(**study)
    printed = capsys.readouterr().out
    assert "1 of 2 episodes as before; moved: seed 3001 (miss_m " in printed and "cost_J" not in printed
    assert len(sorted((tmp_path / "study" / "cells").glob("agent__*.csv"))) == 1


def test_an_episode_without_touchdown_in_both_keys_is_as_before():
    row = {name: 0.0 for name in robustness.EPISODE_COLUMNS}
    row.update(seed=3039, success=False, touchdown_speed_m_s=float("nan"), cost_J_touchdown=float("nan"))
    assert robustness.replaced_cell_report("'x'", [row], [dict(row)]).endswith("1 of 1 episodes as before")
    moved = robustness.replaced_cell_report("'x'", [row], [dict(row, cost_J_touchdown=2.5)])
    assert moved.endswith("moved: seed 3039 (cost_J_touchdown nan -> 2.5)")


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
    shutil.copyfile(TRAINED / "sac.zip", tmp_path / "LQR.zip")  # the LQR baseline's label
    with pytest.raises(ValueError, match=r"labels must be distinct, repeated: \['LQR'\]"):
        robustness_study(**CALM, models=[tmp_path / "LQR.zip"], output_dir=tmp_path / "study")
    # Files of one stem are told apart by their folders (agents.compare.model_labels).
    labels = robustness.policy_labels([tmp_path / "a" / "agent.zip", tmp_path / "b" / "agent.zip"],
                                      include_nmpc=False)
    assert labels[-2:] == ["a/agent", "b/agent"]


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


# -- optional rows, the ceiling and the gap closed ------------------------------------------------------------------
#: A stand-in for a row of the study's registry: a tracker with its margin, built by the registry's own factory.
MARGIN_ROW = functools.partial(robustness.policy_row, "LQR (5 m margin)", "baselines.scenario_policies:ScenarioPolicy",
                               kind="lqr", safety_margin=5.0)


def test_the_ceilings_j_bounds_every_episode_both_landed():
    """J to the touchdown instant, on the seeds a policy and the ceiling both landed: how many cost less than the
    ceiling's J minus 1e-3, and the least difference."""
    rows = [_row("ref", "none", "on", seed, True) for seed in range(4)]
    rows += [_row("ceil", "none", "on", seed, seed != 3) for seed in range(4)]  # the ceiling misses seed 3
    policy = [_row("a", "none", "on", seed, seed != 1) for seed in range(4)]  # a misses seed 1
    policy[0]["cost_J_touchdown"] -= 0.0005  # within the tolerance
    policy[2]["cost_J_touchdown"] -= 0.002  # below the bound
    policy[3]["cost_J_touchdown"] -= 1.0  # below, but the ceiling missed there: no pair
    summary = {s["policy"]: s for s in summarize(rows + policy, reference="ref", ceiling="ceil")}
    assert (summary["a"]["bound_pairs"], summary["a"]["below_ceiling_J"]) == (2, 1)
    assert summary["a"]["ceiling_J_margin_min"] == pytest.approx(-0.002)
    assert summary["ceil"]["bound_pairs"] is None  # the ceiling is not set against itself
    assert "| a | 1 of 2, min -0.0020 |" in robustness.bound_markdown_table(list(summary.values()))


def test_the_gap_closed_from_the_reference_to_the_ceiling():
    successes = {"ref": [1, 1, 0, 0, 0], "ceil": [1, 1, 1, 1, 1], "a": [1, 1, 1, 0, 0], "b": [1, 0, 0, 0, 0]}
    calm = [_row(label, "none", "off", seed, bool(flag)) for label, flags in successes.items()
            for seed, flag in enumerate(flags)]
    # In severe air the ceiling does no better than the reference, in moderate air worse: no gap to close.
    severe = [_row(label, "severe", "off", seed, seed < (1 if label == "a" else 2)) for label in successes
              for seed in range(5)]
    moderate = [_row(label, "moderate", "off", seed, seed < (1 if label == "ceil" else 3)) for label in successes
                for seed in range(5)]
    summary = summarize(calm + severe + moderate, reference="ref", ceiling="ceil")
    gap = {(s["policy"], s["turbulence"]): s["gap_closed"] for s in summary}
    assert gap[("a", "none")] == pytest.approx((0.6 - 0.4) / (1.0 - 0.4))
    assert gap[("b", "none")] == pytest.approx((0.2 - 0.4) / (1.0 - 0.4))  # below the reference: negative
    assert gap[("ref", "none")] == 0.0 and gap[("ceil", "none")] == 1.0
    assert all(math.isnan(gap[(label, level)]) for label in successes for level in ("severe", "moderate"))
    assert {s["ceiling"] for s in summary} == {"ceil"} and tuple(summary[0]) == robustness.SUMMARY_COLUMNS
    table = robustness.gap_markdown_table(summary)
    assert "| a | +0.33 | no gap |" in table and "| b | -0.33 | no gap |" in table
    paired = robustness.paired_markdown_table(summary)
    assert re.search(r"\| a \| none, physics off \| ref \| 5 \|.* \| \+0\.33 \|$", paired, re.M)

    plain = summarize(calm, reference="ref")  # no ceiling: the columns empty
    assert all(s["gap_closed"] is None and s["ceiling"] is None for s in plain)
    assert "| a |  |" in robustness.gap_markdown_table(plain)
    with pytest.raises(ValueError, match="ceiling 'oracle' is none of the policies"):
        summarize(calm, reference="ref", ceiling="oracle")
    with pytest.raises(ValueError, match="the ceiling 'ceil' needs a reference"):
        summarize(calm, ceiling="ceil")
    with pytest.raises(ValueError, match="the ceiling 'ceil' flew no episode in severe_physics-off"):
        summarize(calm + [r for r in severe if r["policy"] != "ceil"], reference="ref", ceiling="ceil")


def test_bad_optional_rows_and_ray_options_raise():
    with pytest.raises(ValueError, match=r"optional rows must be among \[.*'clairvoyant'.*\], got 'ceiling'"):
        robustness_study(**CALM, extra_policies=["ceiling"])
    with pytest.raises(ValueError, match="optional rows must not repeat"):
        robustness.check_rows(["oracle", "oracle"])
    with pytest.raises(ValueError, match="give processes .1. or ray_address .'local'., not both"):
        robustness_study(**CALM, ray_address="local")
    with pytest.raises(ValueError, match="ray_address must be a Ray address"):
        robustness_study(**dict(CALM, processes=None), ray_address=" ")
    with pytest.raises(SystemExit):  # argparse: --processes and --ray exclude each other
        cli.main(["robustness", "--processes", "2", "--ray", "local"])


def test_without_ray_the_study_says_to_install_the_rllib_extra(tmp_path, monkeypatch):
    flown = _spy_on_jobs(monkeypatch)
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError, installed or not
    with pytest.raises(ImportError, match=re.escape("pip install -e '.[rllib]'")):
        robustness_study(**dict(CALM, processes=None), ray_address="local", output_dir=tmp_path)
    assert flown == [] and not (tmp_path / "cells").exists()


def test_an_optional_row_is_flown_after_the_others_and_keyed_by_its_name(tmp_path, monkeypatch):
    monkeypatch.setitem(robustness.OPTIONAL_ROWS, "margin", MARGIN_ROW)
    flown = _spy_on_jobs(monkeypatch)
    study = dict(CALM, output_dir=tmp_path)
    robustness_study(**study)
    flown.clear()
    rows = robustness_study(**study, extra_policies=["margin"])
    assert flown == [("LQR (5 m margin)", [3000, 3001])]  # the default policies' kept files reused
    assert list(dict.fromkeys(r["policy"] for r in rows)) == ["open loop", "LQR", "LQR (5 m margin)"]
    keys = {json.loads(p.read_text())["label"]: json.loads(p.read_text()) for p in (tmp_path / "cells").glob("*.json")}
    assert keys["LQR (5 m margin)"]["row"] == "margin" and "row" not in keys["LQR"]
    assert keys["LQR (5 m margin)"]["policy"]["repr"].startswith("ScenarioPolicy(kind='lqr', safety_margin=5")
    # The job checks its key with the row's name in it: a worker that built it under no row would refuse.
    digest = study_keys.key_digest(keys["LQR (5 m margin)"])
    assert len(robustness.run_job("LQR (5 m margin)", "none", "off", range(3000, 3002), (), False, False, digest,
                                  ["margin"])) == 2
    flown.clear()
    robustness_study(**study, extra_policies=["margin"])
    assert flown == []


def test_a_policy_whose_repr_is_an_address_is_refused(monkeypatch):
    class Bare:
        def predict(self, observation, **kwargs):
            raise AssertionError("flown")

    monkeypatch.setitem(robustness.OPTIONAL_ROWS, "bare", lambda: ("bare", Bare()))
    with pytest.raises(ValueError, match="repr .* holds a memory address"):
        robustness_study(**CALM, extra_policies=["bare"], output_dir="unused")
    monkeypatch.setitem(robustness.OPTIONAL_ROWS, "broken", lambda: Bare())
    with pytest.raises(ValueError, match="optional row 'broken''s factory must return .label, policy"):
        robustness.policy_labels(include_shipped=False, include_nmpc=False, extra_policies=["broken"])


def test_the_ceiling_defaults_to_the_clairvoyant_row(monkeypatch):
    monkeypatch.setitem(robustness.OPTIONAL_ROWS, "clairvoyant", MARGIN_ROW)  # a stand-in under the ceiling's name
    monkeypatch.setitem(robustness.OPTIONAL_ROWS, "clairvoyant-env", functools.partial(
        robustness.policy_row, "LQR (7 m margin)", "baselines.scenario_policies:ScenarioPolicy", kind="lqr",
        safety_margin=7.0))  # the env's ending's stand-in
    monkeypatch.setitem(robustness.OPTIONAL_ROWS, "margin", MARGIN_ROW)
    plain = dict(include_shipped=False, include_nmpc=False)
    assert robustness.study_ceiling(**plain) is None
    assert robustness.study_ceiling(**plain, extra_policies=["margin"]) is None  # the same policy, another name
    assert robustness.study_ceiling(**plain, extra_policies=["clairvoyant"]) == "LQR (5 m margin)"
    # The environment's own ending is the ceiling whenever it is flown, in whichever order the rows come.
    assert robustness.study_ceiling(**plain, extra_policies=["clairvoyant", "clairvoyant-env"]) == "LQR (7 m margin)"
    assert robustness.study_ceiling("open", **plain) == "open loop"
    with pytest.raises(ValueError, match="reference 'oracle' matches none"):
        robustness.study_ceiling("oracle", **plain)


def test_robustness_cli_writes_the_gap_closed(tmp_path, monkeypatch):
    monkeypatch.setitem(robustness.OPTIONAL_ROWS, "margin", MARGIN_ROW)
    assert cli.main(["robustness", "--episodes", "3", "--levels", "none", "--physics", "off", "--no-nmpc",
                     "--no-shipped", "--processes", "1", "--rows", "margin", "--ceiling", "margin",
                     "--no-progress-bar", "--output-dir", str(tmp_path)]) == 0
    with open(tmp_path / "robustness.csv") as handle:
        summary = {row["policy"]: row for row in csv.DictReader(handle)}
    assert set(summary) == {"open loop", "LQR", "LQR (5 m margin)"}
    rate = {label: float(row["success_rate"]) for label, row in summary.items()}
    for label, row in summary.items():
        assert row["ceiling"] == "LQR (5 m margin)" and row["reference"] == "open loop"
        expected = robustness.gap_closed(rate[label], rate["open loop"], rate["LQR (5 m margin)"])
        assert (row["gap_closed"] == "nan") if math.isnan(expected) else float(row["gap_closed"]) == expected
    text = (tmp_path / "robustness.md").read_text()
    assert "Fraction of the gap in success from open loop to the ceiling, LQR (5 m margin), closed" in text
