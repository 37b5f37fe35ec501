"""``towcable train`` ends with a short summary table; run.json keeps the whole record."""
import json
from pathlib import Path

from agents import train as train_module
from agents.train import TEST_SEED, run_directory
from towcable.cli import main

#: A real run's record (the shipped SAC's first seed): what train() returns and writes as run.json.
RECORD = json.loads((Path(__file__).resolve().parents[1] / "agents" / "trained" / "runs" / "sac_seed0" /
                     "run.json").read_text())


def test_train_prints_a_summary_table_not_the_record(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("COLUMNS", "200")  # rich's width: no wrapped paths
    run_dir = run_directory(tmp_path / "runs", "sac", RECORD["seed"])
    calls = []

    def fake_train(algo, **kwargs):
        calls.append((algo, kwargs["seed"], kwargs["log_dir"]))
        run_dir.mkdir(parents=True)
        for name in ("model.zip", "best_model.zip", "run.json"):
            (run_dir / name).write_text("")
        return RECORD

    monkeypatch.setattr(train_module, "train", fake_train)
    assert main(["train", "--algo", "sac", "--seed", str(RECORD["seed"]), "--log-dir", str(tmp_path / "runs")]) == 0
    assert calls == [("sac", RECORD["seed"], str(tmp_path / "runs"))]
    out = capsys.readouterr().out
    assert '"hyperparams"' not in out and not out.lstrip().startswith("{")  # not the JSON record
    assert len(out.splitlines()) < 40
    for text in (str(run_dir), RECORD["env_id"], "SAC", f"{RECORD['timesteps_done']:,} of {RECORD['n_timesteps']:,}",
                 str(run_dir / "model.zip"), str(run_dir / "best_model.zip"), str(run_dir / "run.json")):
        assert text in out, text
    assert "pretrained_model.zip" in out  # evaluated, though not saved in this fake run directory
    for name in ("pretrained_model", "model", "best_model"):
        figures = RECORD[f"final_eval_{name}"]
        line = next(line for line in out.splitlines() if f" {name}.zip " in line)
        for text in (f"{TEST_SEED}..{TEST_SEED + figures['episodes'] - 1}", f"{figures['success_rate']:.1%}",
                     f"[{figures['success_ci_low']:.1%}, {figures['success_ci_high']:.1%}]"):
            assert text in line, (text, line)


def test_a_run_without_final_evaluation_says_so(tmp_path):
    from rich.console import Console

    record = {key: value for key, value in RECORD.items() if not key.startswith("final_eval_")}
    console = Console(file=None, width=200, record=True)
    with console.capture() as capture:
        console.print(train_module.run_summary(record, tmp_path))
    assert "no final evaluation" in capture.get() and str(tmp_path) in capture.get()


def test_a_task_run_names_its_own_test_seeds(tmp_path):
    """An any-start run is evaluated on its task's test seeds (2000..), and the table says so, not 1000..."""
    from rich.console import Console

    from agents.tasks import TASKS
    from towcable_env import ANY_START_ENV_ID

    record = {**RECORD, "env_id": ANY_START_ENV_ID}
    console = Console(file=None, width=200, record=True)
    with console.capture() as capture:
        console.print(train_module.run_summary(record, tmp_path))
    first, episodes = TASKS[ANY_START_ENV_ID].test_seeds.start, RECORD["final_eval_model"]["episodes"]
    line = next(line for line in capture.get().splitlines() if " model.zip " in line)
    assert f"{first}..{first + episodes - 1}" in line and f"{TEST_SEED}.." not in line, line


def test_a_pretrained_run_shows_what_rl_gained_over_its_start(tmp_path):
    """A run pretrained by DAgger records its RL models paired against the pretrained one (final_eval_paired); the
    table shows each model's gained / lost episodes and McNemar p beside its figures."""
    from rich.console import Console

    record = json.loads((Path(__file__).resolve().parents[1] / "agents" / "trained" / "runs" / "ppo_robust_seed2" /
                         "run.json").read_text())
    console = Console(file=None, width=250, record=True)
    with console.capture() as capture:
        console.print(train_module.run_summary(record, tmp_path))
    text = capture.get()
    best = record["final_eval_paired"]["best_model"]
    line = next(line for line in text.splitlines() if " best_model.zip " in line)
    assert f"+{best['policy_only']} / -{best['reference_only']} ({best['mcnemar_p']:.2g})" in line, line
    assert "against pretrained" in text
