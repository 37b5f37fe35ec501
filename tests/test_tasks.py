"""The task suite's runner (agents.tasks) and ``towcable task``."""
import csv

import numpy as np
import pytest

from agents import tasks
from agents.episodes import SCENARIO_KWARGS
from towcable.cli import build_parser, main
from towcable_env import ANY_START_ENV_ID, ENV_ID, ROBUST_ENV_ID, ROBUST_TURBULENCE


class ConstantPolicy:
    """A memoryless policy: the same action in every state."""

    def __init__(self, action):
        self.action = np.asarray(action, dtype=np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.tile(self.action, (len(observation), 1)), None


def test_the_tasks_run_from_easy_to_hard_on_disjoint_test_seeds():
    assert list(tasks.TASKS) == [ENV_ID, ANY_START_ENV_ID, ROBUST_ENV_ID]
    seeds = [set(task.test_seeds) for task in tasks.TASKS.values()]
    assert all(len(s) == 200 for s in seeds) and not (seeds[0] & seeds[1] or seeds[1] & seeds[2] or seeds[0] & seeds[2])
    # Apart from the robustness study's (3000-3199), the estimator's (5000-5219) and the tuning's (7000-7011).
    assert not any(s & set(range(3000, 3200)) | s & set(range(5000, 5220)) | s & set(range(7000, 7012)) for s in seeds)
    assert tasks.task_kwargs(ENV_ID) == SCENARIO_KWARGS
    assert tasks.task_kwargs(ANY_START_ENV_ID) == {**SCENARIO_KWARGS, "randomize_target": True,
                                                  "randomize_initial_state": True}
    assert tasks.task_kwargs(ROBUST_ENV_ID) == {**SCENARIO_KWARGS, "randomize_target": True,
                                                "randomize_initial_state": True, "randomize_physics": True,
                                                "turbulence": ROBUST_TURBULENCE}
    assert tasks.task(ROBUST_ENV_ID).teacher == tasks.ADAPTIVE_LABEL and tasks.task(ENV_ID).teacher == tasks.NMPC_LABEL


def test_run_task_writes_the_tables_and_pairs_every_policy_with_the_teacher(tmp_path):
    teacher = tasks.ADAPTIVE_LABEL  # the robust task's; a stand-in flies under its label
    policies = [(teacher, ConstantPolicy([0.0, -0.2, 0.3])), ("dive", ConstantPolicy([0.0, -0.6, 0.0]))]
    rows = tasks.run_task(ROBUST_ENV_ID, policies, episodes=4, output_dir=tmp_path, progress=False)
    directory = tmp_path / ROBUST_ENV_ID
    assert sorted(p.name for p in directory.iterdir()) == ["comparison.csv", "comparison.md", "episodes.csv",
                                                          "paired.csv", "paired.md"]
    assert [row["task"] for row in rows] == [ROBUST_ENV_ID] * 2 and set(rows[0]) == set(tasks.TASK_COLUMNS)
    assert rows[0]["scenario"] == f"{ROBUST_ENV_ID} (4000-4003)" and rows[0]["episodes"] == 4
    assert rows[0]["mcnemar_p"] == "" and rows[1]["teacher"] == teacher
    with open(directory / "paired.csv") as file:
        paired = list(csv.DictReader(file))
    assert [(row["policy"], row["reference"]) for row in paired] == [("dive", teacher)]
    assert rows[1]["mcnemar_p"] == float(paired[0]["mcnemar_p"])
    with open(directory / "episodes.csv") as file:
        episodes = list(csv.DictReader(file))
    assert [int(row["seed"]) for row in episodes[:4]] == [4000, 4001, 4002, 4003]
    import gymnasium as gym

    env = gym.make(ROBUST_ENV_ID)
    for row in episodes[:4]:  # the air each episode drew, as the env draws it from the seed
        env.reset(seed=int(row["seed"]))
        level = env.unwrapped.scenario.turbulence_level
        assert row["turbulence"] == ("none" if level is None else level)


def test_run_task_rejects_what_it_cannot_fly(tmp_path):
    with pytest.raises(ValueError, match="not a task of the suite"):
        tasks.run_task("CableDelivery-v0", [], output_dir=tmp_path)
    with pytest.raises(ValueError, match="episodes must be an integer from 1 to 200"):
        tasks.run_task(ENV_ID, [("a", ConstantPolicy([0, 0, 0]))], episodes=201, output_dir=tmp_path)
    with pytest.raises(ValueError, match="distinct"):
        tasks.run_task(ENV_ID, [("a", ConstantPolicy([0, 0, 0]))] * 2, episodes=1, output_dir=tmp_path)


def test_the_command_line_names_the_tasks(capsys):
    with pytest.raises(SystemExit):
        main(["task", "CableDelivery-v0"])
    assert "is not a task; the tasks: CableRendezvous-v0, CableRendezvousAnyStart-v0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["task"])  # an id or --all
    args = build_parser().parse_args(["task", "--all", "--episodes", "3", "--no-nmpc"])
    assert args.all and args.env_id is None and args.episodes == 3 and args.no_nmpc


def test_run_task_pairs_with_a_chosen_reference(tmp_path):
    policies = [("hover", ConstantPolicy([0.0, 0.0, 0.0])), ("dive", ConstantPolicy([0.0, -0.6, 0.0])),
                ("climb", ConstantPolicy([0.0, 0.6, 0.0]))]
    with pytest.raises(ValueError, match="reference 'glide' matches none"):  # before any episode
        tasks.run_task(ENV_ID, policies, episodes=2, output_dir=tmp_path, progress=False, reference="glide")
    assert not (tmp_path / ENV_ID / "episodes.csv").exists()
    rows = tasks.run_task(ENV_ID, policies, episodes=2, output_dir=tmp_path, progress=False, reference="hov")
    with open(tmp_path / ENV_ID / "paired.csv") as file:
        paired = list(csv.DictReader(file))
    assert [(row["policy"], row["reference"]) for row in paired] == [("dive", "hover"), ("climb", "hover")]
    assert [row["teacher"] for row in rows] == ["hover"] * 3 and rows[0]["mcnemar_p"] == ""


def test_model_labels_tell_apart_files_of_the_same_name(tmp_path):
    from agents.compare import model_labels

    paths = [tmp_path / "run0" / "seed0" / "best_model.zip", tmp_path / "run1" / "seed0" / "best_model.zip",
             tmp_path / "seed1" / "best_model.zip", tmp_path / "ppo.zip"]
    assert model_labels(paths) == ["run0/seed0/best_model", "run1/seed0/best_model", "seed1/best_model", "ppo"]
    with pytest.raises(ValueError, match="cannot be told apart"):
        model_labels([tmp_path / "ppo.zip", tmp_path / "." / "ppo.zip"])


def test_the_command_line_flies_models_alone_against_a_reference(monkeypatch, tmp_path, capsys):
    import agents.loading

    flown = {}

    def fake_run_task(env_id, policies, episodes, output_dir, progress=True, reference=None):
        flown.update(env_id=env_id, labels=[label for label, _ in policies], reference=reference)
        return []

    monkeypatch.setattr(agents.loading, "load_agent", lambda path: ConstantPolicy([0.0, 0.0, 0.0]))
    monkeypatch.setattr(tasks, "run_task", fake_run_task)
    models = [str(tmp_path / name / "best_model.zip") for name in ("seed0", "seed1")] + [str(tmp_path / "ppo.zip")]
    assert main(["task", ROBUST_ENV_ID, "--no-baselines", "--model", *models, "--reference", "ppo",
                 "--no-progress-bar"]) == 0
    assert flown == {"env_id": ROBUST_ENV_ID, "labels": ["seed0/best_model", "seed1/best_model", "ppo"],
                     "reference": "ppo"}
    with pytest.raises(SystemExit):
        main(["task", ROBUST_ENV_ID, "--no-baselines"])
    assert "--no-baselines: flies only the --model files" in capsys.readouterr().err
