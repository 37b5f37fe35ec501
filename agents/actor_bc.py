"""Off-policy fine-tuning whose actor stays near the expert: TD3+BC's behaviour-cloning term on SAC's actor.

Fujimoto and Gu, "A Minimalist Approach to Offline Reinforcement Learning" (TD3+BC, NeurIPS 2021,
arXiv:2106.06860): the actor maximizes ``lambda * Q(s, pi(s)) - (pi(s) - a)^2`` over the data's pairs
``(s, a)``, with ``lambda = alpha / mean |Q(s, pi(s))|`` (the mean over the batch, held constant in the
gradient) and ``alpha = 2.5``. The squared distance keeps the actor where the critic has data; the
normalization makes ``alpha`` independent of the rewards' scale. Where SAC fine-tuned from a clone
collapses here (the actor follows its critic's gradient away from the clone's actions and the
success falls to 0 within 25k steps of its release: docs/agents.md), the term is a trust region
around the expert that the critic's gradient must outweigh.

Here the actor's loss is SAC's (:class:`agents.rlpd.RLPDSAC`) plus
``actor_bc_weight * mean |Q(s, pi(s))| * mean (pi_det(s') - a_expert(s'))^2``: dividing TD3+BC's
objective by ``lambda`` gives SAC's ``-Q`` term and a squared distance weighted by ``mean |Q| / alpha``,
so ``actor_bc_weight = 1 / alpha`` (0.4: the paper's ``alpha``). ``pi_det`` is the actor's
deterministic action (its squashed mean), ``s'`` are states drawn from the set the clone was fitted on
(every round's labelled states of the DAgger pretraining, :func:`agents.demonstrations.pretrain`) and
``a_expert`` the expert's actions there (not the actions flown: in DAgger's rounds those were the
learner's own). The term lasts through fine-tuning, as TD3+BC's does offline.

``towcable train`` uses it when a SAC file's ``towcable:`` section sets ``actor_bc_weight`` above 0 (with
demonstrations and ``demonstration_fraction``: the buffer holds the labelled states); a saved model
loads as SB3's ``SAC``.
"""
from __future__ import annotations

import math

import torch as th
import torch.nn.functional as F

from agents.rlpd import DemonstrationReplayBuffer, RLPDSAC

__all__ = ["BehaviourClonedSAC"]


class BehaviourClonedSAC(RLPDSAC):
    """SAC (:class:`agents.rlpd.RLPDSAC`) with TD3+BC's behaviour-cloning term on its actor's loss:
    ``actor_bc_weight`` (``1 / alpha`` of TD3+BC; its ``alpha = 2.5`` is 0.4) times ``mean |Q(s, pi(s))|`` of the
    batch (no gradient) times the mean squared distance of the actor's deterministic action from the expert's, on
    as many expert-labelled states as the batch has rows. Needs a :class:`agents.rlpd.DemonstrationReplayBuffer`
    holding expert labels (:meth:`~agents.rlpd.DemonstrationReplayBuffer.add_expert_labels`) before it trains.
    Logs ``train/actor_bc_distance`` (the mean squared distance) and ``train/actor_bc_penalty`` (the term)."""

    required_replay_buffer = DemonstrationReplayBuffer
    required_replay_buffer_holds = "the expert's labels"

    def __init__(self, *args, actor_bc_weight: float = 0.4, **kwargs):
        if isinstance(actor_bc_weight, bool) or not isinstance(actor_bc_weight, (int, float)) or not (
                math.isfinite(actor_bc_weight) and actor_bc_weight > 0):
            raise ValueError(f"actor_bc_weight must be a number > 0, got {actor_bc_weight!r}")
        self.actor_bc_weight = float(actor_bc_weight)
        super().__init__(*args, **kwargs)

    def actor_penalty(self, replay_data, actor_q_values: th.Tensor) -> th.Tensor:
        observations, expert_actions = self.replay_buffer.sample_expert_labels(len(replay_data.observations))
        distance = F.mse_loss(self.actor(observations, deterministic=True), expert_actions)
        scale = actor_q_values.abs().mean().detach()
        penalty = self.actor_bc_weight * scale * distance
        self.update_metrics.setdefault("actor_bc_distance", []).append(distance.item())
        self.update_metrics.setdefault("actor_bc_penalty", []).append(penalty.item())
        return penalty
