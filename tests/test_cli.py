"""The command line, end to end on coarse meshes (the defaults are exercised by hand)."""
import os

import numpy as np
import pytest

from towcable.cli import build_parser, main

COARSE = ["--nodes", "30", "50", "--guesses", "35"]


@pytest.fixture(autouse=True)
def headless(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("MPLBACKEND", "Agg")


def test_solve_then_track_write_the_solution_and_the_papers_figures(tmp_path, capsys):
    solution_file = tmp_path / "solution.npz"
    results = tmp_path / "results"
    assert main(["solve", *COARSE, "--output", str(solution_file), "--figures", str(tmp_path / "nominal"),
                 "--results-dir", str(results)]) == 0
    printed = capsys.readouterr().out
    assert "final time t_f (s)" in printed and "32.78" in printed and "3.0390037" in printed
    assert solution_file.exists()
    with np.load(solution_file, allow_pickle=False) as data:
        assert data["states"].shape == (51, 10)

    assert main(["track", "--solution", str(solution_file), "--figures", str(tmp_path / "track"),
                 "--results-dir", str(results)]) == 0
    printed = capsys.readouterr().out
    lines = [line.strip() for line in printed.splitlines()]
    open_loop_miss = float(next(line for line in lines if line.startswith("open loop")).split()[2])
    lqr_miss = float(next(line for line in lines if line.startswith("LQR")).split()[1])
    assert lqr_miss < open_loop_miss
    # the ours-vs-paper table (docs/results/paper_comparison.csv): solve's rows and track's, the paper's beside
    from baselines.experiment import read_comparison
    from baselines.solution import RendezvousSolution

    table = read_comparison(results / "paper_comparison.csv")
    ours = {quantity: row["ours_operational"] for quantity, row in table.items()}
    assert ours["rendezvous time t_f"] == f"{RendezvousSolution.load(solution_file).final_time:.2f}"
    assert ours["mesh continuation N"] == "30 50" and table["mesh continuation N"]["paper"] == "30 50 70 90"
    assert float(ours["open loop through the paper's two gusts: miss"]) == open_loop_miss
    assert float(ours["LQR tracker (finite-horizon) through the paper's two gusts: miss"]) == lqr_miss
    assert table["rendezvous time t_f"]["paper"] == "32.78" and table["rendezvous time t_f"]["ours_paper_problem"] == ""
    names = sorted(os.listdir(tmp_path / "track"))
    assert names == ["fig3_horizontal.png", "fig4_vertical.png", "fig5_upper_link.png", "fig6_lower_link.png",
                     "fig7_reel.png", "fig8_controls.png", "fig9_tip_path.png"]


def test_demo_prints_the_episode_and_saves_a_frame(tmp_path, capsys):
    frame = tmp_path / "frame.png"
    assert main(["demo", "--nodes", "30", "50", "--frame", str(frame)]) == 0
    printed = capsys.readouterr().out
    assert "episode ended at t =" in printed and "touchdown" in printed
    assert frame.stat().st_size > 10_000


def test_help_and_bad_arguments():
    with pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args(["solve", "--constraints", "bogus"])
    assert exit_info.value.code == 2


SOFT_OPTIMUM = os.path.join(os.path.dirname(__file__), "..", "agents", "trained", "solution_soft5.npz")


def test_track_soft_delivers_through_the_papers_gusts(tmp_path, capsys):
    assert main(["track", "--touchdown", "soft", "--solution", SOFT_OPTIMUM, "--figures", str(tmp_path)]) == 0
    lines = [line.strip() for line in capsys.readouterr().out.splitlines()]
    assert any("CableDelivery-v0" in line for line in lines)
    lqr = next(line for line in lines if line.startswith("LQR")).split()
    miss, speed = float(lqr[1]), float(lqr[3])
    assert miss < 0.05 and speed <= 5.0 and "(no success)" not in " ".join(lqr)


def test_touchdown_arguments_that_do_not_fit_are_refused(tmp_path):
    with pytest.raises(SystemExit, match="is a 'soft' optimum"):
        main(["track", "--solution", SOFT_OPTIMUM, "--figures", str(tmp_path)])
    with pytest.raises(ValueError, match="applies to touchdown='soft' only"):
        main(["solve", "--max-touchdown-speed", "5", "--output", str(tmp_path / "s.npz")])
    with pytest.raises(SystemExit, match="--limits must be speeds > 0"):
        main(["delivery", "--limits", "5", "0", "--output-dir", str(tmp_path)])
