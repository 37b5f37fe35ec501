"""TD3+BC's behaviour-cloning term on SAC's actor (agents.actor_bc) and the expert labels it reads."""
import numpy as np
import pytest
import torch as th
import torch.nn.functional as F
from gymnasium import spaces

from agents.actor_bc import BehaviourClonedSAC
from agents.rlpd import DemonstrationReplayBuffer

OBSERVATIONS = spaces.Box(-100.0, 100.0, (3,), np.float32)
ACTIONS = spaces.Box(-1.0, 1.0, (1,), np.float32)


def test_expert_labels_are_checked_and_sampled_as_pairs():
    buffer = DemonstrationReplayBuffer(100, OBSERVATIONS, ACTIONS, device="cpu", demonstration_fraction=0.5)
    with pytest.raises(ValueError, match="no expert labels"):
        buffer.sample_expert_labels(4)
    with pytest.raises(ValueError, match=r"shapes \(n, \*\(3,\)\) and \(n, 1\), got \(5, 3\) and \(4, 1\)"):
        buffer.add_expert_labels(np.zeros((5, 3)), np.zeros((4, 1)))
    with pytest.raises(ValueError, match="must be finite"):
        buffer.add_expert_labels(np.full((2, 3), np.nan), np.zeros((2, 1)))
    states = np.arange(30, dtype=np.float32).reshape(10, 3)
    buffer.add_expert_labels(states, states[:, :1] / 100)  # each state's label is its first entry / 100
    observations, expert_actions = buffer.sample_expert_labels(64)
    assert observations.shape == (64, 3) and expert_actions.shape == (64, 1)
    np.testing.assert_array_equal(expert_actions.numpy()[:, 0], observations.numpy()[:, 0] / 100)
    assert len(np.unique(observations.numpy()[:, 0])) > 5  # drawn across the set, not one row


@pytest.fixture
def cloned():
    import gymnasium as gym

    model = BehaviourClonedSAC("MlpPolicy", gym.make("Pendulum-v1"), policy_kwargs={"net_arch": [16, 16]}, seed=0,
                               device="cpu", actor_bc_weight=0.4, replay_buffer_class=DemonstrationReplayBuffer,
                               replay_buffer_kwargs={"demonstration_fraction": 0.5})
    generator = np.random.default_rng(0)
    model.replay_buffer.add_expert_labels(generator.normal(size=(50, 3)), generator.uniform(-1, 1, size=(50, 1)))
    return model


def test_the_term_is_the_weighted_distance_from_the_expert_scaled_by_the_mean_absolute_value(cloned):
    model = cloned
    model.update_metrics = {}
    q_values = th.tensor([[-3.0], [5.0]])
    np.random.seed(3)
    penalty = model.actor_penalty(_Batch(2), q_values)
    np.random.seed(3)
    observations, expert_actions = model.replay_buffer.sample_expert_labels(2)
    distance = F.mse_loss(model.actor(observations, deterministic=True), expert_actions)
    assert penalty.item() == pytest.approx(0.4 * 4.0 * distance.item(), rel=1e-6)  # mean |Q| = 4
    assert model.update_metrics["actor_bc_distance"] == [pytest.approx(distance.item(), rel=1e-6)]
    # Its gradient pulls the actor's deterministic action toward the expert's: one step of it lowers the distance.
    model.actor.optimizer.zero_grad()
    penalty.backward()
    assert all(p.grad is None or th.all(p.grad == 0) for p in model.critic.parameters())
    model.actor.optimizer.step()
    assert F.mse_loss(model.actor(observations, deterministic=True), expert_actions).item() < distance.item()


class _Batch:
    """The rows of a batch, all the term reads of it."""

    def __init__(self, n):
        self.observations = th.zeros(n, 3)


def test_behaviour_cloned_sac_needs_a_weight_and_the_demonstrations_buffer():
    import gymnasium as gym

    with pytest.raises(ValueError, match="actor_bc_weight must be a number > 0, got -1"):
        BehaviourClonedSAC("MlpPolicy", gym.make("Pendulum-v1"), actor_bc_weight=-1)
    with pytest.raises(ValueError, match="needs replay_buffer_class=agents.rlpd.DemonstrationReplayBuffer"):
        BehaviourClonedSAC("MlpPolicy", gym.make("Pendulum-v1"))
    model = BehaviourClonedSAC("MlpPolicy", gym.make("Pendulum-v1"), replay_buffer_class=DemonstrationReplayBuffer)
    with pytest.raises(ValueError, match="add_expert_labels"):
        model.actor_penalty(_Batch(2), th.ones(2, 1))


def test_a_tiny_behaviour_cloned_run_reads_the_pretrainings_labels_and_loads_as_sac(tmp_path):
    import yaml
    from stable_baselines3 import SAC

    from agents.train import train
    from agents.zoo_config import ConfigError, load_config
    from checks import tiny_sac_file

    path = tmp_path / "bc.yml"
    block, project = tiny_sac_file(path, actor_bc_weight=0.4, critic_layer_norm=True)
    train("sac", seed=0, n_timesteps=64, hyperparams_path=path, log_dir=tmp_path, progress_bar=False,
          final_eval_episodes=0, tensorboard=False, verbose=0)
    loaded = SAC.load(tmp_path / "sac_seed0" / "model.zip", device="cpu")
    assert loaded.actor_bc_weight == 0.4 and loaded._n_updates > 0
    for conflict, message in (({"demonstration_fraction": 0}, "actor_bc_weight: needs algo sac and "
                                                               "demonstration_fraction > 0"),
                              ({"calql_weight": 1.0}, "without imitation_bootstrap or calql_weight")):
        path.write_text(yaml.safe_dump({"CableRendezvous-v0": block, "towcable": {**project, **conflict}}))
        with pytest.raises(ConfigError, match=message):
            load_config(path, "sac")


def test_pretraining_hands_over_every_rounds_labelled_states():
    import gymnasium as gym
    from stable_baselines3 import SAC

    import towcable_env  # noqa: F401  (registers the envs)
    from agents.demonstrations import DemonstrationConfig, pretrain

    model = SAC("MlpPolicy", gym.make("CableRendezvous-v0", time_limit=5.0), policy_kwargs={"net_arch": [16]},
                seed=0, device="cpu")
    labelled = []
    rounds = pretrain(model, DemonstrationConfig(episodes=2, dagger_rounds=1, epochs=1, batch_size=256), seed=11,
                      env_kwargs={"time_limit": 5.0}, log=lambda *_: None, labelled=labelled)
    observations, expert_actions = labelled[0]
    # The last fit read both rounds' labels: the expert's first flight (2 episodes of 50 steps) and DAgger's round.
    assert len(observations) == len(expert_actions) == rounds[-1]["samples"] == 200 > rounds[0]["samples"] == 100
    assert observations.shape[1:] == model.observation_space.shape and expert_actions.shape[1:] == (3,)
