"""IBRL (agents.ibrl): the frozen imitation actor and SAC's actor both propose; the critic's choice acts and
bootstraps."""
import numpy as np
import pytest
import torch as th

from agents.ibrl import IBRLSAC


@pytest.fixture
def model():
    """A fresh tiny model per test: some freeze its imitation actor, which the first test must not see."""
    import gymnasium as gym

    return IBRLSAC("MlpPolicy", gym.make("Pendulum-v1"), learning_starts=0, batch_size=16, buffer_size=200,
                   policy_kwargs={"net_arch": [16]}, seed=0, device="cpu")


def test_before_freezing_it_acts_as_sac(model):
    observation = th.zeros((4, 3))
    assert not bool(model.policy.imitation_frozen)
    assert th.equal(model.policy._predict(observation, deterministic=True), model.actor(observation, True))


def test_the_critic_picks_the_proposal_it_values_more(model):
    """With a critic that values only actions near +0.5, the proposal nearer it is taken, row by row."""
    model.policy.freeze_imitation()
    observation = th.zeros((2, 3))
    imitation = model.policy.imitation_actor(observation, deterministic=True)

    def critic(obs, action):
        value = -(action - 0.5).abs()
        return value, value + 1.0  # two heads: the minimum is the first

    assert th.all(imitation.abs() < 0.99)  # a fresh tanh actor: well inside the bounds
    actor_action = th.tensor([[-1.0], [0.5]])  # worse than any imitation action, then the best
    chosen, actor_wins, q = model.policy.better_proposal(observation, actor_action, critic=critic)
    assert actor_wins.squeeze(1).tolist() == [False, True]
    assert th.allclose(chosen, th.where(actor_wins, actor_action, imitation))
    assert th.allclose(q, th.maximum(critic(None, actor_action)[0], critic(None, imitation)[0]))


def test_the_imitation_actor_stays_frozen_while_the_actor_learns(model, tmp_path):
    """A few hundred SAC updates move the actor, never the imitation actor; the proposal share is logged; the
    model saves and loads back with its imitation actor and its proposal on."""
    from stable_baselines3 import SAC

    model.policy.freeze_imitation()
    frozen = [p.detach().clone() for p in model.policy.imitation_actor.parameters()]
    actor_before = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(300)
    assert all(th.equal(a, b) for a, b in zip(frozen, model.policy.imitation_actor.parameters()))
    assert any(not th.equal(a, b) for a, b in zip(actor_before, model.actor.parameters()))
    share = model.logger.name_to_value.get("train/actor_proposal_share")
    assert 0.0 <= share <= 1.0
    model.save(tmp_path / "ibrl.zip")
    loaded = SAC.load(tmp_path / "ibrl.zip", device="cpu")
    assert bool(loaded.policy.imitation_frozen)
    observation = np.zeros((5, 3), dtype=np.float32)
    assert np.allclose(loaded.predict(observation, deterministic=True)[0],
                       model.predict(observation, deterministic=True)[0])


def test_imitation_bootstrap_needs_sac_and_demonstrations(tmp_path):
    import yaml

    from agents.train import load_hyperparams
    from agents.zoo_config import ConfigError, load_config

    block = load_hyperparams("agents/hyperparams/sac.yml")
    path = tmp_path / "ibrl.yml"
    path.write_text(yaml.safe_dump({"CableRendezvous-v0": block, "towcable": {"imitation_bootstrap": True}}))
    with pytest.raises(ConfigError, match="imitation_bootstrap: needs algo sac .* demonstrations null"):
        load_config(path, "sac")


def test_towcable_train_freezes_the_pretrained_actor_and_ships_the_proposal(tmp_path):
    """A tiny ``imitation_bootstrap`` run: trained as IBRLSAC, its pretrained model already proposes (both actors
    equal, so it acts as the clone), and the saved models load as SAC with the proposal on."""
    import yaml

    from agents.ibrl import IBRLPolicy
    from agents.loading import load_agent, read_metadata
    from agents.train import load_hyperparams, train

    block = {**load_hyperparams("agents/hyperparams/sac.yml"), "n_envs": 2, "learning_starts": 0, "batch_size": 32,
             "buffer_size": 1000, "train_freq": 4, "gradient_steps": 1, "env_kwargs": {"time_limit": 5.0}}
    project = {"eval_freq": 0, "checkpoint_freq": 0, "actor_warmup_steps": 0, "demonstration_fraction": 0.5,
               "imitation_bootstrap": True,
               "demonstrations": {"episodes": 2, "dagger_rounds": 0, "epochs": 1, "batch_size": 256}}
    path = tmp_path / "ibrl.yml"
    path.write_text(yaml.safe_dump({"CableRendezvous-v0": block, "towcable": project}))
    train("sac", seed=0, n_timesteps=64, hyperparams_path=path, log_dir=tmp_path, progress_bar=False,
          final_eval_episodes=0, tensorboard=False, verbose=0)
    run = tmp_path / "sac_seed0"
    assert read_metadata(run / "model.zip")["algo"] == "sac"
    for name in ("pretrained_model", "model"):
        policy = load_agent(run / f"{name}.zip").model.policy
        assert isinstance(policy, IBRLPolicy) and bool(policy.imitation_frozen)
    pretrained = load_agent(run / "pretrained_model.zip").model.policy
    observation = th.randn(8, *pretrained.observation_space.shape)
    assert th.equal(pretrained._predict(observation, deterministic=True), pretrained.actor(observation, True))
    final = load_agent(run / "model.zip").model.policy
    assert any(not th.equal(a, b) for a, b in zip(final.actor.parameters(), final.imitation_actor.parameters()))
