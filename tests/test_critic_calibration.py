"""agents.critic_calibration: a critic's values against the returns flown."""
import numpy as np
import pytest

from agents.critic_calibration import critic_calibration
from agents.rlpd import discounted_returns


def test_returns_are_discounted_within_each_episode_when_episodes_interleave():
    # two episodes flown side by side, as collect records them: a, b, a, b, a
    rewards, episodes = [1.0, 10.0, 2.0, 20.0, 3.0], [7, 8, 7, 8, 7]
    returns = discounted_returns(rewards, episodes, gamma=0.5)
    np.testing.assert_allclose(returns, [1 + 0.5 * 2 + 0.25 * 3, 10 + 0.5 * 20, 2 + 0.5 * 3, 20.0, 3.0])


def test_a_critic_is_checked_on_the_states_both_policies_fly():
    """A critic that values every action at 2.5 is read as it is: that value on both fliers' states, and no
    preference between the model's action and the start's."""
    import gymnasium as gym
    import torch as th
    from stable_baselines3 import SAC

    import towcable_env  # noqa: F401

    env = gym.make("CableRendezvous-v0", time_limit=3.0)
    model = SAC("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, device="cpu", seed=0)
    reference = SAC("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, device="cpu", seed=1)

    class FlatCritic(th.nn.Module):
        def forward(self, observation, action):
            value = th.full((len(observation), 1), 2.5)
            return value, value + 1.0  # SAC's minimum: 2.5

    model.critic = FlatCritic()
    report = critic_calibration(model, reference, episodes=2, env_id="CableRendezvous-v0",
                                env_kwargs={"time_limit": 3.0})
    for row in report.values():
        assert row["value_mean"] == pytest.approx(2.5) and row["prefers_model_share"] == 0.0
        assert row["value_gap_mean"] == 0.0 and row["episodes"] == 2 and np.isfinite(row["return_mean"])
    with pytest.raises(ValueError, match="must be an off-policy SB3 model with a critic"):
        from stable_baselines3 import PPO

        critic_calibration(PPO("MlpPolicy", env, device="cpu"), reference, env_id="CableRendezvous-v0")
