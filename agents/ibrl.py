"""Off-policy fine-tuning that keeps its imitation policy acting: IBRL.

Hu, Mirchandani and Sadigh, "Imitation Bootstrapped Reinforcement Learning" (IBRL, RSS 2024,
arXiv:2311.02198): the policy pretrained by imitation is frozen and kept beside the RL actor.
At every decision both propose an action and the one the critic values more is taken (the
*actor proposal*); the critic's TD target bootstraps from the better of the two proposals at the
next state too (the *bootstrap proposal*). The RL actor learns by its usual loss, but it acts only
where the critic prefers it, so a drifting actor cannot drag the behaviour (and the data) below
the imitation policy's while the critic is right about the imitation policy's actions.

Here the RL algorithm is SAC (the paper uses TD3; DPPO's IBRL for Gaussian policies likewise keeps
a SAC-style actor): :class:`IBRLPolicy` is SB3's ``SACPolicy`` (as :class:`agents.rlpd.RLPDPolicy`) with a frozen ``imitation_actor``
(saved and loaded with the policy's weights) and the proposal in ``_predict``, so rollouts,
evaluations and the loaded policy all act by it; :class:`IBRLSAC` is SB3's ``SAC`` with the
bootstrap proposal in its update. The proposals are compared on the critics' minimum, without the
entropy bonus (it is the RL actor's alone); the entropy bonus is added to a target only where the
RL actor's action is the one bootstrapped from. Before :meth:`IBRLPolicy.freeze_imitation` is
called the policy is plain SAC's (the demonstrations fit its actor).

``towcable train`` uses it when a SAC file's ``towcable:`` section sets ``imitation_bootstrap: true``
(with demonstrations); a saved model loads as SB3's ``SAC`` (its policy class is this one).
"""
from __future__ import annotations

import torch as th

from agents.rlpd import RLPDPolicy, RLPDSAC

__all__ = ["IBRLPolicy", "IBRLSAC"]


class IBRLPolicy(RLPDPolicy):
    """SAC's policy (:class:`agents.rlpd.RLPDPolicy`: RLPD's LayerNorm critics with ``critic_layer_norm``) with a
    frozen imitation actor beside its actor: once :meth:`freeze_imitation` has copied the
    actor into it, every action is the imitation actor's deterministic one or the actor's, whichever the
    critics' minimum values more (IBRL's actor proposal)."""

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        self.imitation_actor = self.make_actor()  # not in any optimizer: only freeze_imitation writes it
        self.imitation_actor.requires_grad_(False)
        self.register_buffer("imitation_frozen", th.zeros((), dtype=th.bool))  # saved with the weights

    def freeze_imitation(self) -> None:
        """Copies the actor (the imitation policy, once pretrained) into the frozen imitation actor and turns the
        proposal on."""
        self.imitation_actor.load_state_dict(self.actor.state_dict())
        self.imitation_actor.requires_grad_(False)
        self.imitation_frozen.fill_(True)

    def better_proposal(self, observation: th.Tensor, actor_action: th.Tensor, critic=None):
        """The imitation actor's action or ``actor_action``, per row, whichever ``critic`` (default: the critic)
        values more on the minimum of its heads; also the mask of rows where the actor's won and that
        minimum Q of the chosen action."""
        critic = self.critic if critic is None else critic
        imitation_action = self.imitation_actor(observation, deterministic=True)
        q_imitation = th.min(th.cat(critic(observation, imitation_action), dim=1), dim=1, keepdim=True).values
        q_actor = th.min(th.cat(critic(observation, actor_action), dim=1), dim=1, keepdim=True).values
        actor_wins = q_actor > q_imitation
        return th.where(actor_wins, actor_action, imitation_action), actor_wins, th.maximum(q_actor, q_imitation)

    def _predict(self, observation: th.Tensor, deterministic: bool = False) -> th.Tensor:
        action = self.actor(observation, deterministic)
        if not bool(self.imitation_frozen):
            return action
        return self.better_proposal(observation, action)[0]


class IBRLSAC(RLPDSAC):
    """SB3's SAC (:class:`agents.rlpd.RLPDSAC`'s update) whose critic targets bootstrap from IBRL's better proposal
    at the next state (the target critics choose between the imitation actor's action and the actor's sample);
    the actor's and the entropy coefficient's losses are SAC's. Acting is :class:`IBRLPolicy`'s. Logs
    ``train/actor_proposal_share``, the share of bootstrapped next actions that were the RL actor's."""

    policy_aliases = {"MlpPolicy": IBRLPolicy}

    def _setup_model(self) -> None:
        super()._setup_model()
        if not isinstance(self.policy, IBRLPolicy):
            raise ValueError(f"IBRLSAC needs an IBRLPolicy ('MlpPolicy'), got {type(self.policy).__name__}")

    def bootstrap_values(self, next_observations: th.Tensor, ent_coef: th.Tensor) -> th.Tensor:
        """SAC's soft value before the imitation actor is frozen; then the target critics' value of the better
        proposal, with the entropy term only where it is the RL actor's sample."""
        if not bool(self.policy.imitation_frozen):
            return super().bootstrap_values(next_observations, ent_coef)
        next_actions, next_log_prob = self.actor.action_log_prob(next_observations)
        _, actor_wins, next_q_values = self.policy.better_proposal(next_observations, next_actions,
                                                                    critic=self.critic_target)
        self.update_metrics.setdefault("actor_proposal_share", []).append(actor_wins.float().mean().item())
        return next_q_values - actor_wins * ent_coef * next_log_prob.reshape(-1, 1)
