"""towcable train on CableDelivery-v0: the env id from the YAML's top-level key, the soft expert's demonstrations."""
import json

import numpy as np
import pytest
import yaml

import agents.env_ids as env_ids
from agents import load_agent
from agents import train as train_module
from agents.demonstrations import DemonstrationConfig, collect
from agents.loading import read_metadata, update_metadata
from agents.zoo_config import HYPERPARAMS_DIR, PROJECT_SECTION, ConfigError, load_config
from towcable_env.delivery_env import CableDeliveryVectorEnv

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")

DELIVERY = "CableDelivery-v0"
SMALL = {
    "ppo": {"n_envs": 4, "n_steps": 64, "batch_size": 64, "n_epochs": 1},
    "sac": {"n_envs": 4, "learning_starts": 64, "batch_size": 32, "buffer_size": 1000, "train_freq": 4,
            "gradient_steps": 1},
}
#: The soft expert of the delivery files, with demonstrations of a few seconds.
SOFT = {"expert": "lqr", "touchdown": "soft", "safety_margin": 1.0, "terminal_tip_weight": 1e6,
        "terminal_tip_velocity_weight": 1e4}
TINY_SOFT_DEMONSTRATIONS = {**SOFT, "episodes": 2, "dagger_rounds": 0, "epochs": 1, "batch_size": 256}
@pytest.fixture(autouse=True)
def trackers_built(monkeypatch):
    """``agents.residual.lqr_policy`` builds its trackers into a fresh cache (each test sees its own builds),
    and every build's solution and weights are recorded."""
    import baselines.lqr
    from agents import residual

    builds = []
    real = baselines.lqr.LQRPolicy

    def build(solution, **options):
        builds.append({"final_time": solution.final_time, **options})
        return real(solution, **options)

    monkeypatch.setattr(baselines.lqr, "LQRPolicy", build)
    monkeypatch.setattr(residual, "_LQR_CACHE", {})
    return builds


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_delivery_yaml_trains_and_records_the_delivery_env(algo, tmp_path, monkeypatch, trackers_built):
    """Every env of the run (training, evaluation, demonstrations, final figures) is CableDelivery-v0's, and
    the run record and every saved model say so."""
    requested = []
    real = env_ids.vector_env_class

    def spy(env_id="CableRendezvous-v0"):
        requested.append(env_id)
        return real(env_id)

    monkeypatch.setattr(env_ids, "vector_env_class", spy)
    path = HYPERPARAMS_DIR / f"{algo}_delivery.yml"
    assert train_module.load_hyperparams(path)["policy"] == "MlpPolicy"  # the file's own block, by its key
    record = train_module.train(algo, seed=2, n_timesteps=128, hyperparams_path=path, log_dir=tmp_path,
                                progress_bar=False, eval_freq=128, n_eval_episodes=1, final_eval_episodes=2,
                                tensorboard=False, verbose=0, overrides=SMALL[algo],
                                project_overrides={"demonstrations": TINY_SOFT_DEMONSTRATIONS,
                                                   "actor_warmup_steps": 0, "checkpoint_freq": 64})
    run = tmp_path / f"{algo}_seed2"
    # training env, evaluation env, the demonstrations (collect) and the final evaluations (run_episodes)
    assert len(requested) >= 4 and set(requested) == {DELIVERY}, requested
    assert record["env_id"] == DELIVERY and json.loads((run / "run.json").read_text())["env_id"] == DELIVERY
    assert record["demonstrations"]["touchdown"] == "soft"
    assert trackers_built == [{"final_time": pytest.approx(53.43, abs=0.01), "terminal_tip_weight": 1e6,
                              "terminal_tip_velocity_weight": 1e4}]  # the soft expert, built once
    models = ["pretrained_model.zip", "model.zip", "best_model.zip",
              *(f"checkpoints/{p.name}" for p in (run / "checkpoints").glob("*.zip"))]
    assert len(models) >= 4
    for name in models:
        assert read_metadata(run / name)["env_id"] == DELIVERY, name
    for name in ("pretrained_model", "model", "best_model"):
        assert record[f"final_eval_{name}"]["env_id"] == DELIVERY
        assert read_metadata(run / f"{name}.zip")["final_eval"]["env_id"] == DELIVERY
    # A loaded delivery agent is evaluated in CableDelivery-v0 by default, the run's figures again.
    requested.clear()
    figures = train_module.evaluate_agent(load_agent(run / "model.zip"), episodes=2, env_kwargs=record["env_kwargs"])
    assert requested == [DELIVERY]
    final = record["final_eval_model"]
    for key in ("success_rate", "miss_mean_m", "cost_J_mean", "touchdowns", "effort_mean_s"):
        assert figures[key] == pytest.approx(final[key], rel=1e-9, nan_ok=True), key


def test_the_delivery_envs_are_the_delivery_vector_env():
    config = load_config(HYPERPARAMS_DIR / "sac_delivery.yml", "sac")
    env = train_module.build_env(config, 2, seed=0)
    try:
        native = env.venv.venv  # VecMonitor -> SB3CableVecEnv -> the native vector env
        assert isinstance(native, CableDeliveryVectorEnv)
        assert native.config.max_touchdown_speed == 5.0 and native.config.time_limit == 90.0
    finally:
        env.close()
    rendezvous = train_module.build_env(load_config(HYPERPARAMS_DIR / "sac.yml", "sac"), 2, seed=0)
    try:
        assert type(rendezvous.venv.venv) is env_ids.vector_env_class("CableRendezvous-v0")
        assert rendezvous.venv.venv.config.max_touchdown_speed is None
    finally:
        rendezvous.close()


def _write(tmp_path, data):
    path = tmp_path / "hyperparams.yml"
    path.write_text(yaml.safe_dump(data))
    return path


def _delivery_data():
    return yaml.safe_load((HYPERPARAMS_DIR / "sac_delivery.yml").read_text())


@pytest.mark.parametrize("key", ["CableDeliverry-v0", "Pendulum-v1"])
def test_an_unknown_env_key_is_rejected_naming_it_and_the_allowed_ids(key, tmp_path, monkeypatch):
    monkeypatch.setattr(train_module, "build_env", lambda *a, **k: pytest.fail("an env was built"))
    data = _delivery_data()
    data = {key: data[DELIVERY], PROJECT_SECTION: data[PROJECT_SECTION]}
    path = _write(tmp_path, data)
    with pytest.raises(ConfigError) as error:
        train_module.train("sac", hyperparams_path=path, log_dir=tmp_path / "runs", progress_bar=False, verbose=0)
    message = str(error.value)
    assert key in message and str(path) in message
    assert {"CableRendezvous-v0", DELIVERY} <= set(env_ids.ENV_IDS)
    assert all(env_id in message for env_id in env_ids.ENV_IDS)
    assert not (tmp_path / "runs").exists()


def test_two_env_blocks_or_a_stray_key_beside_one_are_rejected(tmp_path):
    data = _delivery_data()
    both = {**data, "CableRendezvous-v0": data[DELIVERY]}
    with pytest.raises(ConfigError, match=r"exactly one env block, found 2 \(CableDelivery-v0, CableRendezvous-v0\)"):
        load_config(_write(tmp_path, both), "sac")
    with pytest.raises(ConfigError, match=r"Pendulum-v1: unknown top-level key.*CableDelivery-v0"):
        load_config(_write(tmp_path, {**data, "Pendulum-v1": {}}), "sac")


def test_delivery_env_kwargs_are_checked_as_the_delivery_env_takes_them(tmp_path):
    data = _delivery_data()
    data[DELIVERY]["env_kwargs"] = {"max_touchdown_speed": None}
    with pytest.raises(ConfigError, match="max_touchdown_speed: CableDelivery-v0 needs a limit"):
        load_config(_write(tmp_path, data), "sac")
    data[DELIVERY]["env_kwargs"] = {"max_touchdown_speed": -1.0}
    with pytest.raises(ConfigError, match="env_kwargs: .*max_touchdown_speed"):
        load_config(_write(tmp_path, data), "sac")
    data[DELIVERY]["env_kwargs"] = {"max_touchdown_speed": 8.0, "time_limit": 70.0}
    assert load_config(_write(tmp_path, data), "sac").env_kwargs == {"max_touchdown_speed": 8.0, "time_limit": 70.0}


def test_a_model_naming_an_unknown_env_is_rejected(tmp_path):
    record = train_module.train("sac", seed=0, n_timesteps=16, hyperparams_path=HYPERPARAMS_DIR / "sac_delivery.yml",
                                log_dir=tmp_path, progress_bar=False, eval_freq=0, final_eval_episodes=0,
                                tensorboard=False, verbose=0, overrides={**SMALL["sac"], "learning_starts": 8},
                                project_overrides={"demonstrations": None, "checkpoint_freq": 0})
    path = tmp_path / "sac_seed0" / "model.zip"
    assert record["env_id"] == DELIVERY and train_module.agent_env_id(load_agent(path)) == DELIVERY
    with pytest.raises(ValueError, match=r"'env_id' must be one of \['CableRendezvous-v0', .*'CableDelivery-v0'"):
        update_metadata(path, {"env_id": "CableDeliverry-v0"})


# -- the soft expert ---------------------------------------------------------------------------------------------
def test_the_soft_expert_is_the_lqr_tracker_about_the_soft_optimum(trackers_built):
    expert = DemonstrationConfig(**SOFT).make_expert()
    assert expert.solution.final_time == pytest.approx(53.43, abs=0.01)  # the soft optimum's, not 41.4 s
    assert expert.tracker.terminal_tip_weight == 1e6 and expert.tracker.terminal_tip_velocity_weight == 1e4
    assert DemonstrationConfig(**SOFT).make_expert() is expert and len(trackers_built) == 1  # built once
    fly_through = DemonstrationConfig(**{**SOFT, "touchdown": "fly-through", "terminal_tip_velocity_weight": 0.0})
    assert fly_through.make_expert().solution.final_time == pytest.approx(41.4, abs=0.1)
    # The fly-through files' expert is built as before the delivery (no velocity weight passed).
    assert trackers_built[-1] == {"final_time": pytest.approx(41.4, abs=0.1), "terminal_tip_weight": 1e6}


def test_the_soft_experts_demonstrations_load_and_deliver():
    """Its demonstrations are labelled episodes of CableDelivery-v0 that it delivers (the tip at most 5 m/s)."""
    expert = DemonstrationConfig(**SOFT).make_expert()
    observations, labels, stats = collect(expert, episodes=2, seed=100_000, env_id=DELIVERY)
    assert observations.shape[1] == 17 and labels.shape == (len(observations), 3)
    assert np.all(np.abs(labels) <= 1.0) and np.isfinite(observations).all()
    assert stats["samples"] == len(observations) > 2 * 400  # two episodes of about 53 s at 10 Hz
    assert stats["success_rate"] == 1.0 and stats["miss_median_m"] < 5.0
    # The fly-through expert does not deliver the same episodes: the demonstrations are the soft ones.
    fly_through = DemonstrationConfig(**{**SOFT, "touchdown": "fly-through", "terminal_tip_velocity_weight": 0.0})
    assert collect(fly_through.make_expert(), episodes=2, seed=100_000, env_id=DELIVERY)[2]["success_rate"] == 0.0


@pytest.mark.parametrize("change, message", [
    ({"touchdown": "hard"}, r"towcable\.demonstrations\.touchdown must be one of \['fly-through', 'soft'\]"),
    ({"terminal_tip_velocity_weight": -1.0}, r"terminal_tip_velocity_weight must be >= 0"),
    ({"terminal_tip_velocity_weight": "1e4"}, r"demonstrations\.terminal_tip_velocity_weight must be a finite number"),
])
def test_bad_soft_expert_fields_are_rejected(change, message, tmp_path):
    data = _delivery_data()
    data[PROJECT_SECTION]["demonstrations"].update(change)
    with pytest.raises(ConfigError, match=message):
        load_config(_write(tmp_path, data), "sac")
