"""Off-policy fine-tuning from demonstrations that does not forget them: RLPD's symmetric sampling.

Ball, Smith, Kostrikov and Levine, "Efficient Online Reinforcement Learning with Offline Data"
(RLPD, ICML 2023): an off-policy learner fine-tuned online forgets what its prior data taught it
when that data drowns in its own early, poor transitions. RLPD samples every batch half from the
prior data and half from the online buffer ("symmetric sampling"), and that keeps the
critic anchored on the good behaviour; with a high update-to-data ratio (SB3's
``gradient_steps``) it learns fast. The paper's second ingredient is a LayerNorm after every hidden
layer of the critics: it bounds how far a critic extrapolates to actions its data never took, which
is how an actor that follows the critic's gradient leaves the data and the values blow up (RLPD's
section 3.2). Here the prior data are the transitions flown while the
policy was pretrained (:mod:`agents.demonstrations`: the expert's, then the learner's under
DAgger), rewards as the env paid them.

:class:`DemonstrationReplayBuffer` is SB3's n-step replay buffer with that sampling; ``towcable
train`` uses it for SAC when a file's ``towcable:`` section sets ``demonstration_fraction``.
:class:`RLPDPolicy` is SB3's ``SACPolicy`` with ``critic_layer_norm`` (the critics of
:class:`LayerNormCritic`); ``towcable train`` builds it when the section sets
``critic_layer_norm: true``, and a saved model loads as SB3's ``SAC``.
"""
from __future__ import annotations

import numpy as np
import torch as th
import torch.nn.functional as F
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import NStepReplayBuffer
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.sac.policies import SACPolicy
from torch import nn

__all__ = ["DemonstrationReplayBuffer", "prior_data", "discounted_returns", "LayerNormCritic", "RLPDPolicy",
           "RLPDSAC"]


class LayerNormCritic(ContinuousCritic):
    """SB3's continuous critic (``n_critics`` Q-networks) with a LayerNorm after every hidden linear layer, before
    its activation, as RLPD's critics (SB3's ``create_mlp(post_linear_modules=...)``)."""

    def __init__(self, observation_space, action_space, net_arch: list[int], features_extractor, features_dim: int,
                 activation_fn: type[nn.Module] = nn.ReLU, normalize_images: bool = True, n_critics: int = 2,
                 share_features_extractor: bool = True):
        super().__init__(observation_space, action_space, net_arch, features_extractor, features_dim,
                         activation_fn=activation_fn, normalize_images=normalize_images, n_critics=n_critics,
                         share_features_extractor=share_features_extractor)
        inputs = features_dim + get_action_dim(self.action_space)
        for index in range(n_critics):
            q_net = nn.Sequential(*create_mlp(inputs, 1, net_arch, activation_fn, post_linear_modules=[nn.LayerNorm]))
            self.add_module(f"qf{index}", q_net)  # replaces the plain network of that name
            self.q_networks[index] = q_net


class RLPDPolicy(SACPolicy):
    """SB3's ``SACPolicy``; with ``critic_layer_norm`` its critics (and their targets) are :class:`LayerNormCritic`.
    The actor is SAC's either way."""

    def __init__(self, *args, critic_layer_norm: bool = False, **kwargs):
        if not isinstance(critic_layer_norm, bool):
            raise ValueError(f"critic_layer_norm must be true or false, got {critic_layer_norm!r}")
        self.critic_layer_norm = critic_layer_norm
        super().__init__(*args, **kwargs)

    def make_critic(self, features_extractor=None) -> ContinuousCritic:
        if not self.critic_layer_norm:
            return super().make_critic(features_extractor)
        critic_kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return LayerNormCritic(**critic_kwargs).to(self.device)

    def _get_constructor_parameters(self) -> dict:
        return {**super()._get_constructor_parameters(), "critic_layer_norm": self.critic_layer_norm}


class RLPDSAC(SAC):
    """SB3's SAC whose ``MlpPolicy`` is :class:`RLPDPolicy` (so that ``policy_kwargs`` may set
    ``critic_layer_norm``). Its update is SAC's, written with hooks that the fine-tuning methods built on it
    override: :meth:`bootstrap_values` (the soft value of the next state in the critics' target; IBRL's
    bootstrap proposal, :mod:`agents.ibrl`), :meth:`critic_penalty` (a term added to the critics' loss;
    Cal-QL's, :mod:`agents.calql`) and :meth:`actor_penalty` (a term added to the actor's loss; TD3+BC's
    behaviour cloning, :mod:`agents.actor_bc`). Each may add a number to ``update_metrics``, logged as
    ``train/<name>``."""

    policy_aliases = {"MlpPolicy": RLPDPolicy}
    #: The replay buffer a subclass's hooks read (None: any), and what they read of it (for the error).
    required_replay_buffer: type | None = None
    required_replay_buffer_holds: str = ""

    def _setup_model(self) -> None:
        super()._setup_model()
        required = self.required_replay_buffer
        if required is not None and not isinstance(self.replay_buffer, required):
            raise ValueError(f"{type(self).__name__} needs replay_buffer_class={required.__module__}."
                             f"{required.__qualname__} ({self.required_replay_buffer_holds}), got "
                             f"{type(self.replay_buffer).__name__}")

    def bootstrap_values(self, next_observations: th.Tensor, ent_coef: th.Tensor) -> th.Tensor:
        """SAC's soft value of ``next_observations``: the target critics' minimum at the actor's sample, less the
        entropy coefficient times its log-probability; one column."""
        next_actions, next_log_prob = self.actor.action_log_prob(next_observations)
        next_q_values = th.min(th.cat(self.critic_target(next_observations, next_actions), dim=1), dim=1,
                               keepdim=True).values
        return next_q_values - ent_coef * next_log_prob.reshape(-1, 1)

    def critic_penalty(self, replay_data, current_q_values: tuple) -> th.Tensor | None:
        """A term added to the critics' loss (``None``: SAC's loss alone); ``current_q_values`` are the critics'
        values of the batch's actions, one tensor per critic."""
        return None

    def actor_penalty(self, replay_data, actor_q_values: th.Tensor) -> th.Tensor | None:
        """A term added to the actor's loss (``None``: SAC's loss alone); ``actor_q_values`` are the critics'
        minimum at the actor's sampled actions on the batch's states, one column."""
        return None

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        # SB3's SAC.train (stable-baselines3 2.9), the target's next-state value and the critics' loss through
        # the hooks.
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers += [self.ent_coef_optimizer]
        self._update_learning_rate(optimizers)
        ent_coef_losses, ent_coefs, actor_losses, critic_losses = [], [], [], []
        self.update_metrics: dict[str, list[float]] = {}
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
                ent_coef_losses.append(ent_coef_loss.item())
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()
            else:
                ent_coef = self.ent_coef_tensor
            ent_coefs.append(ent_coef.item())

            with th.no_grad():
                next_q_values = self.bootstrap_values(replay_data.next_observations, ent_coef)
                target_q_values = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values
            current_q_values = self.critic(replay_data.observations, replay_data.actions)
            critic_loss = 0.5 * sum(F.mse_loss(current_q, target_q_values) for current_q in current_q_values)
            penalty = self.critic_penalty(replay_data, current_q_values)
            if penalty is not None:
                critic_loss = critic_loss + penalty
            critic_losses.append(critic_loss.item())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            q_values_pi = th.cat(self.critic(replay_data.observations, actions_pi), dim=1)
            min_qf_pi, _ = th.min(q_values_pi, dim=1, keepdim=True)
            actor_loss = (ent_coef * log_prob - min_qf_pi).mean()
            penalty = self.actor_penalty(replay_data, min_qf_pi)
            if penalty is not None:
                actor_loss = actor_loss + penalty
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
        if ent_coef_losses:
            self.logger.record("train/ent_coef_loss", np.mean(ent_coef_losses))
        for name, values in self.update_metrics.items():
            self.logger.record(f"train/{name}", np.mean(values))


def prior_data(transitions) -> tuple:
    """One set of transitions from several (each ``agents.demonstrations.collect``'s, in order): the arrays
    concatenated, the episodes numbered apart (the same seeds flown in two rounds are two episodes)."""
    if not transitions:
        raise ValueError("no demonstrations' transitions to learn from")
    parts = list(zip(*transitions))
    offsets = np.cumsum([0] + [int(np.max(seeds)) + 1 for seeds in parts[5][:-1]])
    episodes = np.concatenate([seeds + offset for seeds, offset in zip(parts[5], offsets)])
    return (*(np.concatenate(part) for part in parts[:5]), episodes)


def discounted_returns(rewards, episodes, gamma: float) -> np.ndarray:
    """Each step's discounted return to the end of its episode; ``episodes`` names each row's episode, rows in
    time order within each (the order :func:`agents.demonstrations.collect` gives, episodes interleaved). Cal-QL's
    reference values (:mod:`agents.calql`) and the critics' calibration (:mod:`agents.critic_calibration`)."""
    rewards, episodes = np.asarray(rewards, dtype=np.float64), np.asarray(episodes)
    returns = np.zeros(len(rewards))
    for episode in np.unique(episodes):
        following = 0.0
        for row in np.flatnonzero(episodes == episode)[::-1]:
            following = rewards[row] + gamma * following
            returns[row] = following
    return returns


class DemonstrationReplayBuffer(NStepReplayBuffer):
    """SB3's n-step replay buffer (``n_steps`` 1: one-step); ``demonstration_fraction`` of every sampled batch comes
    from the transitions given to :meth:`add_demonstrations` (uniformly, with their own n-step returns), the rest
    from the online buffer (all of a batch from the demonstrations while that is empty)."""

    samples_type = ReplayBufferSamples  # a batch's fields, in order; the demonstrations hold one array per field

    def __init__(self, *args, demonstration_fraction: float = 0.5, n_steps: int = 1, gamma: float = 0.99, **kwargs):
        super().__init__(*args, n_steps=n_steps, gamma=gamma, **kwargs)
        fraction = demonstration_fraction
        if isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not 0.0 <= fraction <= 1.0:
            raise ValueError(f"demonstration_fraction must be a number from 0 to 1, got {fraction!r}")
        self.demonstration_fraction = float(fraction)
        self.demonstrations: tuple | None = None
        self.expert_labels: tuple | None = None  # (observations, the expert's actions): what the clone was fitted on

    def add_demonstrations(self, observations, actions, rewards, next_observations, dones, episodes) -> None:
        """The prior transitions, one row each, in each episode's order: ``dones`` true at the step that ended the
        episode, ``episodes`` an id per row. Their n-step returns are formed within each episode, as
        ``NStepReplayBuffer`` forms the online ones."""
        observations, actions = np.asarray(observations, dtype=np.float32), np.asarray(actions, dtype=np.float32)
        next_observations = np.asarray(next_observations, dtype=np.float32)
        rewards, dones = np.asarray(rewards, dtype=np.float64), np.asarray(dones, dtype=bool)
        episodes = np.asarray(episodes)
        n = len(observations)
        if n == 0 or any(len(a) != n for a in (actions, rewards, next_observations, dones, episodes)):
            raise ValueError("demonstrations must be non-empty arrays of one length, got "
                             f"{[len(a) for a in (observations, actions, rewards, next_observations, dones, episodes)]}")
        if observations.shape[1:] != self.obs_shape or actions.shape[1:] != (self.action_dim,):
            raise ValueError(f"demonstrations' observations and actions must have shapes (n, *{self.obs_shape}) and "
                             f"(n, {self.action_dim}), got {observations.shape} and {actions.shape}")
        returns, last = np.zeros(n), np.zeros(n, dtype=np.int64)
        steps = np.zeros(n)
        for episode in np.unique(episodes):
            rows = np.flatnonzero(episodes == episode)  # in the episode's order
            for position, row in enumerate(rows):
                window = rows[position:position + self.n_steps]
                ended = np.flatnonzero(dones[window])
                window = window[:ended[0] + 1] if ended.size else window
                returns[row] = np.sum(rewards[window] * self.gamma ** np.arange(len(window)))
                last[row], steps[row] = window[-1], len(window)
        self.demonstrations = (observations, actions, next_observations[last],
                               dones[last].astype(np.float32).reshape(-1, 1), returns.astype(np.float32).reshape(-1, 1),
                               (self.gamma ** steps).astype(np.float32).reshape(-1, 1))

    def add_expert_labels(self, observations, expert_actions) -> None:
        """The states the demonstrations labelled and the expert's actions there (the set the pretrained policy
        was fitted on, :func:`agents.demonstrations.pretrain`'s ``labelled``): what an actor's behaviour-cloning
        term reads (:mod:`agents.actor_bc`)."""
        observations = np.asarray(observations, dtype=np.float32)
        expert_actions = np.asarray(expert_actions, dtype=np.float32)
        if (len(observations) == 0 or len(observations) != len(expert_actions)
                or observations.shape[1:] != self.obs_shape or expert_actions.shape[1:] != (self.action_dim,)):
            raise ValueError(f"expert labels must be non-empty arrays of shapes (n, *{self.obs_shape}) and "
                             f"(n, {self.action_dim}), got {observations.shape} and {expert_actions.shape}")
        if not (np.isfinite(observations).all() and np.isfinite(expert_actions).all()):
            raise ValueError("expert labels must be finite: an observation or an expert action is NaN or infinite")
        self.expert_labels = (observations, expert_actions)

    def sample_expert_labels(self, batch_size: int) -> tuple[th.Tensor, th.Tensor]:
        """``batch_size`` labelled states drawn uniformly (with replacement) and the expert's actions there."""
        if self.expert_labels is None:
            raise ValueError("no expert labels: add_expert_labels() first")
        index = np.random.randint(0, len(self.expert_labels[0]), size=batch_size)
        return tuple(self.to_torch(a[index]) for a in self.expert_labels)

    def sample(self, batch_size: int, env=None) -> ReplayBufferSamples:
        if self.demonstrations is None or self.demonstration_fraction == 0.0:
            return super().sample(batch_size, env=env)
        online_size = self.buffer_size if self.full else self.pos
        prior = batch_size if online_size == 0 else int(round(batch_size * self.demonstration_fraction))
        index = np.random.randint(0, len(self.demonstrations[0]), size=prior)
        demonstrated = self.samples_type(*(self.to_torch(a[index]) for a in self.demonstrations))
        if prior == batch_size:
            return demonstrated

        online = super().sample(batch_size - prior, env=env)
        if online.discounts is None:  # one-step: the discount is gamma
            online = online._replace(discounts=th.full_like(online.rewards, self.gamma))
        return self.samples_type(*(th.cat([a, b]) for a, b in zip(online, demonstrated)))
