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

import numpy as np
import torch as th
import torch.nn.functional as F
from stable_baselines3 import SAC
from stable_baselines3.common.utils import polyak_update

from agents.rlpd import RLPDPolicy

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


class IBRLSAC(SAC):
    """SB3's SAC whose critic targets bootstrap from IBRL's better proposal at the next state (the target critics
    choose between the imitation actor's action and the actor's sample); the actor's and the entropy
    coefficient's losses are SAC's. Acting is :class:`IBRLPolicy`'s. Logs ``train/actor_proposal_share``,
    the share of bootstrapped next actions that were the RL actor's."""

    policy_aliases = {"MlpPolicy": IBRLPolicy}

    def _setup_model(self) -> None:
        super()._setup_model()
        if not isinstance(self.policy, IBRLPolicy):
            raise ValueError(f"IBRLSAC needs an IBRLPolicy ('MlpPolicy'), got {type(self.policy).__name__}")

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        if not bool(self.policy.imitation_frozen):
            return super().train(gradient_steps, batch_size)
        # SB3's SAC.train (stable-baselines3 2.x) with the bootstrap proposal in the target.
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers += [self.ent_coef_optimizer]
        self._update_learning_rate(optimizers)
        ent_coefs, actor_losses, critic_losses, actor_shares = [], [], [], []
        for gradient_step in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            if self.use_sde:
                self.actor.reset_noise()
            actions_pi, log_prob = self.actor.action_log_prob(replay_data.observations)
            log_prob = log_prob.reshape(-1, 1)
            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                ent_coef = th.exp(self.log_ent_coef.detach())
                ent_coef_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()
            else:
                ent_coef = self.ent_coef_tensor
            ent_coefs.append(ent_coef.item())

            with th.no_grad():
                next_actions, next_log_prob = self.actor.action_log_prob(replay_data.next_observations)
                _, actor_wins, next_q_values = self.policy.better_proposal(
                    replay_data.next_observations, next_actions, critic=self.critic_target)
                next_q_values = next_q_values - actor_wins * ent_coef * next_log_prob.reshape(-1, 1)
                target_q_values = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values
                actor_shares.append(actor_wins.float().mean().item())

            current_q_values = self.critic(replay_data.observations, replay_data.actions)
            critic_loss = 0.5 * sum(F.mse_loss(current_q, target_q_values) for current_q in current_q_values)
            critic_losses.append(critic_loss.item())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            q_values_pi = th.cat(self.critic(replay_data.observations, actions_pi), dim=1)
            min_qf_pi, _ = th.min(q_values_pi, dim=1, keepdim=True)
            actor_loss = (ent_coef * log_prob - min_qf_pi).mean()
            actor_losses.append(actor_loss.item())
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()

            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", np.mean(ent_coefs))
        self.logger.record("train/actor_loss", np.mean(actor_losses))
        self.logger.record("train/critic_loss", np.mean(critic_losses))
        self.logger.record("train/actor_proposal_share", np.mean(actor_shares))
