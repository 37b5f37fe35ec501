"""History agents: trained on the batched history (agents.vec_env), flown on raw observations (agents.history)."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from agents.episodes import run_episodes
from agents.history import EpisodeHistories
from agents.residual import ResidualAgentPolicy
from agents.vec_env import SB3CableVecEnv
from towcable_env.wrappers import observation_history

LENGTH = 4


class LinearModel:
    """A stand-in for an SB3 model on history vectors: a fixed linear map, and a record of what it saw."""

    def __init__(self, size):
        self.observation_space = spaces.Box(-np.inf, np.inf, (size,), np.float32)
        self.weights = np.random.default_rng(1).normal(0.0, 0.3, (size, 3))
        self.seen = []

    def predict(self, observations, deterministic=True):
        self.seen.append(np.array(observations))
        return np.tanh(observations @ self.weights - [0.0, 0.4, -0.2]).astype(np.float32), None  # as SB3 acts


def test_the_training_env_gives_each_row_the_wrappers_history_through_autoresets():
    envs = SB3CableVecEnv(3, {"time_limit": 5.0}, history_length=LENGTH)
    envs.seed(20)
    singles = [observation_history(gym.make("CableRendezvous-v0", time_limit=5.0), LENGTH) for _ in range(3)]
    observations = envs.reset()
    for i, env in enumerate(singles):
        expected, _ = env.reset(seed=20 + i)
        np.testing.assert_array_equal(observations[i], expected)
    assert envs.observation_space.shape == (80,) and envs.observation_space.contains(observations[0])
    rng, ends = np.random.default_rng(0), 0
    for _ in range(120):
        actions = rng.uniform(-1.2, 1.2, (3, 3))
        envs.step_async(actions)
        observations, _, dones, infos = envs.step_wait()
        for i, env in enumerate(singles):
            expected, _, terminated, truncated, _ = env.step(actions[i])
            if terminated or truncated:
                ends += 1
                np.testing.assert_array_equal(infos[i]["terminal_observation"], expected)
                expected, _ = env.reset()
            assert dones[i] == (terminated or truncated)
            np.testing.assert_array_equal(observations[i], expected)
    assert ends >= 3


def test_a_history_agent_flies_raw_observations_seeing_what_it_was_trained_on():
    """The loaded policy keeps each episode's history itself (SB3's recurrent convention: state = episode ids):
    flown by the episode runner on raw observations, its model sees exactly the training env's vectors."""
    seeds = [30, 31, 32]
    flown = LinearModel(80)
    policy = ResidualAgentPolicy(flown, label="history", history_length=LENGTH, env_id="CableRendezvous-v0",
                                 env_kwargs={"time_limit": 4.0})
    results = run_episodes(policy, seeds, env_id="CableRendezvous-v0")
    trained = LinearModel(80)
    envs = SB3CableVecEnv(3, {"time_limit": 4.0}, history_length=LENGTH)
    envs.seed(30)
    observations, active = envs.reset(), np.ones(3, dtype=bool)
    for step, seen in enumerate(flown.seen):
        rows = np.flatnonzero(active)
        np.testing.assert_array_equal(seen, observations[rows], err_msg=f"step {step}")
        actions, _ = trained.predict(observations)
        envs.step_async(actions)
        observations, _, dones, _ = envs.step_wait()
        active &= ~dones
    assert not active.any() and len(flown.seen) == 40 and results.success.size == 3  # 4 s of 0.1 s steps


def test_episode_histories_start_a_row_again_when_its_time_goes_back():
    histories = EpisodeHistories(2)
    observation = np.zeros((1, 17), dtype=np.float32)
    first, ids = histories.observe(observation)
    histories.acted(ids, [[0.5, 0.5, 0.5]])
    later = observation.copy()
    later[0, 12] = 0.1
    second, same = histories.observe(later)
    assert same[0] == ids[0] and np.all(second[0, 37:40] == 0.5)
    again, new = histories.observe(observation)  # time 0 again: another episode
    assert new[0] != ids[0] and np.all(again == first)
    with pytest.raises(ValueError, match="one episode id per observation"):
        histories.observe(np.zeros((2, 17)), state=[0])


def test_a_history_length_must_fit_the_model():
    with pytest.raises(ValueError, match="a history of 4 frames is 80 entries, the model observes"):
        ResidualAgentPolicy(LinearModel(17), label="m", history_length=4)


def test_a_history_agent_trains_from_nmpc_and_loads_as_a_policy_of_raw_observations(tmp_path):
    """The zoo's env_wrapper list names the history; DAgger's learner observes it, labelled by NMPC (one
    controller per episode, re-planned from the states the learner flies to); the saved model records the
    history and loads as a policy of the env's own observations."""
    import yaml

    from agents import load_agent
    from agents.loading import read_metadata
    from agents.train import load_hyperparams, train
    from agents.zoo_config import HISTORY_WRAPPERS, load_config

    block = {**load_hyperparams("agents/hyperparams/ppo.yml"), "n_envs": 2, "n_steps": 32, "batch_size": 32,
             "n_epochs": 1, "normalize": False, "env_kwargs": {"time_limit": 20.0},
             "env_wrapper": [HISTORY_WRAPPERS[0], {HISTORY_WRAPPERS[1]: {"stack_size": 3}}, HISTORY_WRAPPERS[2]]}
    path = tmp_path / "history.yml"
    path.write_text(yaml.safe_dump({"CableRendezvous-v0": block, "towcable": {
        "eval_freq": 0, "checkpoint_freq": 0,
        "demonstrations": {"expert": "nmpc", "episodes": 1, "dagger_rounds": 1, "epochs": 1, "batch_size": 256}}}))
    assert load_config(path, "ppo").history_length == 3
    record = train("ppo", seed=0, n_timesteps=64, hyperparams_path=path, log_dir=tmp_path, progress_bar=False,
                   final_eval_episodes=0, tensorboard=False, verbose=0)
    rounds = record["demonstrations"]["rounds"]
    assert [r["samples"] for r in rounds] == [200, 400]  # 20 s episodes of 0.1 s steps, one per round
    model = tmp_path / "ppo_seed0" / "model.zip"
    assert read_metadata(model)["observation_history"] == 3
    agent = load_agent(model)
    assert agent.history_length == 3 and agent.model.observation_space.shape == (60,)
    results = run_episodes(agent, [1000, 1001])
    assert results.success.size == 2 and results.decisions == 400


def test_a_privileged_expert_is_told_each_episodes_scenario():
    """The oracle NMPC (the episode's true parameters and present wind) labels what it flies: without noise
    its labels are its actions, and knowing the randomized physics it lands."""
    from agents.demonstrations import collect
    from baselines.adaptive_mpc import OracleNMPCPolicy

    observations, labels, stats = collect(OracleNMPCPolicy(), 1, 7003, {"randomize_physics": True, "gusts": "none"},
                                          history_length=2)
    assert observations.shape == (len(labels), 40) and stats["success_rate"] == 1.0
    np.testing.assert_array_equal(observations[1:, 37:40], np.clip(labels[:-1], -1.0, 1.0))  # its actions flown


@pytest.mark.parametrize("wrappers, match", [
    (["towcable_env.wrappers.LastActionObservation", "gymnasium.wrappers.FlattenObservation"],
     "in this order"),
    (["towcable_env.wrappers.LastActionObservation", {"gymnasium.wrappers.FrameStackObservation": {"stack_size": 0}},
      "gymnasium.wrappers.FlattenObservation"], "stack_size must be an integer >= 1"),
    (["towcable_env.wrappers.LastActionObservation",
      {"gymnasium.wrappers.FrameStackObservation": {"stack_size": 2, "padding_type": "zero"}},
      "gymnasium.wrappers.FlattenObservation"], "padding_type: reset"),
])
def test_a_history_wrapper_list_is_checked(tmp_path, wrappers, match):
    import yaml

    from agents.train import load_hyperparams
    from agents.zoo_config import ConfigError, load_config

    block = {**load_hyperparams("agents/hyperparams/ppo.yml"), "env_wrapper": wrappers}
    path = tmp_path / "bad.yml"
    path.write_text(yaml.safe_dump({"CableRendezvous-v0": block}))
    with pytest.raises(ConfigError, match=match):
        load_config(path, "ppo")


def test_a_recurrent_agent_trains_and_flies_many_episodes_as_each_alone(tmp_path):
    """sb3-contrib's RecurrentPPO (ppo_lstm) from a zoo-layout file; loaded, its LSTM state is kept per episode:
    three episodes flown in one batch get the actions each gets flown alone."""
    import yaml

    from agents import load_agent
    from agents.train import train
    from agents.zoo_config import ConfigError, load_config

    block = {"n_envs": 2, "n_timesteps": 64, "policy": "MlpLstmPolicy", "n_steps": 32, "batch_size": 32,
             "n_epochs": 1, "policy_kwargs": "dict(lstm_hidden_size=16, net_arch=[32])",
             "env_kwargs": {"time_limit": 3.0}}
    path = tmp_path / "lstm.yml"
    path.write_text(yaml.safe_dump({"CableRendezvous-v0": block, "towcable": {"eval_freq": 0, "checkpoint_freq": 0}}))
    train("ppo_lstm", seed=0, hyperparams_path=path, log_dir=tmp_path, progress_bar=False, final_eval_episodes=0,
          tensorboard=False, verbose=0)
    agent = load_agent(tmp_path / "ppo_lstm_seed0" / "model.zip")
    assert agent.lstm_states is not None and "recurrent" in repr(agent)
    seeds = [40, 41, 42]

    def fly(rows, forget=False):
        """Each step's actions of ``rows`` (seeds) flown in one batch, the state passed back as SB3 does."""
        envs = gym.make_vec("CableRendezvous-v0", num_envs=len(rows), vectorization_mode="vector_entry_point",
                            time_limit=3.0)
        observations, _ = envs.reset(seed=rows)
        state, starts, actions = None, np.ones(len(rows), dtype=bool), []
        for _ in range(30):
            action, state = agent.predict(observations, state=None if forget else state, episode_start=starts)
            starts = np.full(len(rows), forget)
            actions.append(action)
            observations, *_ = envs.step(action)
        return np.array(actions)

    together = fly(seeds)
    alone = np.concatenate([fly([seed]) for seed in seeds], axis=1)
    # The same to torch's batch rounding (float32); a mixed-up memory is far off, as one that forgets shows.
    np.testing.assert_allclose(together, alone, rtol=0, atol=1e-6)
    assert np.abs(fly(seeds, forget=True) - together).max() > 1e-3
    path.write_text(yaml.safe_dump({"CableRendezvous-v0": block, "towcable": {"demonstrations": {"episodes": 2}}}))
    with pytest.raises(ConfigError, match="need a feed-forward policy"):
        load_config(path, "ppo_lstm")


@pytest.mark.parametrize("expert, terminal", [("oracle-nmpc", "hard"), ("oracle-nmpc-penalty", "penalty")])
def test_the_oracle_experts_end_as_named(expert, terminal):
    """Each oracle expert is the privileged OracleNMPCPolicy with its ending, acting every control period."""
    from agents.demonstrations import DemonstrationConfig
    from baselines.adaptive_mpc import OracleNMPCPolicy

    built = DemonstrationConfig(expert=expert).make_expert(control_period=0.5)
    assert isinstance(built, OracleNMPCPolicy) and built.privileged
    assert built.terminal == terminal and built.control_period == 0.5


@pytest.mark.parametrize("expert", ["nmpc", "oracle-nmpc", "oracle-nmpc-penalty"])
def test_an_nmpc_expert_keeps_the_margin_it_is_given(expert):
    """safety_margin raises an NMPC teacher's floors (its plans keep that far above them); unset, its own 1 m."""
    from agents.demonstrations import DemonstrationConfig
    from baselines.solver_defaults import DEFAULT_SAFETY_MARGIN

    assert DemonstrationConfig(expert=expert, safety_margin=15.0).make_expert().safety_margin == 15.0
    assert DemonstrationConfig(expert=expert).make_expert().safety_margin == DEFAULT_SAFETY_MARGIN
    with pytest.raises(ValueError, match="safety_margin.*got -1"):
        DemonstrationConfig(expert=expert, safety_margin=-1.0)


def test_an_unknown_expert_is_named_with_the_allowed():
    from agents.demonstrations import DemonstrationConfig

    with pytest.raises(ValueError, match="oracle-nmpc-penalty.*got 'oracle'"):
        DemonstrationConfig(expert="oracle")
