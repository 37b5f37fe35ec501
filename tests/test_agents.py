"""agents: the SB3 VecEnv adapter, residual wrapper, training from the YAML files, loading models."""
import json

import gymnasium as gym
import numpy as np
import pytest

import towcable_env  # noqa: F401
from agents.train import load_agent, load_hyperparams, sidecar_paths, train
from agents.vec_env import SB3CableVecEnv, make_sb3_vec_env

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")

SMALL = {
    "ppo": {"n_envs": 4, "n_steps": 64, "batch_size": 64, "n_epochs": 1},
    "sac": {"n_envs": 4, "learning_starts": 64, "batch_size": 32, "buffer_size": 1000, "train_freq": 4,
            "gradient_steps": 1},
}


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
    assert np.all(np.abs(env.action(np.ones(3))) <= 1.0)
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
def test_train_from_yaml_saves_a_loadable_model(algo, tmp_path):
    assert load_hyperparams(f"agents/hyperparams/{algo}.yml")["policy"] == "MlpPolicy"
    record = train(algo, seed=1, n_timesteps=256, log_dir=tmp_path, progress_bar=False, eval_freq=128,
                   n_eval_episodes=2, final_eval_episodes=2, tensorboard=False, verbose=0, overrides=SMALL[algo])
    run = tmp_path / f"{algo}_seed1"
    for name in ("model.zip", "model.json", "model.vecnormalize.npz", "evaluations.npz", "learning_curve.png"):
        assert (run / name).exists(), name
    config = json.loads((run / "model.json").read_text())
    assert config["algo"] == algo and config["seed"] == 1 and config["residual"] and "final_eval" in config
    assert record["timesteps_done"] >= 256
    policy = load_agent(run / "model.zip")
    obs = gym.make("CableRendezvous-v0").reset(seed=0)[0]
    action, _ = policy.predict(obs)
    assert action.shape == (3,) and np.all(np.abs(action) <= 1)
    assert policy.predict(np.stack([obs, obs]))[0].shape == (2, 3)


def test_vecnormalize_statistics_roundtrip(tmp_path):
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.train import load_vecnormalize, obs_normalizer_from_file, save_vecnormalize

    env = VecNormalize(make_sb3_vec_env(2, seed=0))
    env.reset()
    for _ in range(20):
        env.step(np.zeros((2, 3), dtype=np.float32))
    save_vecnormalize(env, tmp_path / "n.npz")
    fresh = load_vecnormalize(tmp_path / "n.npz", make_sb3_vec_env(2, seed=0))
    assert not fresh.training
    np.testing.assert_allclose(fresh.obs_rms.mean, env.obs_rms.mean)
    raw = np.random.default_rng(0).normal(size=(4, 13)).astype(np.float32)
    np.testing.assert_allclose(obs_normalizer_from_file(tmp_path / "n.npz")(raw), env.normalize_obs(raw), rtol=1e-5)


def test_load_missing_or_non_model_file_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere.zip"):
        load_agent(tmp_path / "nowhere.zip")
    bogus = tmp_path / "bogus.zip"
    bogus.write_text("not a model")
    with pytest.raises(ValueError, match="bogus.zip"):
        load_agent(bogus)
    import zipfile

    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as archive:
        archive.writestr("hello.txt", "hi")
    with pytest.raises(ValueError, match="other.zip"):
        load_agent(other)


@pytest.mark.parametrize("name", ["ppo.zip", "sac.zip"])
def test_shipped_agents_load_and_act(name):
    from agents.compare import TRAINED_DIR

    path = TRAINED_DIR / name
    if not path.exists():
        pytest.skip(f"{path} not shipped")
    assert path.stat().st_size < 5e6
    config_path, _ = sidecar_paths(path)
    config = json.loads(config_path.read_text())
    assert {"algo", "seed", "n_timesteps", "hyperparams"} <= set(config)
    policy = load_agent(path)
    obs = gym.make("CableRendezvous-v0").reset(seed=0)[0]
    action, _ = policy.predict(obs)
    assert action.shape == (3,) and np.all(np.isfinite(action))
