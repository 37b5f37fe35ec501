"""The results' CSVs of the paper's experiment and of the benchmarks, as the site's tables read them."""
import csv
import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from baselines import experiment
from baselines.experiment import (COMPARISON_COLUMNS, COMPARISON_ROWS, PAPER, TRACKER_COLUMNS, read_comparison,
                                  solve_comparison, track_comparison, write_comparison)
from baselines.solution import RendezvousSolution
from towcable.cli import main
from towcable_env import model

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "agents" / "trained" / "solution.npz"


def read_rows(path):
    with open(path, newline="") as handle:
        reader = csv.DictReader(handle)
        return reader.fieldnames, list(reader)


@pytest.fixture(autouse=True)
def headless(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("MPLBACKEND", "Agg")


def test_the_comparison_keeps_each_problems_column_and_the_papers_figures(tmp_path):
    solution = RendezvousSolution.load(SHIPPED)
    check = solution.verify()
    values = solve_comparison(solution, 12.5, check)
    assert values["rendezvous time t_f"] == f"{solution.final_time:.2f}"
    assert values["cost J (time + effort)"] == f"{solution.cost:.4f}"
    assert values["re-integrated vs pseudospectral states, largest difference"] == f"{check['max_error_percent']:.4f}"
    assert float(values["lowest aircraft altitude"]) >= 100.0  # the operational floor
    assert values["aircraft below the ground from"] == "never"
    assert values["the multi-start (every final-time guess)"] == "12.5"
    assert values["mesh continuation N"] == " ".join(str(stage["node_count"]) for stage in solution.stages)

    path = tmp_path / "paper_comparison.csv"
    write_comparison(path, "operational", values)
    write_comparison(path, "paper", {"rendezvous time t_f": "35.66"})
    columns, rows = read_rows(path)
    assert tuple(columns) == COMPARISON_COLUMNS
    assert [row["quantity"] for row in rows] == [row[0] for row in COMPARISON_ROWS]
    table = read_comparison(path)
    assert table["rendezvous time t_f"]["ours_operational"] == values["rendezvous time t_f"]  # kept
    assert table["rendezvous time t_f"]["ours_paper_problem"] == "35.66"
    assert float(table["rendezvous time t_f"]["paper"]) == PAPER["final_time"]
    assert float(table["LQR tracker (finite-horizon) through the paper's two gusts: miss"]["paper"]) == PAPER["lqr_miss"]
    assert table["open loop through the paper's two gusts: miss"]["ours_operational"] == ""  # track's, not solve's

    with pytest.raises(ValueError, match="constraints must be one of"):
        write_comparison(path, "bogus", values)
    with pytest.raises(ValueError, match="unknown quantities"):
        write_comparison(path, "paper", {"no such row": "1"})
    with pytest.raises(ValueError, match="mode must be"):
        track_comparison({}, mode="bogus")


def test_solve_paper_problem_writes_its_own_column(tmp_path):
    path = tmp_path / "paper_comparison.csv"
    write_comparison(path, "operational", {"rendezvous time t_f": "41.39"})
    assert main(["solve", "--constraints", "paper", "--nodes", "30", "--guesses", "35", "--output",
                 str(tmp_path / "paper.npz"), "--figures", str(tmp_path / "figures"),
                 "--results-dir", str(tmp_path)]) == 0
    solution = RendezvousSolution.load(tmp_path / "paper.npz")
    table = read_comparison(path)
    assert table["rendezvous time t_f"]["ours_operational"] == "41.39"
    assert table["rendezvous time t_f"]["ours_paper_problem"] == f"{solution.final_time:.2f}"
    assert table["mesh continuation N"]["ours_paper_problem"] == "30"
    lowest = solution.states[:, 1].min() - model.GROUND_HEIGHT
    assert table["lowest aircraft altitude"]["ours_paper_problem"] == f"{lowest:.1f}"


def test_track_random_gusts_writes_the_tracker_table(tmp_path, monkeypatch, capsys):
    """Two of the table's trackers on two seeds, through the CLI; each episode as the project's runner flies it."""
    from agents.episodes import run_episodes
    from baselines.scenario_policies import ScenarioPolicy

    variants = (("open loop", "open-loop", 1.0, 0.0), ("LQR, terminal_tip_weight=1e6", "lqr", 1.0, 1e6))
    monkeypatch.setattr(experiment, "TRACKER_VARIANTS", variants)
    assert main(["track", "--solution", str(SHIPPED), "--figures", str(tmp_path / "figures"),
                 "--results-dir", str(tmp_path), "--random-gusts", "2", "--seed", "1000"]) == 0
    assert "LQR, terminal_tip_weight=1e6" in capsys.readouterr().out
    columns, rows = read_rows(tmp_path / "tracker_random_gusts.csv")
    assert tuple(columns) == TRACKER_COLUMNS
    assert [row["tracker"] for row in rows] == ["open loop", "LQR, terminal_tip_weight=1e6"]
    for row, (_, kind, margin, weight) in zip(rows, variants):
        assert row["seeds"] == "1000-1001" and row["episodes"] == "2"
        assert row["aircraft_lag_s"] == "33 1"  # the env's default aircraft
        results = run_episodes(ScenarioPolicy(kind, safety_margin=margin,
                                              **({"terminal_tip_weight": weight} if kind == "lqr" else {})),
                               range(1000, 1002))
        summary = results.summary()
        assert int(row["successes"]) == summary["successes"]
        assert float(row["miss_median_m"]) == pytest.approx(summary["miss_median_m"], rel=1e-6)
        assert float(row["miss_p95_m"]) == pytest.approx(summary["miss_p95_m"], rel=1e-6)
        assert int(row["touchdowns"]) == summary["touchdowns"]
        if summary["touchdowns"]:
            assert float(row["touchdown_mean_s"]) == pytest.approx(summary["rendezvous_time_mean_s"], rel=1e-6)
    comparison = read_comparison(tmp_path / "paper_comparison.csv")  # the paper's gusts too
    assert float(comparison["open loop through the paper's two gusts: miss"]["ours_operational"]) > 1.0


def test_random_gust_trackers_refuse_bad_variants():
    with pytest.raises(ValueError, match="at least one seed"):
        experiment.random_gust_trackers([])
    with pytest.raises(ValueError, match="needs kind 'lqr'"):
        experiment.random_gust_trackers([1000], variants=(("x", "open-loop", 1.0, 1e6),))


# -- the benchmarks' --csv -----------------------------------------------------------------------------------------

@pytest.fixture
def benchmarks(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    return lambda name: importlib.import_module(name)


def check_ratios(rows):
    """Every row's ratio_to_peer is its value over its peer's (same measure) in the same file."""
    values = {(row["case"], row["measure"]): float(row["value"]) for row in rows}
    peered = [row for row in rows if row["peer"]]
    for row in peered:
        peer = values.get((row["peer"], row["measure"]))
        if peer is not None:
            assert float(row["ratio_to_peer"]) == pytest.approx(float(row["value"]) / peer, rel=1e-9)
    return peered


def run_benchmark(name, *arguments, tmp_path):
    from towcable_env import jit

    path = tmp_path / f"{name}.csv"
    # the compiled kernels this process loaded (the tests' own cache of optima holds none: a compile would take minutes)
    environment = {**os.environ, "TOWCABLE_CACHE_DIR": str(jit.CACHE_DIRECTORY.parent)}
    completed = subprocess.run([sys.executable, str(ROOT / "benchmarks" / f"{name}.py"), *arguments, "--csv",
                                str(path)], capture_output=True, text=True, timeout=300, cwd=tmp_path, env=environment)
    assert completed.returncode == 0, completed.stderr[-2000:]
    assert f"wrote {path}" in completed.stdout
    columns, rows = read_rows(path)
    from bench_results import COLUMNS

    assert tuple(columns) == COLUMNS
    assert all(row["machine"] and row["commit"] and row["settings"] for row in rows)
    return completed.stdout, rows


def test_bench_results_rows_and_file(tmp_path, benchmarks):
    bench_results = benchmarks("bench_results")
    rows = [bench_results.row("a", "steps/s", 200.0, "steps/s", "b", 100.0),
            bench_results.row("b", "steps/s", 100.0, "steps/s", "b", 100.0), bench_results.row("c", "build", 2.0, "s")]
    assert rows[0]["ratio_to_peer"] == 2.0 and rows[2]["ratio_to_peer"] == "" and rows[2]["peer"] == ""
    with pytest.raises(ValueError, match="needs the peer's name"):
        bench_results.row("a", "steps/s", 1.0, "steps/s", peer_value=2.0)
    with pytest.raises(ValueError, match="no rows"):
        bench_results.write_benchmark_csv(tmp_path / "none.csv", [], "")
    bench_results.write_benchmark_csv(tmp_path / "out.csv", rows, "seconds=1")
    columns, written = read_rows(tmp_path / "out.csv")
    assert tuple(columns) == bench_results.COLUMNS and len(written) == 3
    assert written[0]["settings"] == "seconds=1" and written[0]["commit"] != ""
    assert check_ratios(written)


def test_bench_row_builders(benchmarks):
    bench_training = benchmarks("bench_training")
    rows = bench_training.result_rows("ppo", [[100.0, 120.0], [50.0, 60.0], [90.0, 30.0]])
    best = {row["case"]: row for row in rows if row["measure"] == "steps/s (best round)"}
    assert best["PPO / CableRendezvous-v0 / DummyVecEnv"]["value"] == 60.0
    assert best["PPO / CableRendezvous-v0 / DummyVecEnv"]["ratio_to_peer"] == pytest.approx(0.5)
    slowest = {row["case"]: row for row in rows if row["measure"] == "steps/s (slowest round)"}
    assert slowest["PPO / CableRendezvous-v0 / SB3CableVecEnv (native batch)"]["ratio_to_peer"] == pytest.approx(0.3)
    bench_mpc = benchmarks("bench_mpc")
    decisions = bench_mpc.decision_rows("NMPC", [0.001, 0.002, 0.010])
    assert [row["measure"] for row in decisions] == ["decision median", "decision p95", "decision max"]
    assert decisions[0]["value"] == pytest.approx(2.0) and decisions[2]["value"] == pytest.approx(10.0)


def test_bench_env_csv(tmp_path, benchmarks):
    printed, rows = run_benchmark("bench_env", "--seconds", "0.02", tmp_path=tmp_path)
    assert "Pendulum-v1 (peer)" in printed and "runs=1 (median)" in rows[0]["settings"]
    cases = [row["case"] for row in rows]
    assert cases[0] == "Pendulum-v1" and "CableRendezvous-v0 vector x4096" in cases and len(rows) == 7
    assert rows[-1]["peer"] == "CableRendezvous-v0 vector x4096"  # the 8-link one against the calm one
    assert len(check_ratios(rows)) == len(rows)


def test_bench_env_runs_give_the_median_and_the_range(tmp_path, benchmarks):
    """``--runs 3``: each case's median (against its peer's median), its slowest and its fastest run."""
    printed, rows = run_benchmark("bench_env", "--seconds", "0.02", "--runs", "3", tmp_path=tmp_path)
    assert "runs=3 (median)" in rows[0]["settings"] and len(rows) == 21
    by = {(row["case"], row["measure"]): float(row["value"]) for row in rows}
    for case in {row["case"] for row in rows}:
        assert by[case, "steps/s, slowest run"] <= by[case, "steps/s"] <= by[case, "steps/s, fastest run"]
    assert len(check_ratios(rows)) == 7  # the medians; the range has no peer


def test_bench_pseudospectral_csv(tmp_path, benchmarks):
    printed, rows = run_benchmark("bench_pseudospectral", "--nodes", "30", "--skip-multistart", tmp_path=tmp_path)
    assert "one continuation" in printed
    wall = next(row for row in rows if row["measure"] == "wall time (build + solve)")
    assert wall["case"] == "one continuation N = 30 from 33 s"
    assert float(wall["ratio_to_peer"]) == pytest.approx(float(wall["value"]) / PAPER["solve_seconds"])
    assert "nodes=30" in wall["settings"]


def test_bench_training_csv(tmp_path, benchmarks):
    printed, rows = run_benchmark("bench_training", "--algos", "ppo", "--steps", "256", "--warmup", "256",
                                  "--repeats", "1", "--n-envs", "1", tmp_path=tmp_path)
    assert "| PPO | Pendulum-v1 |" in printed
    assert len(rows) == 6 and len(check_ratios(rows)) == 6
