"""agents: the SB3 VecEnv adapter, residual wrapper, training from the YAML files, loading models."""
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import towcable_env  # noqa: F401
from agents import load_agent
from agents.loading import algorithm_class, read_metadata
from agents.train import load_hyperparams, train
from agents.vec_env import SB3CableVecEnv, make_sb3_vec_env

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")

SMALL = {
    "ppo": {"n_envs": 4, "n_steps": 64, "batch_size": 64, "n_epochs": 1},
    "sac": {"n_envs": 4, "learning_starts": 64, "batch_size": 32, "buffer_size": 1000, "train_freq": 4,
            "gradient_steps": 1},
}


#: Demonstrations of a few seconds for tests (the shipped files pretrain for minutes).
TINY_DEMONSTRATIONS = {"episodes": 3, "dagger_rounds": 0, "epochs": 1, "batch_size": 256}


def test_adapter_same_step_autoreset_matches_native_env():
    """The adapter's episodes are the native env's, with SB3's same-step reset and terminal_observation."""
    n = 3
    ours = SB3CableVecEnv(n)
    ours.seed(7)
    obs = ours.reset()
    native = gym.make_vec("CableRendezvous-v0", num_envs=n, vectorization_mode="vector_entry_point")
    native_obs, _ = native.reset(seed=7)
    np.testing.assert_array_equal(obs, native_obs)
    action = np.array([[1.0, -1.0, 1.0]] * n, dtype=np.float32)  # crashes quickly
    ended = 0
    for _ in range(600):
        obs, rewards, dones, infos = ours.step(action)
        native_obs, native_rewards, term, trunc, _ = native.step(action)
        np.testing.assert_allclose(rewards, native_rewards, rtol=1e-6)
        for i in np.flatnonzero(dones):
            assert "terminal_observation" in infos[i] and "is_success" in infos[i]
            np.testing.assert_array_equal(infos[i]["terminal_observation"], native_obs[i])
            native_obs, *_ = native.step(action)  # the native env resets on the next step
            np.testing.assert_array_equal(obs[i], native_obs[i])
            ended += 1
            break
        if ended:
            break
    assert ended, "no episode ended"
    assert isinstance(infos, list) and len(infos) == n


def test_residual_wrapper_is_lqr_at_zero_action():
    from agents.residual import ResidualActionWrapper, lqr_policy

    env = ResidualActionWrapper(gym.make("CableRendezvous-v0"), scale=0.2)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(env.action(np.zeros(3)), lqr_policy().predict(obs)[0], atol=1e-7)
    base = lqr_policy().predict(obs)[0].astype(np.float64)
    np.testing.assert_allclose(env.action(np.ones(3)), np.clip(base + 0.2, -1.0, 1.0), atol=1e-7)
    with pytest.raises(ValueError):
        ResidualActionWrapper(gym.make("CableRendezvous-v0"), scale=0.0)


def test_vec_monitor_reports_success_at_episode_end():
    env = make_sb3_vec_env(2, seed=0)
    env.reset()
    for _ in range(600):
        _, _, dones, infos = env.step(np.array([[1.0, -1.0, 1.0]] * 2, dtype=np.float32))
        if dones.any():
            info = infos[int(np.flatnonzero(dones)[0])]
            assert "episode" in info and info["is_success"] in (True, False)
            return
    pytest.fail("no episode ended")


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_train_from_yaml_saves_a_loadable_plain_model(algo, tmp_path):
    """The default YAML trains a plain policy; its final evaluation loads it (today: TypeError on float(None))."""
    assert load_hyperparams(f"agents/hyperparams/{algo}.yml")["policy"] == "MlpPolicy"
    record = train(algo, seed=1, n_timesteps=256, log_dir=tmp_path, progress_bar=False, eval_freq=128,
                   n_eval_episodes=2, final_eval_episodes=2, tensorboard=False, verbose=0, overrides=SMALL[algo],
                   project_overrides={"demonstrations": TINY_DEMONSTRATIONS, "actor_warmup_steps": 0})
    run = tmp_path / f"{algo}_seed1"
    for name in ("model.zip", "best_model.zip", "run.json", "evaluations.csv", "learning_curve.png"):
        assert (run / name).exists(), name
    assert [p.name for p in run.glob("*.json")] == ["run.json"] and not list(run.glob("*.npz.*"))  # no sidecars
    metadata = read_metadata(run / "model.zip")
    assert metadata["algo"] == algo and metadata["seed"] == 1 and metadata["residual"] is False
    normalized = load_hyperparams(f"agents/hyperparams/{algo}.yml").get("normalize") not in (False, None)
    assert "final_eval" in metadata and (metadata["observation_normalization"] is not None) == normalized
    assert record["timesteps_done"] >= 256 and "final_eval_model" in record
    policy = load_agent(run / "model.zip")
    assert policy.residual is False
    obs = gym.make("CableRendezvous-v0").reset(seed=0)[0]
    action, _ = policy.predict(obs)
    assert action.shape == (3,) and action.dtype == np.float32
    assert policy.predict(np.stack([obs, obs]))[0].shape == (2, 3)


def test_train_residual_yaml_saves_a_self_contained_residual(tmp_path):
    """The residual settings travel inside the .zip: the file copied alone still loads as that residual."""
    train("ppo", seed=2, n_timesteps=128, residual=True, log_dir=tmp_path, progress_bar=False, eval_freq=0,
          final_eval_episodes=0, tensorboard=False, verbose=0, overrides=SMALL["ppo"])
    run = tmp_path / "ppo_seed2"
    assert (run / "model.zip").exists() and not (run / "best_model.zip").exists()  # eval_freq 0: no evaluation
    (tmp_path / "copy").mkdir()
    policy = load_agent(shutil.copy(run / "model.zip", tmp_path / "copy" / "agent.zip"))
    assert policy.residual is True and policy.scale == 0.1
    assert (policy.safety_margin, policy.terminal_tip_weight) == (30.0, 1e6)
    obs = gym.make("CableRendezvous-v0").reset(seed=0)[0]
    assert policy.predict(obs)[0].shape == (3,)


def test_checkpoints_are_self_contained(tmp_path):
    import yaml

    data = yaml.safe_load((Path(__file__).resolve().parents[1] / "agents" / "hyperparams" / "ppo_residual.yml").read_text())
    data["towcable"] = {"eval_freq": 0, "checkpoint_freq": 128}
    (tmp_path / "h.yml").write_text(yaml.safe_dump(data))
    train("ppo", seed=3, n_timesteps=256, hyperparams_path=tmp_path / "h.yml", log_dir=tmp_path, progress_bar=False,
          final_eval_episodes=0, tensorboard=False, verbose=0, overrides=SMALL["ppo"])
    checkpoints = sorted((tmp_path / "ppo_seed3" / "checkpoints").glob("ppo_*_steps.zip"))
    assert [p.name for p in checkpoints] == ["ppo_128_steps.zip", "ppo_256_steps.zip"]
    metadata = read_metadata(checkpoints[0])
    assert metadata["residual"] is True and metadata["timesteps_at_save"] == 128


def test_vecnormalize_statistics_roundtrip(tmp_path):
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.loading import load_vecnormalize, obs_normalizer_from_file, save_vecnormalize

    env = VecNormalize(make_sb3_vec_env(2, seed=0))
    env.reset()
    for _ in range(20):
        env.step(np.zeros((2, 3), dtype=np.float32))
    save_vecnormalize(env, tmp_path / "n.npz")
    fresh = load_vecnormalize(tmp_path / "n.npz", make_sb3_vec_env(2, seed=0))
    assert not fresh.training
    np.testing.assert_allclose(fresh.obs_rms.mean, env.obs_rms.mean)
    raw = np.random.default_rng(0).normal(size=(4, *env.observation_space.shape)).astype(np.float32)
    np.testing.assert_allclose(obs_normalizer_from_file(tmp_path / "n.npz")(raw), env.normalize_obs(raw), rtol=1e-5)


@pytest.mark.parametrize("name", ["ppo.zip", "sac.zip"])
def test_shipped_agents_are_plain_and_fly_the_paper_gusts_to_the_target(name):
    """The shipped agents: plain SB3 models (observation in, action out), self-contained, under 5 MB,
    selected on the evaluation seeds; each flies the paper's two gusts to a rendezvous."""
    from agents.compare import TRAINED_DIR

    path = TRAINED_DIR / name
    assert path.stat().st_size < 5e6
    metadata = read_metadata(path)
    assert metadata["residual"] is False and metadata["algo"] == name[:3]
    assert {"seed", "timesteps_done", "wall_time_s", "final_eval", "best_mean_reward"} <= set(metadata)
    policy = load_agent(path)
    assert policy.residual is False
    env = gym.make("CableRendezvous-v0")
    observation, _ = env.reset(seed=0, options={"gusts": "paper"})
    while True:
        observation, _, terminated, truncated, info = env.step(policy.predict(observation)[0])
        if terminated or truncated:
            break
    assert info["termination_reason"] == "touchdown" and info["is_success"], info


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_demonstrations_pretrain_then_rl_with_the_actor_frozen(algo, tmp_path):
    """A tiny run: behaviour cloning and one DAgger round, the pretrained model saved and evaluated at step 0,
    and RL that leaves the policy untouched while ``actor_warmup_steps`` lasts."""
    import yaml

    from agents.demonstrations import policy_parameters

    block = {**load_hyperparams(f"agents/hyperparams/{algo}.yml"), **SMALL[algo], "normalize": False}
    demonstrations = {**TINY_DEMONSTRATIONS, "dagger_rounds": 1, "epochs": 2}
    path = tmp_path / "tiny.yml"
    path.write_text(yaml.safe_dump({"CableRendezvous-v0": block, "towcable": {
        "eval_freq": 10_000, "n_eval_episodes": 2, "checkpoint_freq": 0, "actor_warmup_steps": 10_000,
        "demonstrations": demonstrations}}))
    record = train(algo, seed=2, n_timesteps=256, hyperparams_path=path, log_dir=tmp_path, progress_bar=False,
                   final_eval_episodes=0, tensorboard=False, verbose=0)
    run = tmp_path / f"{algo}_seed2"
    rounds = record["demonstrations"]["rounds"]
    assert [r["round"] for r in rounds] == [0, 1] and rounds[1]["samples"] > rounds[0]["samples"] > 100
    assert record["demonstrations"]["first_seed"] == 300_000  # apart from the eval (5000..) and test (1000..) seeds
    with open(run / "evaluations.csv") as handle:
        lines = handle.read().splitlines()
    assert lines[0] == "timesteps,wall_time_s,success_rate,mean_reward" and lines[1].startswith("0,")
    pretrained = algorithm_class(algo).load(run / "pretrained_model.zip", device="cpu")
    final = algorithm_class(algo).load(run / "model.zip", device="cpu")
    for before, after in zip(policy_parameters(pretrained), policy_parameters(final)):
        np.testing.assert_array_equal(before.detach().numpy(), after.detach().numpy())
    assert read_metadata(run / "pretrained_model.zip")["residual"] is False


class _Counted:
    """An expert that counts the calls made to it."""

    def __init__(self, expert):
        self.expert, self.calls = expert, 0

    def predict(self, *args, **kwargs):
        self.calls += 1
        return self.expert.predict(*args, **kwargs)


class _Glider:
    """A learner that flies every step with zero accelerations (and zero reel)."""

    def predict(self, observations, deterministic=True):
        return np.zeros((len(observations), 3)), None


def test_an_unlabelled_flight_never_asks_the_expert_and_flies_the_same():
    """DAgger's last flight (label=False): no expert call, empty data, the same statistics and transitions."""
    from agents.demonstrations import DemonstrationConfig, collect

    expert = _Counted(DemonstrationConfig(expert="lqr").make_expert())

    def fly(label):
        transitions, expert.calls = [], 0
        observations, labels, stats = collect(expert, 2, 300_000, learner=_Glider(), history_length=2,
                                              transitions=transitions, label=label)
        return observations, labels, stats, transitions[0], expert.calls

    labelled_observations, _, labelled_stats, labelled_transitions, labelled_calls = fly(True)
    observations, labels, stats, transitions, calls = fly(False)
    assert calls == 0 < labelled_calls
    assert observations.shape == (0, labelled_observations.shape[1]) and labels.shape == (0, 3)
    assert {**stats, "samples": None} == {**labelled_stats, "samples": None} and stats["samples"] == 0
    for unlabelled, labelled in zip(transitions, labelled_transitions):
        np.testing.assert_array_equal(unlabelled, labelled)
    with pytest.raises(ValueError, match="label=False needs a learner"):
        collect(expert, 1, 300_000, label=False)


def test_demonstrations_are_validated_with_the_file(tmp_path):
    import yaml

    from agents.zoo_config import load_config

    block = load_hyperparams("agents/hyperparams/sac.yml")
    for section, match in (({"demonstrations": {"episodes": 0}}, "episodes"),
                           ({"demonstrations": {"epoch": 3}}, r"unknown key\(s\) \['epoch'\]"),
                           ({"actor_warmup_steps": -1}, "actor_warmup_steps")):
        path = tmp_path / "bad.yml"
        path.write_text(yaml.safe_dump({"CableRendezvous-v0": {**block, "normalize": False}, "towcable": section}))
        with pytest.raises(ValueError, match=match):
            load_config(path, "sac")
    path.write_text(yaml.safe_dump({"CableRendezvous-v0": {**block, "normalize": True},
                                    "towcable": {"demonstrations": {}}}))
    with pytest.raises(ValueError, match="normalize: false"):
        load_config(path, "sac")


def test_ship_records_runs_and_tabulates_pretrained_against_selected(tmp_path, monkeypatch):
    import json

    import agents.ship as ship

    figures = {"success_rate": 0.9, "success_ci_low": 0.85, "success_ci_high": 0.94, "miss_median_m": 1.5,
               "miss_p95_m": 4.0, "rendezvous_time_mean_s": 41.8, "cost_J_mean": 3.05}
    for seed, pretrained in ((0, 0.8), (1, 0.7)):
        run = tmp_path / "runs" / f"ppo_seed{seed}"
        run.mkdir(parents=True)
        (run / "run.json").write_text(json.dumps({
            "algo": "ppo", "timesteps_done": 1000, "wall_time_s": 120.0, "final_eval_best_model": figures,
            "final_eval_pretrained_model": {**figures, "success_rate": pretrained}}))
        (run / "evaluations.csv").write_text("timesteps,wall_time_s,success_rate,mean_reward\n0,1,0.5,10\n500,2,0.9,12\n")
    monkeypatch.setattr(ship, "RUNS_DIR", tmp_path / "kept")
    for seed in (0, 1):
        assert (ship.record_run(tmp_path / "runs" / f"ppo_seed{seed}") / "run.json").exists()
    table = ship.summary_table(tmp_path / "kept").splitlines()
    assert table[2].startswith("| ppo_seed0 | 1,000 | 2.0 | 80.0 % | 90.0 % [85, 94] | - | 500 |")  # no models: no pairs
    assert "**75.0 ± 7.1 %**" in table[-1] and "**90.0 ± 0.0 %**" in table[-1]
    with pytest.raises(FileNotFoundError, match="evaluations.csv"):
        (tmp_path / "runs" / "ppo_seed0" / "evaluations.csv").unlink()
        ship.record_run(tmp_path / "runs" / "ppo_seed0")


def test_a_pretrained_run_pairs_its_rl_models_against_their_start(tmp_path, monkeypatch):
    """The final evaluation pairs model and best_model with the pretrained model on the same test seeds; a record
    from before that gets the pairs when recorded, and a record its models no longer match is refused."""
    import json

    import agents.ship as ship

    record = train("ppo", seed=3, n_timesteps=128, log_dir=tmp_path, progress_bar=False, eval_freq=64,
                   n_eval_episodes=1, final_eval_episodes=3, tensorboard=False, verbose=0,
                   overrides={**SMALL["ppo"], "env_kwargs": {"time_limit": 10.0}},
                   project_overrides={"demonstrations": TINY_DEMONSTRATIONS, "actor_warmup_steps": 0})
    paired = record["final_eval_paired"]
    assert sorted(paired) == ["best_model", "model"]
    for name, row in paired.items():
        assert (row["policy"], row["reference"], row["pairs"]) == (name, "pretrained_model", 3)
        assert row["success_rate"] == record[f"final_eval_{name}"]["success_rate"]
        assert row["reference_success_rate"] == record["final_eval_pretrained_model"]["success_rate"]
        assert 0.0 <= row["mcnemar_p"] <= 1.0
    run = tmp_path / "ppo_seed3"
    older = {key: value for key, value in record.items() if key != "final_eval_paired"}
    (run / "run.json").write_text(json.dumps(older, default=str))
    monkeypatch.setattr(ship, "RUNS_DIR", tmp_path / "kept")
    kept = json.loads((ship.record_run(run) / "run.json").read_text())
    assert kept["final_eval_paired"] == json.loads(json.dumps(paired, default=str))
    table = ship.summary_table(tmp_path / "kept").splitlines()
    best = paired["best_model"]
    assert f"| +{best['policy_only']} / -{best['reference_only']} ({best['mcnemar_p']:.2g}) |" in table[2]
    older["final_eval_model"] = {**older["final_eval_model"], "successes": older["final_eval_model"]["successes"] + 1}
    (run / "run.json").write_text(json.dumps(older, default=str))
    with pytest.raises(ValueError, match="no longer land as its run.json records"):
        ship.record_run(run)


def test_ship_never_overwrites_another_configuration(tmp_path, monkeypatch):
    """towcable train names every run <algo>_seed<S>: an any-start run recorded under a rendezvous run's name is
    refused, and an any-start agent is shipped as <algo>_anystart.zip, never over the rendezvous <algo>.zip."""
    import io
    import json
    import zipfile

    import torch
    from stable_baselines3 import PPO

    import agents.ship as ship
    from agents.loading import read_metadata
    from towcable_env import ANY_START_ENV_ID

    monkeypatch.setattr(ship, "RUNS_DIR", tmp_path / "kept")
    monkeypatch.setattr(ship, "TRAINED_DIR", tmp_path / "trained")
    (tmp_path / "trained").mkdir()
    runs = {}
    for name, env_id, hyperparams in (("rendezvous", "CableRendezvous-v0", "agents/hyperparams/ppo.yml"),
                                      ("anystart", ANY_START_ENV_ID, "agents/hyperparams/ppo_anystart.yml")):
        run = tmp_path / name / "ppo_seed0"
        train("ppo", seed=0, n_timesteps=64, log_dir=tmp_path / name, progress_bar=False, eval_freq=64,
              n_eval_episodes=1, final_eval_episodes=0, tensorboard=False, verbose=0, overrides=SMALL["ppo"],
              hyperparams_path=hyperparams, project_overrides={"demonstrations": None, "actor_warmup_steps": 0})
        assert json.loads((run / "run.json").read_text())["env_id"] == env_id
        runs[name] = run
    ship.record_run(runs["rendezvous"])
    ship.record_run(runs["rendezvous"])  # the same run again: its record is refreshed
    with pytest.raises(FileExistsError, match=r"env_id: kept 'CableRendezvous-v0', new 'CableRendezvousAnyStart-v0'"):
        ship.record_run(runs["anystart"])
    assert ship.ship([runs["anystart"]], "ppo") == tmp_path / "trained" / "ppo_anystart.zip"
    shipped = tmp_path / "trained" / "ppo_anystart.zip"
    assert read_metadata(shipped)["env_id"] == ANY_START_ENV_ID
    assert read_metadata(shipped)["optimizer_moments_dropped"] == ["policy.optimizer.pth"]
    # Shipped copies drop Adam's moments (the run keeps them) and act exactly as the run's model.
    moments = lambda path: torch.load(io.BytesIO(zipfile.ZipFile(path).read("policy.optimizer.pth")),  # noqa: E731
                                      weights_only=True)
    final, copy = runs["anystart"] / "model.zip", tmp_path / "copy.zip"
    assert ship.drop_optimizer_moments(final, copy) == ["policy.optimizer.pth"]
    assert moments(final)["state"] and moments(copy)["state"] == {} == moments(shipped)["state"]
    assert moments(copy)["param_groups"] == moments(final)["param_groups"]
    copied, trained = PPO.load(copy), PPO.load(final)  # the emptied optimizer loads: resumable
    observations = np.random.default_rng(0).normal(size=(8, *trained.observation_space.shape)).astype(np.float32)
    np.testing.assert_array_equal(copied.predict(observations, deterministic=True)[0],
                                  trained.predict(observations, deterministic=True)[0])
    assert not (tmp_path / "trained" / "ppo.zip").exists()
    with pytest.raises(ValueError, match="different env ids"):
        ship.ship([runs["rendezvous"], runs["anystart"]], "ppo")
