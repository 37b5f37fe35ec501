"""agents.loading: self-contained model files (towcable.json and the statistics inside the SB3 archive)."""
import json
import shutil
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

import towcable_env  # noqa: F401
from agents import load_agent
from agents.loading import (METADATA_MEMBER, NORMALIZATION_MEMBER, embed_sidecars, read_metadata, save_agent,
                            save_vecnormalize, sidecar_paths, update_metadata)
from agents.vec_env import SB3CableVecEnv

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")

RESIDUAL = {"algo": "ppo", "residual": True, "residual_scale": 0.1, "lqr_safety_margin": 30.0,
            "lqr_terminal_tip_weight": 1e6}


@pytest.fixture(scope="module")
def env():
    venv = SB3CableVecEnv(2)
    yield venv
    venv.close()


@pytest.fixture(scope="module")
def model(env):
    from stable_baselines3 import PPO

    return PPO("MlpPolicy", env, n_steps=8, batch_size=8, device="cpu", seed=0)


@pytest.fixture
def fake_lqr(monkeypatch):
    """``agents.residual.lqr_policy`` recorded and replaced by a zero-action base (no optimum solved)."""
    from agents import residual

    calls = []

    class Zero:
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.zeros((np.atleast_2d(observation).shape[0], 3), dtype=np.float32), state

    def fake(safety_margin=1.0, terminal_tip_weight=0.0):
        calls.append((safety_margin, terminal_tip_weight))
        return Zero()

    monkeypatch.setattr(residual, "lqr_policy", fake)
    return calls


def observations(env, n=3):
    return np.random.default_rng(0).uniform(-1, 1, size=(n, *env.observation_space.shape)).astype(np.float32)


def test_plain_model_loads_as_plain_policy(model, env, tmp_path):
    """A plain model's metadata (residual_scale null) loads: today's float(None) TypeError is gone."""
    path = save_agent(model, tmp_path / "plain.zip", {"algo": "ppo", "residual": False, "residual_scale": None})
    policy = load_agent(path)
    assert policy.residual is False and policy.base_policy is None and policy.safety_margin is None
    obs = observations(env)
    action, state = policy.predict(obs[0])
    assert action.shape == (3,) and state is None
    batch, _ = policy.predict(obs, state=None, episode_start=np.ones(3, dtype=bool), deterministic=True)
    assert batch.shape == (3, 3)
    np.testing.assert_allclose(batch[0], action, rtol=1e-5, atol=1e-7)


def test_residual_model_is_self_contained(model, env, tmp_path, fake_lqr):
    """Settings and statistics travel inside the .zip: a copy of the file alone loads as the residual it is."""
    from stable_baselines3.common.vec_env import VecNormalize

    normalize = VecNormalize(SB3CableVecEnv(2))
    normalize.reset()
    for _ in range(5):
        normalize.step(np.zeros((2, 3), dtype=np.float32))
    save_agent(model, tmp_path / "run" / "model.zip", {**RESIDUAL, "seed": 3}, vec_normalize=normalize)
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["model.zip"]  # no sidecar, no temp file
    (tmp_path / "elsewhere").mkdir()
    copy = shutil.copy(tmp_path / "run" / "model.zip", tmp_path / "elsewhere" / "agent.zip")
    policy = load_agent(copy)
    assert policy.residual is True and policy.scale == 0.1
    assert (policy.safety_margin, policy.terminal_tip_weight) == (30.0, 1e6) and fake_lqr == [(30.0, 1e6)]
    obs = observations(env)
    np.testing.assert_allclose(policy.obs_normalizer(obs), normalize.normalize_obs(obs), rtol=1e-5)
    assert policy.metadata["seed"] == 3 and policy.metadata["observation_normalization"] == NORMALIZATION_MEMBER
    assert policy.predict(obs)[0].shape == (3, 3)
    normalize.close()


def test_zero_safety_margin_stays_zero(model, tmp_path, fake_lqr):
    path = save_agent(model, tmp_path / "m.zip", {**RESIDUAL, "lqr_safety_margin": 0.0,
                                                  "lqr_terminal_tip_weight": 0.0})
    policy = load_agent(path)
    assert fake_lqr == [(0.0, 0.0)] and policy.safety_margin == 0.0


def test_plain_sb3_file_without_metadata_is_plain(model, tmp_path):
    model.save(tmp_path / "bare.zip")
    assert read_metadata(tmp_path / "bare.zip") is None
    assert load_agent(tmp_path / "bare.zip").residual is False


def test_metadata_missing_but_legacy_sidecar_is_an_error(model, tmp_path, fake_lqr):
    """Without towcable.json a sidecar beside the file may mark it residual: refuse, then convert once."""
    model.save(tmp_path / "old.zip")
    config, _ = sidecar_paths(tmp_path / "old.zip")
    config.write_text(json.dumps({**RESIDUAL, "lqr_safety_margin": 15.0}))
    with pytest.raises(ValueError, match=r"old\.zip.*old\.json.*embed-sidecars"):
        load_agent(tmp_path / "old.zip")
    embed_sidecars(tmp_path / "old.zip", remove=True)
    assert not config.exists()
    policy = load_agent(tmp_path / "old.zip")
    assert policy.residual and policy.safety_margin == 15.0 and fake_lqr == [(15.0, 1e6)]


def test_embed_sidecars_keeps_the_normalization(model, tmp_path):
    from stable_baselines3.common.vec_env import VecNormalize

    normalize = VecNormalize(SB3CableVecEnv(1))
    normalize.obs_rms.mean[:] = 0.5
    model.save(tmp_path / "old.zip")
    config, norm = sidecar_paths(tmp_path / "old.zip")
    config.write_text(json.dumps({"algo": "ppo", "residual": False, "residual_scale": None}))
    save_vecnormalize(normalize, norm)
    embed_sidecars(tmp_path / "old.zip")
    assert config.exists() and norm.exists()  # kept without remove
    policy = load_agent(tmp_path / "old.zip")
    obs = np.full((1, *normalize.observation_space.shape), 0.5, dtype=np.float32)
    np.testing.assert_allclose(policy.obs_normalizer(obs), 0.0, atol=1e-3)
    normalize.close()


def rewrite_member(path, name, data):
    with zipfile.ZipFile(path) as source:
        members = {info.filename: source.read(info.filename) for info in source.infolist() if info.filename != name}
    with zipfile.ZipFile(path, "w") as target:
        for member, content in members.items():
            target.writestr(member, content)
        target.writestr(name, data)


@pytest.mark.parametrize("content, message", [
    (b"{not json", "unreadable"),
    (b"[1, 2]", "JSON object"),
    (json.dumps({"algo": "ppo", "residual": True, "residual_scale": 0.1}).encode(), "lqr_safety_margin"),
    (json.dumps({"algo": "ppo", "residual": "yes"}).encode(), "residual"),
    (json.dumps({"algo": "dqn", "residual": False}).encode(), "algo"),
])
def test_corrupt_or_incomplete_metadata_is_a_value_error_naming_the_file(model, tmp_path, content, message):
    path = save_agent(model, tmp_path / "bad.zip", {"algo": "ppo", "residual": False})
    rewrite_member(path, METADATA_MEMBER, content)
    with pytest.raises(ValueError, match=rf"bad\.zip.*{message}"):
        load_agent(path)


def test_metadata_naming_a_missing_statistics_member_is_an_error(model, tmp_path):
    path = save_agent(model, tmp_path / "m.zip", {"algo": "ppo", "residual": False})
    rewrite_member(path, METADATA_MEMBER, json.dumps({"algo": "ppo", "residual": False,
                                                      "observation_normalization": NORMALIZATION_MEMBER}))
    with pytest.raises(ValueError, match=NORMALIZATION_MEMBER):
        load_agent(path)


def test_update_metadata_rewrites_the_archive(model, tmp_path):
    path = save_agent(model, tmp_path / "m.zip", {"algo": "ppo", "residual": False})
    update_metadata(path, {"final_eval": {"success_rate": 0.5}})
    assert read_metadata(path)["final_eval"] == {"success_rate": 0.5}
    with zipfile.ZipFile(path) as archive:
        assert archive.namelist().count(METADATA_MEMBER) == 1 and "policy.pth" in archive.namelist()
    assert [p.name for p in tmp_path.iterdir()] == ["m.zip"]
    with pytest.raises(ValueError, match="lqr_safety_margin"):
        update_metadata(path, {"residual": True, "residual_scale": 0.1})  # incomplete: nothing written
    assert read_metadata(path)["residual"] is False


def test_save_agent_refuses_incomplete_residual_settings(model, tmp_path):
    with pytest.raises(ValueError, match="residual_scale"):
        save_agent(model, tmp_path / "m.zip", {"algo": "ppo", "residual": True})
    assert not any(tmp_path.iterdir())


def test_load_missing_or_non_model_file_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere.zip"):
        load_agent(tmp_path / "nowhere.zip")
    bogus = tmp_path / "bogus.zip"
    bogus.write_text("not a model")
    with pytest.raises(ValueError, match="bogus.zip"):
        load_agent(bogus)
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as archive:
        archive.writestr("hello.txt", "hi")
    with pytest.raises(ValueError, match="other.zip"):
        load_agent(other)
    foreign = tmp_path / "foreign.zip"
    with zipfile.ZipFile(foreign, "w") as archive:
        archive.writestr("data", "{}")
    with pytest.raises(ValueError, match="foreign.zip"):
        load_agent(foreign)


def test_observation_of_another_shape_is_a_clear_error(model, tmp_path):
    policy = load_agent(save_agent(model, tmp_path / "m.zip", {"algo": "ppo", "residual": False}))
    size = model.observation_space.shape[0]
    with pytest.raises(ValueError, match=rf"\({size},\).*\({size + 1},\)"):
        policy.predict(np.zeros(size + 1, dtype=np.float32))


def test_zoo_run_with_normalization_is_not_loaded_as_plain(model, tmp_path):
    """An rl-baselines3-zoo run's config.yml that names normalize marks the model (its statistics are a pickle)."""
    run = tmp_path / "CableRendezvous-v0_1"
    (run / "CableRendezvous-v0").mkdir(parents=True)
    model.save(run / "CableRendezvous-v0.zip")
    (run / "CableRendezvous-v0" / "config.yml").write_text(
        "!!python/object/apply:collections.OrderedDict\n- - - n_envs\n    - 2\n  - - normalize\n"
        "    - dict(norm_obs=True, norm_reward=False)\n")
    with pytest.raises(ValueError, match="normalize in .*config.yml"):
        load_agent(run / "CableRendezvous-v0.zip")
    (run / "CableRendezvous-v0" / "config.yml").write_text(
        "!!python/object/apply:collections.OrderedDict\n- - - n_envs\n    - 2\n")
    assert load_agent(run / "CableRendezvous-v0.zip").residual is False


def test_atomic_writes_leave_the_old_file_and_no_temporary_when_writing_fails(tmp_path):
    from towcable_env.files import write_atomically, write_text_atomically

    target = tmp_path / "evaluations.csv"
    write_text_atomically(target, "old\n")

    def broken(temporary):
        temporary.write_text("half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_atomically(target, broken)
    assert target.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["evaluations.csv"]


def test_a_figure_is_saved_whole_or_not_at_all(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from towcable_env.files import save_figure_atomically

    figure = plt.figure()
    path = save_figure_atomically(figure, tmp_path / "figure.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and not plt.fignum_exists(figure.number)
    with pytest.raises(ValueError, match="not supported"):  # Matplotlib's error for an unknown format
        save_figure_atomically(plt.figure(), tmp_path / "figure.unknown")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figure.png"]


SHIPPED_MODELS = sorted((Path(__file__).resolve().parents[1] / "agents" / "trained").glob("*.zip"))


def test_the_shipped_models_are_the_ones_we_test():
    assert {path.name for path in SHIPPED_MODELS} >= {"ppo.zip", "sac.zip", "sac_delivery.zip"}


@pytest.mark.parametrize("path", SHIPPED_MODELS, ids=lambda path: path.name)
def test_every_shipped_model_loads_without_a_warning(path):
    """SB3 saves the n-step replay buffer class it chose itself; loading must not take it for the user's (and
    warn that n_steps is ignored): the model comes back with the same n-step buffer, silently. A buffer of
    this project's (RLPD's demonstration buffer) comes back as saved."""
    import json
    import zipfile

    from stable_baselines3.common.save_util import json_to_data

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        policy = load_agent(path)
    model = policy.model
    if hasattr(model, "replay_buffer"):  # SAC: the buffer it trained with
        from stable_baselines3.common.buffers import NStepReplayBuffer, ReplayBuffer

        saved = json.loads(zipfile.ZipFile(path).read("data"))["replay_buffer_class"]
        saved = json_to_data(json.dumps({"replay_buffer_class": saved}))["replay_buffer_class"]
        sb3_buffer = saved.__module__.startswith("stable_baselines3")
        expected = (NStepReplayBuffer if model.n_steps > 1 else ReplayBuffer) if sb3_buffer else saved
        assert type(model.replay_buffer) is expected and model.replay_buffer_class is expected
        if model.n_steps > 1:
            assert (model.replay_buffer.n_steps, model.replay_buffer.gamma) == (model.n_steps, model.gamma)


@pytest.mark.parametrize("n_steps", [1, 3])
def test_a_saved_sac_loads_with_its_buffer_and_without_a_warning(env, tmp_path, n_steps):
    from stable_baselines3 import SAC
    from stable_baselines3.common.buffers import NStepReplayBuffer, ReplayBuffer

    model = SAC("MlpPolicy", env, n_steps=n_steps, gamma=0.97, buffer_size=64, device="cpu", seed=0)
    path = save_agent(model, tmp_path / "sac.zip", {"algo": "sac", "residual": False, "residual_scale": None})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loaded = load_agent(path).model
    expected = NStepReplayBuffer if n_steps > 1 else ReplayBuffer
    assert type(loaded.replay_buffer) is expected and loaded.n_steps == n_steps
    if n_steps > 1:
        assert (loaded.replay_buffer.n_steps, loaded.replay_buffer.gamma) == (n_steps, 0.97)
