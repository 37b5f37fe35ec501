"""agents.compare: one loop over policies and seeded scenarios, its tables, CSVs, paired statistics and plots."""
import csv

import numpy as np
import pytest

from agents.compare import PAIRED_COLUMNS, compare, default_policies, paired_comparisons, resolve_reference
from agents.episodes import EPISODE_COLUMNS, SUMMARY_COLUMNS, EpisodeResults, run_episodes
from agents.statistics import mcnemar_exact
from towcable import cli


def _read_csv(path):
    with open(path) as handle:
        reader = csv.DictReader(handle)
        return tuple(reader.fieldnames), list(reader)

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def test_compare_two_policies_two_episodes(tmp_path, capsys):
    policies = default_policies(include_shipped=False)  # open loop and LQR
    assert [label for label, _ in policies] == ["open loop", "LQR"]
    rows = compare(policies, episodes=2, output_dir=tmp_path, progress=False)
    assert len(rows) == 2 * 3  # paper gusts, no gusts, random
    with open(tmp_path / "comparison.csv") as handle:
        reader = csv.DictReader(handle)
        assert tuple(reader.fieldnames) == SUMMARY_COLUMNS
        lines = list(reader)
    assert len(lines) == 6 and {line["policy"] for line in lines} == {"open loop", "LQR"}
    assert {line["episodes"] for line in lines if line["scenario"].startswith("random")} == {"2"}
    for name in ("comparison.md", "episodes.csv", "paired.csv", "paired.md", "tip_paths_paper.png",
                 "miss_distribution.png"):
        assert (tmp_path / name).exists()
    for line in lines:
        assert float(line["success_ci_low"]) <= float(line["success_rate"]) <= float(line["success_ci_high"])
    out = capsys.readouterr().out
    assert "| policy |" in out and "LQR" in out
    lqr_paper = next(r for r in rows if r["policy"] == "LQR" and r["scenario"] == "paper gusts")
    assert lqr_paper["success_rate"] == 1.0 and lqr_paper["miss_mean_m"] < 5.0


def test_run_episodes_matches_single_env_episodes():
    """Batched episodes are the single env's with the same seeds."""
    import gymnasium as gym

    import towcable_env  # noqa: F401

    _, lqr = default_policies(include_shipped=False)[1]
    result = run_episodes(lqr, seeds=[1000, 1001])
    env = gym.make("CableRendezvous-v0")
    for i, seed in enumerate((1000, 1001)):
        obs, _ = env.reset(seed=seed)
        while True:
            obs, _, terminated, truncated, info = env.step(lqr.predict(obs)[0])
            if terminated or truncated:
                break
        assert result.success[i] == info["is_success"]
        np.testing.assert_allclose(result.miss[i], info["miss_distance"], rtol=1e-6)
        np.testing.assert_allclose(result.cost_J[i], info["cost_J"], rtol=1e-6)


def test_compare_rejects_bad_model_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.zip"):
        default_policies([tmp_path / "missing.zip"], include_shipped=False)
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(ValueError, match="notes.txt"):
        default_policies([tmp_path / "notes.txt"], include_shipped=False)


def test_compare_cli_seeds_writes_episodes_and_paired(tmp_path, capsys):
    """End to end: `towcable compare --seeds 1000:1003 --reference LQR`, episodes.csv and paired.csv agree."""
    assert cli.main(["compare", "--seeds", "1000:1003", "--reference", "LQR", "--no-shipped", "--no-progress-bar",
                     "--no-nmpc", "--no-regret", "--start-seeds", "0:0",
                     "--output-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "McNemar p" in out and "random gusts (seeds 1000..1002)" in out
    columns, episodes = _read_csv(tmp_path / "episodes.csv")
    assert columns == EPISODE_COLUMNS and len(episodes) == 2 * (1 + 1 + 3)
    random = [e for e in episodes if e["scenario"].startswith("random")]
    assert sorted(int(e["seed"]) for e in random if e["policy"] == "LQR") == [1000, 1001, 1002]
    assert all(e["termination_reason"] for e in episodes)
    assert all((e["touchdown"] == "True") == (e["termination_reason"] == "touchdown") for e in episodes)

    columns, paired = _read_csv(tmp_path / "paired.csv")
    assert columns == PAIRED_COLUMNS
    assert len(paired) == 1  # open loop against LQR, random gusts only (one episode elsewhere)
    row = paired[0]
    assert (row["policy"], row["reference"], row["pairs"]) == ("open loop", "LQR", "3")

    def column(policy, name):
        return np.array([float(e[name]) if name != "success" else e[name] == "True"
                         for e in sorted(random, key=lambda e: int(e["seed"])) if e["policy"] == policy])

    test = mcnemar_exact(column("open loop", "success"), column("LQR", "success"))
    assert float(row["mcnemar_p"]) == pytest.approx(test.p_value)
    assert int(row["policy_only"]) == test.first_only and int(row["reference_only"]) == test.second_only
    cost_diff = column("open loop", "cost_J") - column("LQR", "cost_J")
    assert float(row["cost_J_diff_mean"]) == pytest.approx(cost_diff.mean())
    assert float(row["cost_J_diff_low"]) <= float(row["cost_J_diff_mean"]) <= float(row["cost_J_diff_high"])
    miss_diff = column("open loop", "miss_m") - column("LQR", "miss_m")
    assert float(row["miss_diff_mean_m"]) == pytest.approx(miss_diff.mean())
    assert (tmp_path / "paired.md").read_text().startswith("| scenario | policy | reference |")


def _results(policy, success, cost, seeds=(1, 2, 3), scenario="random"):
    n = len(success)
    return EpisodeResults(policy, scenario, np.array(success, dtype=bool), np.array(cost, dtype=float) * 10,
                          np.full(n, 40.0), np.array(success, dtype=bool), np.ones(n), np.array(cost, dtype=float),
                          0.0, n, ["touchdown"] * n, seeds=np.array(seeds))


def test_paired_comparisons_pairs_and_reference():
    results = [_results("a", [1, 0, 0], [3.0, 3.1, 3.3]), _results("b", [1, 1, 0], [3.0, 3.0, 3.1]),
               _results("c", [1, 1, 1], [2.9, 3.0, 3.0]), _results("a", [1], [3.0], seeds=(0,), scenario="paper")]
    every_pair = paired_comparisons(results[:3] + results[3:])
    assert [(r["policy"], r["reference"]) for r in every_pair] == [("b", "a"), ("c", "a"), ("c", "b")]
    against_b = paired_comparisons(results, reference="b")
    assert [(r["policy"], r["reference"]) for r in against_b] == [("a", "b"), ("c", "b")]
    c_vs_b = against_b[1]
    assert (c_vs_b["policy_only"], c_vs_b["reference_only"], c_vs_b["mcnemar_p"]) == (1, 0, 1.0)
    assert c_vs_b["success_diff"] == pytest.approx(1 / 3)
    assert c_vs_b["cost_J_diff_mean"] == pytest.approx(-0.2 / 3)  # (2.9, 3.0, 3.0) - (3.0, 3.0, 3.1)
    assert c_vs_b["miss_diff_mean_m"] == pytest.approx(-2 / 3)
    with pytest.raises(ValueError, match="same scenario and seeds"):
        paired_comparisons([results[0], _results("d", [1, 1, 1], [3, 3, 3], seeds=(1, 2, 4))])


def test_resolve_reference():
    labels = ["open loop", "LQR", "LQR (30 m margin, tip weight 1e+06)"]
    assert resolve_reference(labels, "LQR") == "LQR"
    assert resolve_reference(labels, "margin") == labels[2]
    assert resolve_reference(labels, None) is None
    with pytest.raises(ValueError, match="'lqr' matches several"):
        resolve_reference(labels, "lqr")
    with pytest.raises(ValueError, match="'PPO' matches none of the policies"):
        resolve_reference(labels, "PPO")


def test_compare_rejects_bad_arguments_before_running(tmp_path):
    policies = [("a", None), ("b", None)]  # never run: the checks come first
    with pytest.raises(ValueError, match="either seeds or episodes/seed"):
        compare(policies, episodes=2, seeds=range(2), output_dir=tmp_path)
    with pytest.raises(ValueError, match="seeds must be integers >= 0, got -1"):
        compare(policies, seeds=[-1, 0], output_dir=tmp_path)
    with pytest.raises(ValueError, match="reference 'z' matches none"):
        compare(policies, seeds=range(2), reference="z", output_dir=tmp_path)
    with pytest.raises(ValueError, match="repeated: \\['a'\\]"):
        compare([("a", None), ("a", None)], seeds=range(2), output_dir=tmp_path)


@pytest.mark.parametrize("text", ["1000", "1000-1100", "a:b", "1100:1000", "-1:5", "1:2:3", ":5"])
def test_cli_seeds_rejects_malformed_range(text, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.build_parser().parse_args(["compare", f"--seeds={text}"])  # "=": "-1:5" is no option
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert f"invalid seed range {text!r}" in err and "START:STOP" in err


def test_cli_seeds_range_and_conflict(capsys):
    args = cli.build_parser().parse_args(["compare", "--seeds", "1000:1100"])
    assert args.seeds == range(1000, 1100) and args.episodes is None and args.seed is None
    assert cli.build_parser().parse_args(["compare", "--seeds", "5:5"]).seeds == range(5, 5)
    with pytest.raises(SystemExit):
        cli.main(["compare", "--seeds", "0:3", "--episodes", "3"])
    assert "replaces --episodes/--seed" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.build_parser().parse_args(["compare", "--episodes", "-2"])
    assert "invalid value '-2': expected an integer >= 0" in capsys.readouterr().err


def test_compare_with_regret_solves_each_episodes_clairvoyant_optimum(tmp_path):
    """J* per random episode (kept on disk), J to the touchdown instant, regret J - J* >= 0 on successes."""
    from baselines.scenario_policies import ScenarioPolicy

    rows = compare([("LQR", ScenarioPolicy("lqr"))], seeds=range(1003, 1005), output_dir=tmp_path, progress=False,
                   regret=True, processes=1, plots=True)
    columns, solved = _read_csv(tmp_path / "clairvoyant.csv")
    assert len(solved) == 2 and all(entry["status"] == "Solve_Succeeded" for entry in solved)
    _, episodes = _read_csv(tmp_path / "episodes.csv")
    random = [e for e in episodes if e["scenario"].startswith("random")]
    for episode, entry in zip(sorted(random, key=lambda e: e["seed"]), sorted(solved, key=lambda e: e["seed"])):
        assert float(episode["cost_J_star"]) == float(entry["cost_J_star"])
        # The env's J charges the whole touchdown step (0.1 s, 0.0065 of J at most); J to the instant less.
        assert 0.0 < float(episode["cost_J"]) - float(episode["cost_J_touchdown"]) < 0.0066
        if episode["success"] == "True":
            assert float(episode["regret"]) == pytest.approx(
                float(episode["cost_J_touchdown"]) - float(episode["cost_J_star"]))
            assert float(episode["regret"]) > -1e-3  # J* is a lower bound
    summary = next(r for r in rows if r["scenario"].startswith("random"))
    assert summary["regret_episodes"] == sum(e["success"] == "True" for e in random) > 0
    assert (tmp_path / "regret_distribution.png").exists()
