"""Is an off-policy learner's critic right about the policy it trained? Its values against the returns flown.

An actor follows its critic's action-gradient, so it can leave a good start only where the critic
ranks actions wrongly. This check flies two policies of one run, the pretrained start and the
trained model, on the same fresh episodes, and asks the trained model's critic about the states
each visited:

- ``value_mean`` against ``return_mean``: the critic's value of the actions flown against the
  discounted return that followed them (Monte Carlo, the run's own discount). A critic much
  above the returns of a policy that fails is optimistic about it.
- ``prefers_model_share`` and ``value_gap_mean``: how often, and by how much, the critic values the
  trained actor's action above the start's at the same state.

The critic's value is SAC's minimum over its heads (what its targets use) or TQC's mean over every
quantile. Episodes are seeded from :data:`DIAGNOSTIC_SEED` on, apart from training, evaluation,
test and demonstration seeds::

    python -m agents.critic_calibration RUN_DIR     # RUN_DIR/model.zip against RUN_DIR/pretrained_model.zip
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from agents.rlpd import discounted_returns

__all__ = ["DIAGNOSTIC_SEED", "critic_value", "critic_calibration", "main"]

#: The first episode seed of the check: no training, evaluation (5000..), test (1000-4199) or
#: demonstration (100000 x (1 + training seed) ..) seed.
DIAGNOSTIC_SEED = 7_000_000


def critic_value(model, observations, actions) -> np.ndarray:
    """The critic's value of each (observation, action) row: SAC's minimum over its heads, TQC's mean quantile."""
    import torch as th

    with th.no_grad():
        values = model.critic(th.as_tensor(observations, dtype=th.float32), th.as_tensor(actions, dtype=th.float32))
        if isinstance(values, (tuple, list)):
            return th.min(th.cat(values, dim=1), dim=1).values.numpy()
        return values.mean(dim=(1, 2)).numpy()


def _actions(model, observations) -> np.ndarray:
    return model.predict(observations, deterministic=True)[0]


def critic_calibration(model, reference, *, episodes: int = 20, env_id: str, env_kwargs: dict | None = None,
                       history_length: int | None = None, seed: int = DIAGNOSTIC_SEED) -> dict:
    """``model``'s critic (an SB3 SAC or TQC model) on the states of ``episodes`` episodes flown by ``reference``
    (its start, say) and by ``model``: per flier, ``success_rate``, ``value_mean`` and ``return_mean`` (the
    critic's value of the actions flown and the discounted return that followed, averaged over the steps),
    ``prefers_model_share`` and ``value_gap_mean`` (model's action against reference's, at those states)."""
    from agents.demonstrations import collect

    if not hasattr(model, "critic"):
        raise ValueError(f"model must be an off-policy SB3 model with a critic (SAC, TQC), got {type(model).__name__}")
    report = {}
    for name, flier in (("reference", reference), ("model", model)):
        transitions = []
        _, _, stats = collect(None, episodes, seed, env_kwargs, learner=flier, env_id=env_id,
                              history_length=history_length, transitions=transitions, label=False)
        observations, flown, rewards, _, _, episode_seeds = transitions[0]
        gap = (critic_value(model, observations, _actions(model, observations))
               - critic_value(model, observations, _actions(reference, observations)))
        report[name] = {"episodes": episodes, "success_rate": stats["success_rate"],
                        "value_mean": float(critic_value(model, observations, flown).mean()),
                        "return_mean": float(discounted_returns(rewards, episode_seeds, model.gamma).mean()),
                        "prefers_model_share": float(np.mean(gap > 0)), "value_gap_mean": float(gap.mean())}
    return report


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(prog="python -m agents.critic_calibration", description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", type=Path, help="a towcable train run: model.zip, pretrained_model.zip, run.json")
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args(argv)
    from agents.loading import algorithm_class

    record = json.loads((args.run_dir / "run.json").read_text())
    models = {name: algorithm_class(record["algo"]).load(args.run_dir / f"{name}.zip", device="cpu")
              for name in ("model", "pretrained_model")}
    report = critic_calibration(models["model"], models["pretrained_model"], episodes=args.episodes,
                                env_id=record["env_id"], env_kwargs=record["env_kwargs"],
                                history_length=record["observation_history"])
    for name, row in report.items():
        print(f"{name:9s} flies: success {100 * row['success_rate']:.0f} %; the critic's value of its actions "
              f"{row['value_mean']:.2f} against the return that followed {row['return_mean']:.2f}; it values the "
              f"model's action above the start's at {100 * row['prefers_model_share']:.0f} % of these states "
              f"(by {row['value_gap_mean']:+.3f} on average)")
    return report


if __name__ == "__main__":
    main()
