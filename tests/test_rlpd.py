"""RLPD's symmetric sampling (agents.rlpd): half of every batch from the demonstrations, with n-step returns."""
import numpy as np
import pytest
from gymnasium import spaces

from agents.rlpd import DemonstrationReplayBuffer, prior_data

OBSERVATIONS = spaces.Box(-10.0, 10.0, (2,), np.float32)
ACTIONS = spaces.Box(-1.0, 1.0, (1,), np.float32)


def buffer(n_steps=3, gamma=0.9, fraction=0.5):
    return DemonstrationReplayBuffer(1000, OBSERVATIONS, ACTIONS, device="cpu", n_envs=1,
                                     demonstration_fraction=fraction, n_steps=n_steps, gamma=gamma)


def demonstrations():
    """Two episodes interleaved as the collector records them: A of 4 steps (ends), B of 2 (ends)."""
    episodes = np.array([7, 9, 7, 9, 7, 7])
    steps = np.array([0, 0, 1, 1, 2, 3])
    observations = np.stack([episodes, steps], axis=1).astype(np.float32)
    next_observations = observations + [0.0, 1.0]
    rewards = np.array([1.0, 10.0, 2.0, 20.0, 3.0, 4.0])
    dones = np.array([False, False, False, True, False, True])
    return observations, np.zeros((6, 1)), rewards, next_observations, dones, episodes


def test_the_demonstrations_get_n_step_returns_within_their_own_episode():
    replay = buffer(n_steps=3, gamma=0.9)
    replay.add_demonstrations(*demonstrations())
    observations, _, following, dones, returns, discounts = replay.demonstrations
    # Episode 7 from step 0: 1 + 0.9 * 2 + 0.81 * 3, bootstrapped from after step 2, discount 0.9^3.
    assert returns[0, 0] == pytest.approx(1 + 0.9 * 2 + 0.81 * 3)
    np.testing.assert_array_equal(following[0], [7.0, 3.0])
    assert dones[0, 0] == 0.0 and discounts[0, 0] == pytest.approx(0.729)
    # Episode 9 from step 0 ends after two steps: no bootstrap past its end.
    assert returns[1, 0] == pytest.approx(10 + 0.9 * 20) and dones[1, 0] == 1.0
    assert discounts[1, 0] == pytest.approx(0.81)
    # Episode 7's last step: its own reward, done.
    assert returns[5, 0] == pytest.approx(4.0) and dones[5, 0] == 1.0


def test_half_of_each_batch_comes_from_the_demonstrations_all_of_it_while_the_buffer_is_empty():
    replay = buffer()
    replay.add_demonstrations(*demonstrations())
    early = replay.sample(64)
    assert early.observations.shape == (64, 2) and set(early.observations[:, 0].tolist()) <= {7.0, 9.0}
    for step in range(50):  # online transitions, observations (-1, step)
        replay.add(np.array([[-1.0, step]]), np.array([[-1.0, step + 1]]), np.zeros((1, 1)), np.array([0.5]),
                   np.array([step % 10 == 9]), [{}])
    batch = replay.sample(64)
    online = (batch.observations[:, 0] == -1.0).sum().item()
    assert online == 32 and batch.discounts.shape == (64, 1)


def test_prior_data_keeps_episodes_of_two_rounds_apart():
    first, second = demonstrations(), demonstrations()
    merged = prior_data([first, second])
    assert len(merged[0]) == 12 and len(np.unique(merged[5])) == 4  # the same seeds, two rounds: four episodes


def layer_norms(module) -> int:
    from torch import nn

    return sum(isinstance(m, nn.LayerNorm) for m in module.modules())


def test_bad_demonstrations_raise():
    with pytest.raises(ValueError, match="demonstration_fraction must be a number from 0 to 1"):
        buffer(fraction=1.5)
    observations, actions, rewards, following, dones, episodes = demonstrations()
    with pytest.raises(ValueError, match="one length"):
        buffer().add_demonstrations(observations, actions, rewards[:3], following, dones, episodes)
    with pytest.raises(ValueError, match=r"shapes \(n, \*\(2,\)\)"):
        buffer().add_demonstrations(observations[:, :1], actions, rewards, following, dones, episodes)


@pytest.mark.parametrize("algo", ["sac", "tqc"])
def test_off_policy_fine_tunes_with_the_demonstrations_in_its_replay(tmp_path, algo):
    """A tiny SAC or TQC run: pretrained by behaviour cloning, its replay holds the demonstrations' transitions, and
    the saved model loads as the algorithm it was trained with."""
    import yaml

    from agents.train import train
    from agents.zoo_config import ConfigError, load_config
    from checks import tiny_sac_file

    path = tmp_path / "rlpd.yml"
    block, project = tiny_sac_file(path, **({"critic_layer_norm": True} if algo == "sac" else {}))
    seen = {}
    import agents.rlpd as rlpd

    original = rlpd.DemonstrationReplayBuffer.add_demonstrations

    def spy(self, *arrays):
        seen["transitions"], seen["n_steps"] = len(arrays[0]), self.n_steps
        return original(self, *arrays)

    rlpd.DemonstrationReplayBuffer.add_demonstrations = spy
    try:
        train(algo, seed=0, n_timesteps=64, hyperparams_path=path, log_dir=tmp_path, progress_bar=False,
              final_eval_episodes=0, tensorboard=False, verbose=0)
    finally:
        rlpd.DemonstrationReplayBuffer.add_demonstrations = original
    assert seen == {"transitions": 200, "n_steps": block["n_steps"]}  # two 5-s expert episodes, the file's n-step
    from agents.loading import algorithm_class, load_agent, read_metadata

    model_path = tmp_path / f"{algo}_seed0" / "model.zip"
    assert read_metadata(model_path)["algo"] == algo
    loaded = load_agent(model_path).model
    assert type(loaded) is algorithm_class(algo)
    # RLPD's LayerNorm critics (SAC's file sets them): one after each of the two hidden layers of both critics
    assert layer_norms(loaded.critic) == (4 if algo == "sac" else 0) and layer_norms(loaded.actor) == 0
    path.write_text(yaml.safe_dump({"CableRendezvous-v0": block, "towcable": {**project, "demonstrations": None}}))
    with pytest.raises(ConfigError, match="demonstration_fraction: needs algo sac"):
        load_config(path, "sac")


@pytest.fixture
def pendulum():
    import gymnasium as gym

    return gym.make("Pendulum-v1")


def test_layer_norm_critics_are_rlpds_and_load_as_sac(pendulum, tmp_path):
    """critic_layer_norm: a LayerNorm after every hidden layer of both critics and their targets, none in the actor;
    the critics' optimizer holds exactly their parameters; the saved model loads as SB3's SAC with the same Q."""
    import torch as th
    from stable_baselines3 import SAC

    from agents.rlpd import RLPDSAC

    model = RLPDSAC("MlpPolicy", pendulum, policy_kwargs={"net_arch": [16, 16, 16], "critic_layer_norm": True},
                    seed=0, device="cpu")
    assert layer_norms(model.critic) == layer_norms(model.critic_target) == 6 and layer_norms(model.actor) == 0
    optimized = {id(p) for group in model.critic.optimizer.param_groups for p in group["params"]}
    assert optimized == {id(p) for p in model.critic.parameters()}
    plain = RLPDSAC("MlpPolicy", pendulum, policy_kwargs={"net_arch": [16, 16, 16]}, seed=0, device="cpu")
    assert layer_norms(plain.critic) == 0
    assert plain.critic.state_dict().keys() == SAC("MlpPolicy", pendulum, policy_kwargs={"net_arch": [16, 16, 16]},
                                                   device="cpu").critic.state_dict().keys()
    model.save(tmp_path / "rlpd.zip")
    loaded = SAC.load(tmp_path / "rlpd.zip", device="cpu")
    observation, action = th.zeros((3, 3)), th.full((3, 1), 0.5)
    assert layer_norms(loaded.critic) == 6
    for before, after in zip(model.critic(observation, action), loaded.critic(observation, action)):
        assert th.equal(before, after)


def test_layer_norm_critics_need_sac_and_a_flag(pendulum, tmp_path):
    import yaml

    from agents.rlpd import RLPDSAC
    from agents.train import load_hyperparams
    from agents.zoo_config import ConfigError, load_config

    with pytest.raises(ValueError, match="critic_layer_norm must be true or false, got 'yes'"):
        RLPDSAC("MlpPolicy", pendulum, policy_kwargs={"critic_layer_norm": "yes"}, device="cpu")
    path = tmp_path / "tqc.yml"
    path.write_text(yaml.safe_dump({"CableRendezvous-v0": load_hyperparams("agents/hyperparams/sac.yml"),
                                    "towcable": {"critic_layer_norm": True}}))
    with pytest.raises(ConfigError, match="critic_layer_norm: needs algo sac .* got algo tqc"):
        load_config(path, "tqc")
    assert load_config(path, "sac").critic_layer_norm is True


def test_rlpds_update_with_its_hooks_unset_is_sb3s_sac_to_the_bit():
    """RLPDSAC writes SAC's update out to give it hooks (IBRL's target, Cal-QL's penalty); left alone, it trains
    exactly as SB3's SAC from the same seed."""
    import gymnasium as gym
    import torch as th
    from stable_baselines3 import SAC

    from agents.rlpd import RLPDSAC

    def trained(cls):  # built and trained one after the other: the seed sets the global generators at each
        model = cls("MlpPolicy", gym.make("Pendulum-v1"), policy_kwargs={"net_arch": [16, 16]}, learning_starts=50,
                    batch_size=32, seed=3, device="cpu")
        return model.learn(150)

    ours, theirs = trained(RLPDSAC), trained(SAC)
    assert ours._n_updates == theirs._n_updates == 100
    for mine, sb3 in zip(ours.policy.state_dict().values(), theirs.policy.state_dict().values()):
        assert th.equal(mine, sb3)
    assert th.equal(ours.log_ent_coef, theirs.log_ent_coef)
