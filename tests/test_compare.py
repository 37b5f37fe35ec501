"""agents.compare: one loop over policies and seeded scenarios, its table, CSV and plots."""
import csv

import numpy as np
import pytest

from agents.compare import COLUMNS, compare, default_policies, run_episodes

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def test_compare_two_policies_two_episodes(tmp_path, capsys):
    policies = default_policies(include_shipped=False)  # open loop and LQR
    assert [label for label, _ in policies] == ["open loop", "LQR"]
    rows = compare(policies, episodes=2, output_dir=tmp_path, progress=False)
    assert len(rows) == 2 * 3  # paper gusts, no gusts, random
    with open(tmp_path / "comparison.csv") as handle:
        reader = csv.DictReader(handle)
        assert tuple(reader.fieldnames) == COLUMNS
        lines = list(reader)
    assert len(lines) == 6 and {line["policy"] for line in lines} == {"open loop", "LQR"}
    assert {line["episodes"] for line in lines if line["scenario"].startswith("random")} == {"2"}
    for name in ("comparison.md", "tip_paths_paper.png", "miss_distribution.png"):
        assert (tmp_path / name).exists()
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
