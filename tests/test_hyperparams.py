"""agents/hyperparams/*.yml: valid for towcable train (agents.zoo_config) and for rl-baselines3-zoo unchanged."""
import inspect
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from agents import train as train_module
from agents.zoo_config import (ENV_ID, HYPERPARAMS_DIR, PROJECT_KEYS, PROJECT_SECTION, RESIDUAL_WRAPPER,
                               RESIDUAL_WRAPPER_KWARGS, ConfigError, load_config)

REPO = Path(__file__).resolve().parents[1]
SHIPPED = {"ppo.yml": "ppo", "sac.yml": "sac", "ppo_residual.yml": "ppo", "sac_residual.yml": "sac",
           "ppo_paper_expert.yml": "ppo", "ppo_delivery.yml": "ppo", "sac_delivery.yml": "sac",
           "ppo_turbulent.yml": "ppo", "sac_turbulent.yml": "sac", "ppo_anystart.yml": "ppo",
           "ppo_robust.yml": "ppo", "sac_anystart.yml": "sac", "sac_robust.yml": "sac", "tqc_anystart.yml": "tqc",
           "sac_calql_anystart.yml": "sac",
           "sac_bc_anystart.yml": "sac", "sac_bc_strong_anystart.yml": "sac",
           "sac_ibrl_anystart.yml": "sac", "sac_ibrl_robust.yml": "sac",
           "sac_ibrl_anystart_1s.yml": "sac", "ppo_anystart_1s.yml": "ppo", "ppo_anystart_bc.yml": "ppo",
           "ppo_anystart_no_history.yml": "ppo", "ppo_robust_no_history.yml": "ppo"}
#: Each file's env id, its top-level key (the zoo's layout); the others train on ENV_ID.
ENV_OF = {"ppo_delivery.yml": "CableDelivery-v0", "sac_delivery.yml": "CableDelivery-v0",
          "ppo_turbulent.yml": "CableRendezvousTurbulent-v0", "sac_turbulent.yml": "CableRendezvousTurbulent-v0",
          "ppo_anystart.yml": "CableRendezvousAnyStart-v0", "sac_anystart.yml": "CableRendezvousAnyStart-v0",
          "sac_calql_anystart.yml": "CableRendezvousAnyStart-v0",
          "sac_bc_anystart.yml": "CableRendezvousAnyStart-v0",
          "sac_bc_strong_anystart.yml": "CableRendezvousAnyStart-v0",
          "tqc_anystart.yml": "CableRendezvousAnyStart-v0", "sac_ibrl_anystart.yml": "CableRendezvousAnyStart-v0",
          "sac_ibrl_anystart_1s.yml": "CableRendezvousAnyStart-v0", "ppo_anystart_1s.yml": "CableRendezvousAnyStart-v0",
          "ppo_anystart_bc.yml": "CableRendezvousAnyStart-v0", "ppo_anystart_no_history.yml": "CableRendezvousAnyStart-v0",
          "sac_ibrl_robust.yml": "CableRendezvousRobust-v0",
          "ppo_robust.yml": "CableRendezvousRobust-v0", "ppo_robust_no_history.yml": "CableRendezvousRobust-v0", "sac_robust.yml": "CableRendezvousRobust-v0"}


def test_the_shipped_files_are_the_ones_we_test():
    assert sorted(p.name for p in HYPERPARAMS_DIR.glob("*.yml")) == sorted(SHIPPED)


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_files_validate_and_keep_our_keys_out_of_the_zoo_block(name):
    config = load_config(HYPERPARAMS_DIR / name, SHIPPED[name])
    data = yaml.safe_load((HYPERPARAMS_DIR / name).read_text())
    env_id = ENV_OF.get(name, ENV_ID)
    assert set(data) == {env_id, PROJECT_SECTION} and config.env_id == env_id
    assert not set(data[env_id]) & (set(PROJECT_KEYS) | {"terminal_miss_weight"})
    if "residual" in name:
        assert config.residual is not None and "env_wrapper" in data[env_id]
    elif config.history_length is not None:  # the observation history, as the zoo names it
        assert config.residual is None and data[env_id]["env_wrapper"][0] == "towcable_env.wrappers.LastActionObservation"
    else:
        assert config.residual is None and "env_wrapper" not in data[env_id]


def test_residual_wrapper_arguments_match_the_wrapper():
    from agents.residual import ResidualActionWrapper

    parameters = set(inspect.signature(ResidualActionWrapper.__init__).parameters) - {"self", "env", "base_policy"}
    assert parameters == set(RESIDUAL_WRAPPER_KWARGS)


def write_yaml(tmp_path, block_changes=None, project=None, extra_top=None, base="ppo.yml"):
    data = yaml.safe_load((HYPERPARAMS_DIR / base).read_text())
    data[ENV_ID].update(block_changes or {})
    if project is not None:
        data[PROJECT_SECTION] = project
    data.update(extra_top or {})
    path = tmp_path / "hyperparams.yml"
    path.write_text(yaml.safe_dump(data))
    return path


BAD = [
    ({"block_changes": {"batch_size": "256"}}, r"batch_size: got '256' \(str\); allowed: PPO's batch_size: int"),
    ({"block_changes": {"n_envs": 2.5}}, r"n_envs: got 2\.5 \(float\); allowed: .*integer >= 1"),
    ({"block_changes": {"bacth_size": 64}}, r"bacth_size: unknown key \(did you mean batch_size\?\); allowed"),
    ({"block_changes": {"eval_freq": 1000}}, r"eval_freq: a towcable key.*'towcable:' section"),
    ({"block_changes": {"terminal_miss_weight": 1.0}}, r"terminal_miss_weight: removed"),
    ({"block_changes": {"seed": 3}}, r"seed: set from the command line"),
    ({"block_changes": {"frame_stack": 2}}, r"frame_stack: a zoo key that towcable train does not support"),
    ({"block_changes": {"learning_rate": "fast"}}, r"learning_rate: 'fast' is not a schedule"),
    ({"block_changes": {"normalize": "dict(norm_ob=True)"}}, r"normalize: unknown VecNormalize argument 'norm_ob'"),
    ({"block_changes": {"policy": "MlpPolicyy"}}, r"policy: got 'MlpPolicyy'; allowed: one of \['MlpPolicy'"),
    ({"block_changes": {"n_timesteps": "1e6"}}, r"n_timesteps: got '1e6' \(str\)"),
    ({"block_changes": {"env_wrapper": "agents.residual.Other"}}, r"env_wrapper: unsupported wrapper"),
    ({"block_changes": {"env_wrapper": {RESIDUAL_WRAPPER: {"scale": 0.1, "margin": 3}}}},
     r"env_wrapper: unknown agents\.residual\.ResidualActionWrapper argument 'margin'"),
    ({"project": {"eval_freq": "often"}}, r"towcable\.eval_freq: got 'often' \(str\); allowed: env steps"),
    ({"project": {"n_eval": 3}}, r"towcable\.n_eval: unknown key; allowed: \['eval_freq'"),
    ({"extra_top": {"Pendulum-v1": {"n_timesteps": 10}}}, r"Pendulum-v1: unknown top-level key"),
]


@pytest.mark.parametrize("change, message", BAD, ids=[m.split(":")[0].split("\\")[0] for _, m in BAD])
def test_invalid_file_fails_before_any_env_and_leaves_no_run_dir(tmp_path, monkeypatch, change, message):
    def no_env(*args, **kwargs):
        raise AssertionError("an env was built before the hyperparameters were validated")

    monkeypatch.setattr(train_module, "build_env", no_env)
    path = write_yaml(tmp_path, **change)
    with pytest.raises(ValueError, match=message) as error:
        train_module.train("ppo", hyperparams_path=path, log_dir=tmp_path / "runs", progress_bar=False, verbose=0)
    assert str(path) in str(error.value)
    assert not (tmp_path / "runs").exists()


#: (base file, algo, env block changes or None, towcable section or None, the message): the schemas' other errors.
MORE_BAD = [
    ("ppo.yml", "ppo", {"gamma": "0.99"}, None, r"gamma: got '0\.99' \(str\); allowed: PPO's gamma: float"),
    ("ppo.yml", "ppo", {"n_epochs": True}, None, r"n_epochs: got True \(bool\); allowed: PPO's n_epochs: int"),
    ("ppo.yml", "ppo", {"n_timesteps": None}, None, r"n_timesteps: got None \(null\); allowed: the training budget"),
    ("ppo.yml", "ppo", {"clip_range": "lin_fast"}, None, r"clip_range: 'lin_fast' is not a schedule"),
    ("ppo.yml", "ppo", {"normalize": "dict(clip_obs='big')"}, None,
     r"normalize: clip_obs: got 'big' \(str\); allowed: VecNormalize's clip_obs: float = 10\.0"),
    ("ppo.yml", "ppo", {"normalize": "dict(norm_obs=True"}, None, r"normalize: cannot read 'dict\(norm_obs=True'"),
    ("ppo.yml", "ppo", {"env_wrapper": {RESIDUAL_WRAPPER: {"scale": -1}}}, None,
     r"env_wrapper: scale: got -1 \(int\); allowed: the residual's scale, a finite number > 0"),
    ("ppo.yml", "ppo", {"env_kwargs": {"gustz": "random"}}, None, r"env_kwargs: unknown keyword argument\(s\) \['gustz'\]"),
    ("ppo.yml", "ppo", {"env_kwargs": {"control_period": 5.0}}, None, r"env_kwargs: control_period"),
    ("ppo.yml", "ppo", {"env_kwargs": [1, 2]}, None, r"env_kwargs: got \[1, 2\] \(list\); allowed: a mapping"),
    ("sac.yml", "sac", {"replay_buffer_class": "HerReplayBuffer"}, None,
     r"replay_buffer_class: a zoo key that towcable train does not support"),
    ("sac.yml", "sac", {"replay_buffer_kwargs": "dict(n_steps=3"}, None, r"replay_buffer_kwargs: cannot read"),
    ("sac.yml", "sac", {"ent_coef": [0.1]}, None, r"ent_coef: got \[0\.1\] \(list\); allowed: SAC's ent_coef"),
    ("sac.yml", "sac", None, ["eval_freq"], r"towcable: must be a mapping of \['eval_freq'"),
    ("sac.yml", "sac", None, {"n_eval_episodes": 0}, r"towcable\.n_eval_episodes: got 0 \(int\); allowed: episodes"),
]


@pytest.mark.parametrize("base, algo, block_changes, project, message", MORE_BAD,
                         ids=[m.split(":")[0].split("\\")[0] for *_, m in MORE_BAD])
def test_the_schemas_report_a_bad_value_naming_the_key_and_what_is_allowed(tmp_path, base, algo, block_changes,
                                                                           project, message):
    path = write_yaml(tmp_path, block_changes=block_changes, project=project, base=base)
    with pytest.raises(ConfigError, match=message) as error:
        load_config(path, algo)
    assert str(path) in str(error.value)


def test_the_algorithm_arguments_are_the_installed_sb3_classes(monkeypatch, tmp_path):
    """The env block's schema reads the SB3 class's signature at run time: an argument SB3 adds is accepted and
    typed, one it lacks is an unknown key; every argument of PPO's and SAC's is a field."""
    from stable_baselines3 import PPO, SAC

    from agents import zoo_config

    for algo, cls in (("ppo", PPO), ("sac", SAC)):
        settable = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "policy_kwargs"} - set(
            zoo_config.RESERVED_KEYS) - set(zoo_config.ZOO_ONLY_KEYS)
        assert settable and settable <= set(zoo_config.block_model(algo).model_fields)

    class NewerPPO(PPO):
        """A future PPO: one argument more (new_option), one less (sde_sample_freq)."""

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)

    signature = inspect.signature(PPO.__init__)
    NewerPPO.__init__.__signature__ = signature.replace(parameters=[
        *(p for name, p in signature.parameters.items() if name != "sde_sample_freq"),
        inspect.Parameter("new_option", inspect.Parameter.KEYWORD_ONLY, default=3, annotation=int)])
    monkeypatch.setattr(zoo_config, "algorithm_class", lambda algo: NewerPPO)
    zoo_config.block_model.cache_clear()
    zoo_config.algorithm_parameters.cache_clear()
    try:
        assert load_config(write_yaml(tmp_path, block_changes={"new_option": 5}), "ppo").algo_kwargs["new_option"] == 5
        with pytest.raises(ConfigError, match=r"new_option: got 'many' \(str\); allowed: NewerPPO's new_option: int"):
            load_config(write_yaml(tmp_path, block_changes={"new_option": "many"}), "ppo")
        with pytest.raises(ConfigError, match=r"sde_sample_freq: unknown key; allowed: .*NewerPPO's arguments "
                                              r"\['batch_size', .*'new_option', 'normalize_advantage', [^]]*\]$"):
            load_config(write_yaml(tmp_path, block_changes={"sde_sample_freq": 4}), "ppo")
    finally:
        zoo_config.block_model.cache_clear()
        zoo_config.algorithm_parameters.cache_clear()


def test_every_problem_of_a_file_is_reported_at_once(tmp_path):
    path = write_yaml(tmp_path, block_changes={"batch_size": "256", "n_envs": 0})
    with pytest.raises(ValueError, match=r"(?s)batch_size.*n_envs"):
        load_config(path, "ppo")


def test_sac_keys_and_types_come_from_sac(tmp_path):
    path = write_yaml(tmp_path, base="sac.yml", block_changes={"train_freq": [1, "episode"],
                                                               "learning_rate": "lin_3e-4"})
    config = load_config(path, "sac")
    assert config.algo_kwargs["train_freq"] == [1, "episode"]
    with pytest.raises(ValueError, match="n_epochs: unknown key"):
        load_config(write_yaml(tmp_path, base="sac.yml", block_changes={"n_epochs": 3}), "sac")
    with pytest.raises(ValueError, match=r"train_freq: got \[1, 2\]"):
        load_config(write_yaml(tmp_path, base="sac.yml", block_changes={"train_freq": [1, 2]}), "sac")


def test_command_line_values_are_checked_too(tmp_path):
    with pytest.raises(ValueError, match="n_timesteps must be an integer >= 1"):
        train_module.train("ppo", n_timesteps=0, log_dir=tmp_path / "runs")
    with pytest.raises(ValueError, match="algo must be one of"):
        train_module.train("dqn", log_dir=tmp_path / "runs")
    assert not (tmp_path / "runs").exists()


def test_unknown_policy_kwargs_fail_before_any_env(tmp_path, monkeypatch):
    monkeypatch.setattr(train_module, "build_env", lambda *a, **k: pytest.fail("env built"))
    path = write_yaml(tmp_path, block_changes={"policy_kwargs": "dict(net_arch=[8], widths=3)"})
    with pytest.raises(ValueError, match=r"policy_kwargs: unknown ActorCriticPolicy argument\(s\) \['widths'\]"):
        train_module.train("ppo", hyperparams_path=path, log_dir=tmp_path / "runs")
    assert not (tmp_path / "runs").exists()


def test_a_run_that_fails_after_validation_leaves_no_empty_run_dir(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("env construction failed")

    monkeypatch.setattr(train_module, "build_env", broken)
    with pytest.raises(RuntimeError, match="env construction failed"):
        train_module.train("ppo", log_dir=tmp_path / "runs", progress_bar=False, verbose=0)
    assert not (tmp_path / "runs" / "ppo_seed0").exists()


def test_cli_reports_a_bad_file_in_one_line(tmp_path, capsys):
    from towcable.cli import main

    path = write_yaml(tmp_path, block_changes={"batch_size": "256"})
    assert main(["train", "--algo", "ppo", "--hyperparams", str(path), "--log-dir", str(tmp_path / "runs")]) == 2
    assert "batch_size: got '256'" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


# -- rl-baselines3-zoo reads the files unchanged -----------------------------------------------------------------
#: Only to be fast: the zoo's own --hyperparams overrides, never edits of the files.
ZOO_FAST = {"ppo": ["n_envs:2", "n_steps:64", "batch_size:64", "n_epochs:1"], "sac": ["n_envs:2"], "tqc": ["n_envs:2"]}


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_rl_zoo_trains_from_the_shipped_file(name, tmp_path):
    pytest.importorskip("rl_zoo3")
    algo, env_id = SHIPPED[name], ENV_OF.get(name, ENV_ID)
    command = [sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", env_id, "--gym-packages",
               "towcable_env", "-conf", str(HYPERPARAMS_DIR / name), "-n", "300", "--eval-freq", "-1",
               "-f", str(tmp_path / "logs"), "--seed", "0", "--device", "cpu", "--num-threads", "1",
               "--hyperparams", *ZOO_FAST[algo]]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
           "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    # A guard against a hang, not a speed bar: the first process to make the env compiles its kernels (80-90 s
    # beside another test worker doing the same).
    result = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=400)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    run = tmp_path / "logs" / algo / f"{env_id}_1"
    assert (run / f"{env_id}.zip").is_file(), sorted(p.name for p in run.iterdir())
    config = (run / env_id / "config.yml").read_text()
    assert ("ResidualActionWrapper" in config) == ("residual" in name)
