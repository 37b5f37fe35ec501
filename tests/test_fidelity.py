"""The reality-gap study: the two-link policies flown on N links, kept and resumed, paired against N = 2."""
import math
import re

import pytest

from agents import fidelity, robustness
from agents.fidelity import check_links, fidelity_study, markdown_table, paired_markdown_table, summarize
from agents.statistics import finite_percentile
from towcable import cli

STUDY = dict(links=(2, 4), episodes=2, include_shipped=False, include_nmpc=False, processes=1, progress=False)


def test_links_are_checked():
    with pytest.raises(ValueError, match="from 2 to 32, got 1"):
        check_links([1, 4])
    with pytest.raises(ValueError, match="must not repeat"):
        check_links([4, 4])
    with pytest.raises(ValueError, match="at least one"):
        check_links([])
    with pytest.raises(SystemExit):
        cli.build_parser().parse_args(["fidelity", "--links", "2", "33"])
    assert cli.build_parser().parse_args(["fidelity", "--links", "2", "8"]).links == [2, 8]


def test_study_flies_each_cable_keeps_its_jobs_and_pairs_against_two_links(tmp_path, monkeypatch):
    rows = fidelity_study(**STUDY, output_dir=tmp_path)
    assert sorted({(r["policy"], r["cable_links"]) for r in rows}) == [
        ("LQR", 2), ("LQR", 4), ("open loop", 2), ("open loop", 4)]
    # The same seeds and policy on another cable end elsewhere: the env flew N = 4.
    end = {(r["policy"], r["cable_links"], r["seed"]): r["miss_m"] for r in rows}
    assert all(abs(end[("open loop", 4, s)] - end[("open loop", 2, s)]) > 0.1 for s in (6000, 6001))
    kept = sorted(re.sub("__[0-9a-f]{16}[.]", "__KEY.", p.name) for p in (tmp_path / "cells").glob("open-loop*.csv"))
    assert kept == ["open-loop__none_physics-off__6000-6002__KEY.csv",
                    "open-loop__none_physics-off_links-4__6000-6002__KEY.csv"]

    def must_not_run(*args, **kwargs):
        raise AssertionError("a kept job was flown again")

    monkeypatch.setattr(robustness, "run_job", must_not_run)
    assert fidelity_study(**STUDY, output_dir=tmp_path) == rows

    summary = summarize(rows)
    by = {(s["policy"], s["cable_links"]): s for s in summary}
    assert by[("LQR", 2)]["reference_links"] is None and by[("LQR", 4)]["reference_links"] == 2
    four, two = by[("open loop", 4)], by[("open loop", 2)]
    assert four["pairs"] == 2 and four["success_diff"] == pytest.approx(four["success_rate"] - two["success_rate"])
    misses = [end[("open loop", 4, s)] - end[("open loop", 2, s)] for s in (6000, 6001)]
    assert four["miss_diff_mean_m"] == pytest.approx(sum(misses) / 2)
    assert "| open loop | " in markdown_table(summary) and "N = 4" in markdown_table(summary)
    assert paired_markdown_table(summary).count("\n") == 4  # header, rule and the two N = 4 rows


def test_pairing_needs_the_same_seeds():
    row = dict(policy="a", success=True, miss_m=1.0, cost_J=3.0, touchdown=True)
    rows = [dict(row, cable_links=2, seed=1), dict(row, cable_links=4, seed=2)]
    with pytest.raises(ValueError, match="other seeds on 4 links"):
        summarize(rows)
    assert math.isnan(finite_percentile([math.nan], 50)) and finite_percentile([1.0, math.nan, 3.0], 50) == 2.0


def test_command_writes_its_tables_and_figure(tmp_path):
    arguments = ["fidelity", "--links", "2", "3", "--episodes", "1", "--no-nmpc", "--no-shipped", "--processes", "1",
                 "--output-dir", str(tmp_path), "--no-progress-bar"]
    assert cli.main(arguments) == 0
    for name in ("fidelity.csv", "fidelity.md", "episodes.csv", "tip_reading.csv", "fidelity.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert "N = 3" in (tmp_path / "fidelity.md").read_text()


def test_a_two_link_reading_of_the_tip_is_exact_on_two_links_and_off_on_more():
    two, four = fidelity.tip_reading_rows((2, 4), seed=6000)
    assert two["reading_error_max_m"] < 1e-3  # float32 observations: lengths good to about 0.1 mm
    assert four["reading_error_max_m"] > 5.0 and four["steps"] > 100  # measured: 20.6 m


def test_the_re_planned_rows_fly_the_cable_they_were_designed_on(tmp_path):
    study = dict(STUDY, links=(2, 3), extra_policies=("chain-open-loop",), output_dir=tmp_path)
    rows = fidelity_study(**study)
    replayed = {(r["cable_links"], r["seed"]): r for r in rows if r["policy"] == "open loop (N-link optimum)"}
    two_link = {(r["cable_links"], r["seed"]): r for r in rows if r["policy"] == "open loop"}
    assert sorted(replayed) == [(2, 6000), (2, 6001), (3, 6000), (3, 6001)]
    # On two links it is the two-link optimum's replay (another mesh: J within 1e-5), so it ends where that does.
    assert all(abs(replayed[(2, s)]["miss_m"] - two_link[(2, s)]["miss_m"]) < 0.05 for s in (6000, 6001))
    assert any(replayed[(3, s)]["miss_m"] < two_link[(3, s)]["miss_m"] for s in (6000, 6001))
    key = next(tmp_path.glob("cells/open-loop-n-link-optimum__none_physics-off_links-3__*.json")).read_text()
    assert '"observation": "full"' in key and '"cable_links": 3' in key and "chain_policies" in key


def test_a_re_planned_row_is_paired_with_its_two_link_design_on_the_same_cable():
    row = dict(miss_m=1.0, cost_J=3.0, touchdown=True)
    rows = [dict(row, policy=label, cable_links=4, seed=seed, success=success, miss_m=miss)
            for label, successes, misses in (("open loop (N-link optimum)", (True, True, False), (0.5, 0.6, 9.0)),
                                             ("open loop", (False, True, False), (10.0, 0.9, 12.0)))
            for seed, success, miss in zip((1, 2, 3), successes, misses)]
    (paired,) = fidelity.counterpart_rows(rows)
    assert (paired["policy"], paired["counterpart"], paired["cable_links"]) == ("open loop (N-link optimum)",
                                                                                "open loop", 4)
    assert paired["success_rate"] == pytest.approx(2 / 3) and paired["counterpart_success_rate"] == pytest.approx(1 / 3)
    assert (paired["policy_only"], paired["reference_only"], paired["mcnemar_p"]) == (1, 0, 1.0)
    assert paired["miss_diff_mean_m"] == pytest.approx((-9.5 - 0.3 - 3.0) / 3)
    assert "| open loop (N-link optimum) | open loop | 4 | 67 % / 33 % | 1 / 0 | 1 |" in \
        fidelity.counterpart_markdown_table([paired])
    with pytest.raises(ValueError, match="other seeds on 4 links"):
        fidelity.counterpart_rows([dict(r, seed=r["seed"] + 10) if r["policy"] == "open loop" else r for r in rows])
