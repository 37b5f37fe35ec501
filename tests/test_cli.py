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
    assert main(["solve", *COARSE, "--output", str(solution_file), "--figures", str(tmp_path / "nominal")]) == 0
    printed = capsys.readouterr().out
    assert "final time t_f (s)" in printed and "32.78" in printed and "3.0390037" in printed
    assert solution_file.exists()
    with np.load(solution_file, allow_pickle=False) as data:
        assert data["states"].shape == (51, 10)

    assert main(["track", "--solution", str(solution_file), "--figures", str(tmp_path / "track")]) == 0
    printed = capsys.readouterr().out
    lines = [line.strip() for line in printed.splitlines()]
    open_loop_miss = float(next(line for line in lines if line.startswith("open loop")).split()[2])
    lqr_miss = float(next(line for line in lines if line.startswith("LQR")).split()[1])
    assert lqr_miss < open_loop_miss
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
