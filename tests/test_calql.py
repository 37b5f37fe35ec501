"""Cal-QL (agents.calql): each row's return-to-go in the replay, and the calibrated conservative penalty."""
import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from agents.calql import CalibratedReplayBuffer, CalQLSAC
from agents.rlpd import discounted_returns

OBSERVATIONS = spaces.Box(-100.0, 100.0, (2,), np.float32)
ACTIONS = spaces.Box(-1.0, 1.0, (1,), np.float32)
GAMMA = 0.9


def replay(n_envs=2, fraction=0.0):
    return CalibratedReplayBuffer(100, OBSERVATIONS, ACTIONS, device="cpu", n_envs=n_envs,
                                  demonstration_fraction=fraction, n_steps=3, gamma=GAMMA)


def discounted_returns_to_go(rewards, gamma):
    """One complete episode's returns to go."""
    return discounted_returns(rewards, np.zeros(len(rewards)), gamma)


def fly(buffer, lengths, truncated=()):
    """Two envs side by side, env e's episode k of ``lengths[e][k]`` steps; observation (e, step), reward e + step."""
    steps = [0] * buffer.n_envs
    episode = [0] * buffer.n_envs
    while any(episode[e] < len(lengths[e]) for e in range(buffer.n_envs)):
        observation = np.array([[e, steps[e]] for e in range(buffer.n_envs)], dtype=np.float32)
        done = np.array([episode[e] < len(lengths[e]) and steps[e] + 1 == lengths[e][episode[e]]
                         for e in range(buffer.n_envs)])
        infos = [{"TimeLimit.truncated": bool(done[e] and (e, episode[e]) in truncated)} for e in range(buffer.n_envs)]
        buffer.add(observation, observation + [0, 1], np.zeros((buffer.n_envs, 1)),
                   np.array([e + steps[e] for e in range(buffer.n_envs)], dtype=np.float32), done, infos)
        for e in range(buffer.n_envs):
            steps[e] = 0 if done[e] else steps[e] + 1
            episode[e] += int(done[e])


def test_online_rows_get_their_return_to_go_when_their_episode_ends():
    buffer = replay()
    fly(buffer, [[3, 2], [4, 1]], truncated={(1, 1)})
    # Env 0: episodes of 3 and 2 steps, rewards 0, 1, 2 and 0, 1; env 1: 4 steps (rewards 1..4) then 1 cut short.
    np.testing.assert_allclose(buffer.returns_to_go[:5, 0], [*discounted_returns_to_go([0, 1, 2], GAMMA),
                                                             *discounted_returns_to_go([0, 1], GAMMA)], rtol=1e-6)
    np.testing.assert_allclose(buffer.returns_to_go[:4, 1], discounted_returns_to_go([1, 2, 3, 4], GAMMA), rtol=1e-6)
    assert buffer.returns_to_go[4, 1] == -np.inf  # truncated: its return is not known
    buffer.add(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 1)), np.ones(2), np.array([False, False]), [{}, {}])
    assert np.all(buffer.returns_to_go[5] == -np.inf)  # a running episode's rows: unknown until it ends


def test_a_sampled_row_carries_its_own_return_to_go():
    buffer = replay()
    fly(buffer, [[6, 5, 7], [9, 9]])
    expected = {}
    for e, lengths in enumerate([[6, 5, 7], [9, 9]]):
        for length in lengths:
            for step, value in enumerate(discounted_returns_to_go([e + s for s in range(length)], GAMMA)):
                expected.setdefault((e, step), set()).add(round(float(value), 3))
    batch = buffer.sample(256)
    assert isinstance(batch.returns_to_go, th.Tensor) and batch.returns_to_go.shape == (256, 1)
    for (e, step), value in zip(batch.observations.numpy(), batch.returns_to_go.numpy()[:, 0]):
        assert round(float(value), 3) in expected[(int(e), int(step))]


def test_demonstrations_carry_the_return_to_go_of_their_complete_episodes():
    buffer = replay(n_envs=1, fraction=1.0)
    episodes = np.array([7, 9, 7, 9, 7, 5])  # 7: three steps, ends; 9: two steps, ends; 5: never ends
    observations = np.stack([episodes, np.zeros(6)], axis=1).astype(np.float32)
    rewards = np.array([1.0, 10.0, 2.0, 20.0, 3.0, 4.0])
    dones = np.array([False, False, False, True, True, False])
    buffer.add_demonstrations(observations, np.zeros((6, 1)), rewards, observations, dones, episodes)
    references = buffer.demonstrations[-1][:, 0]
    np.testing.assert_allclose(references[[0, 2, 4]], discounted_returns_to_go([1, 2, 3], GAMMA), rtol=1e-6)
    np.testing.assert_allclose(references[[1, 3]], discounted_returns_to_go([10, 20], GAMMA), rtol=1e-6)
    assert references[5] == -np.inf
    batch = buffer.sample(64)
    assert batch.returns_to_go.shape == (64, 1) and len(batch) == 7


@pytest.fixture
def calql():
    import gymnasium as gym

    return CalQLSAC("MlpPolicy", gym.make("Pendulum-v1"), policy_kwargs={"net_arch": [16, 16]}, seed=0,
                    device="cpu", calql_weight=2.0, calql_actions=3, replay_buffer_class=CalibratedReplayBuffer,
                    replay_buffer_kwargs={"demonstration_fraction": 0.0})


def batch_of(model, returns_to_go):
    n = len(returns_to_go)
    generator = th.Generator().manual_seed(1)
    from agents.calql import CalibratedSamples

    return CalibratedSamples(th.randn(n, 3, generator=generator), th.rand(n, 1, generator=generator) * 2 - 1,
                             th.randn(n, 3, generator=generator), th.zeros(n, 1), th.zeros(n, 1), None,
                             th.tensor(returns_to_go, dtype=th.float32).reshape(-1, 1))


def critic_gradient(model, loss):
    model.critic.zero_grad()
    loss.backward()
    return th.cat([p.grad.flatten() for p in model.critic.parameters() if p.grad is not None])


def test_the_penalty_pushes_the_policys_values_down_only_to_the_return_to_go(calql):
    model = calql
    model.update_metrics = {}
    unknown = batch_of(model, [-np.inf] * 8)
    q_data = model.critic(unknown.observations, unknown.actions)
    penalty = model.critic_penalty(unknown, q_data)
    assert model.update_metrics["calql_bound_share"][0] == 0.0  # nothing to raise the samples to
    gradient = critic_gradient(model, penalty)
    q_data = model.critic(unknown.observations, unknown.actions)
    assert not np.allclose(gradient.numpy(), critic_gradient(model, -2.0 * sum(q.mean() for q in q_data)).numpy())
    # A return-to-go far above every value: the policy's samples are raised to it, a constant, and the penalty
    # is the constant minus the data's values; its gradient is the data's alone.
    known = batch_of(model, [1e3] * 8)
    q_data = model.critic(known.observations, known.actions)
    penalty = model.critic_penalty(known, q_data)
    assert model.update_metrics["calql_bound_share"][-1] == 1.0
    gradient = critic_gradient(model, penalty)
    q_data = model.critic(known.observations, known.actions)
    data_only = critic_gradient(model, -2.0 * sum(q.mean() for q in q_data))
    np.testing.assert_allclose(gradient.numpy(), data_only.numpy(), rtol=1e-4, atol=1e-6)


def test_calql_needs_its_buffer_and_a_weight():
    import gymnasium as gym

    with pytest.raises(ValueError, match="calql_weight must be a number > 0, got 0"):
        CalQLSAC("MlpPolicy", gym.make("Pendulum-v1"), calql_weight=0)
    with pytest.raises(ValueError, match="calql_actions must be an integer >= 1, got 2.5"):
        CalQLSAC("MlpPolicy", gym.make("Pendulum-v1"), calql_actions=2.5)
    with pytest.raises(ValueError, match="needs replay_buffer_class=agents.calql.CalibratedReplayBuffer"):
        CalQLSAC("MlpPolicy", gym.make("Pendulum-v1"))


def test_a_tiny_calql_run_trains_logs_its_gap_and_loads_as_sac(tmp_path):
    import yaml
    from stable_baselines3 import SAC

    from agents.train import train
    from agents.zoo_config import ConfigError, load_config
    from checks import tiny_sac_file

    path = tmp_path / "calql.yml"
    block, project = tiny_sac_file(path, calql_weight=1.0, calql_actions=2, critic_layer_norm=True)
    train("sac", seed=0, n_timesteps=64, hyperparams_path=path, log_dir=tmp_path, progress_bar=False,
          final_eval_episodes=0, tensorboard=False, verbose=0)
    loaded = SAC.load(tmp_path / "sac_seed0" / "model.zip", device="cpu")
    assert loaded.calql_weight == 1.0 and loaded.calql_actions == 2
    assert loaded._n_updates > 0
    path.write_text(yaml.safe_dump({"CableRendezvous-v0": block, "towcable": {**project, "demonstration_fraction": 0}}))
    with pytest.raises(ConfigError, match="calql_weight: needs algo sac and demonstration_fraction > 0"):
        load_config(path, "sac")
