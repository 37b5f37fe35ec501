"""agents.episodes: every policy in its own env (an agent's from its metadata, a baseline the one asked for)."""
import types
from pathlib import Path

import pytest

from agents import episodes
from agents.compare import compare
from agents.episodes import SCENARIO_KWARGS, episode_env, run_episodes
from agents.loading import load_agent, model_env, model_sha256

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

TRAINED = Path(episodes.__file__).resolve().parent / "trained"
DELIVERY, RENDEZVOUS = "CableDelivery-v0", "CableRendezvous-v0"


def _agent(env_id, env_kwargs=None, label="stub"):
    return types.SimpleNamespace(env_id=env_id, env_kwargs=env_kwargs, label=label)


def test_an_agent_flies_its_own_env_under_the_callers_arguments():
    agent = _agent("CableRendezvousTurbulent-v0", {"gamma": 0.99, "time_limit": 70.0})
    # A variant of the rendezvous can fly the rendezvous's episodes: its own id, the caller's arguments over its own.
    assert episode_env(agent, RENDEZVOUS, {"turbulence": None, "time_limit": 80.0}) == (
        "CableRendezvousTurbulent-v0", {"gamma": 0.99, "time_limit": 80.0, "turbulence": None})
    assert episode_env(agent) == ("CableRendezvousTurbulent-v0", {"gamma": 0.99, "time_limit": 70.0})
    baseline = object()  # names no env: the one asked for, default the rendezvous
    assert episode_env(baseline, DELIVERY, {"gamma": 0.9}) == (DELIVERY, {"gamma": 0.9})
    assert episode_env(baseline) == (RENDEZVOUS, {})
    with pytest.raises(ValueError, match=f"stub was trained on {RENDEZVOUS} .* cannot fly {DELIVERY}"):
        episode_env(_agent(RENDEZVOUS), DELIVERY)
    with pytest.raises(ValueError, match="'CableDeliverry-v0' is not a towcable environment"):
        episode_env(baseline, "CableDeliverry-v0")
    assert set(SCENARIO_KWARGS) >= {"turbulence", "randomize_physics", "randomize_target", "randomize_initial_state"}


def test_model_env_reads_the_metadata_and_defaults_to_the_rendezvous():
    assert model_env(None) == (RENDEZVOUS, {})
    assert model_env({"env_id": DELIVERY, "env_kwargs": {"gamma": 0.999}}) == (DELIVERY, {"gamma": 0.999})
    assert model_env({"env_kwargs": None}) == (RENDEZVOUS, {})
    with pytest.raises(ValueError, match="x.zip: towcable.json 'env_kwargs' must be a JSON object"):
        model_env({"env_kwargs": [1]}, "x.zip")


def test_the_delivery_agent_flies_the_delivery_and_is_refused_the_rendezvous(tmp_path):
    path = TRAINED / "sac_delivery.zip"
    agent = load_agent(path)
    assert (agent.env_id, agent.model_sha256) == (DELIVERY, model_sha256(path))
    assert agent.env_kwargs == model_env(agent.metadata)[1]
    result = run_episodes(agent, [1000])  # every evaluation: the agent's own env by default
    assert result.env_id == DELIVERY and result.env_kwargs == agent.env_kwargs
    with pytest.raises(ValueError, match=f"trained on {DELIVERY} .*cannot fly {RENDEZVOUS}"):
        run_episodes(agent, [1000], env_id=RENDEZVOUS)
    with pytest.raises(ValueError, match=f"trained on {DELIVERY} .*cannot fly {RENDEZVOUS}"):
        compare([("delivery", agent)], seeds=[1000], output_dir=tmp_path, progress=False, plots=False)
    assert not list(tmp_path.iterdir())  # refused before any episode or file

    rendezvous = load_agent(TRAINED / "sac.zip")  # and the other way round
    with pytest.raises(ValueError, match=f"SAC was trained on {RENDEZVOUS} .*cannot fly {DELIVERY}"):
        run_episodes(rendezvous, [1000], env_id=DELIVERY)
