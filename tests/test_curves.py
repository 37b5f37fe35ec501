"""Learning curves (agents.curves): a row of panels per env id, a colour per configuration."""
import json

import matplotlib.image

from agents.curves import plot_learning_curves, run_family


def test_a_runs_family_is_its_name_without_the_seed():
    assert run_family("ppo_anystart_seed2") == "ppo_anystart"
    assert run_family("sac_seed10") == "sac" and run_family("seedless") == "seedless"


def _run(directory, env_id):
    directory.mkdir()
    (directory / "evaluations.csv").write_text("timesteps,wall_time_s,success_rate,mean_reward\n0,60,0.5,1\n"
                                               "1000,120,0.7,2\n")
    (directory / "run.json").write_text(json.dumps({"env_id": env_id}))
    return directory


def test_runs_of_two_env_ids_get_a_row_each(tmp_path):
    one = [_run(tmp_path / "ppo_seed0", "CableRendezvous-v0"), _run(tmp_path / "ppo_seed1", "CableRendezvous-v0")]
    other = _run(tmp_path / "ppo_anystart_seed0", "CableRendezvousAnyStart-v0")
    height = lambda path: matplotlib.image.imread(path).shape[0]  # noqa: E731
    single = height(plot_learning_curves(one, tmp_path / "one.png"))
    double = height(plot_learning_curves([*one, other], tmp_path / "two.png"))
    assert abs(double - 2 * single) <= 2
