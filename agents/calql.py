"""Off-policy fine-tuning whose critic may not overvalue the actions its data never took: Cal-QL.

Nakamoto, Zhai, Singh, Sobol Mark, Ma, Finn, Kumar and Levine, "Cal-QL: Calibrated Offline RL
Pre-Training for Efficient Online Fine-Tuning" (NeurIPS 2023, arXiv:2303.05479). CQL (Kumar et al.
2020) adds to the critics' loss a penalty that pushes their values down at actions drawn from the
policy and from the uniform distribution, and up at the actions of the data:
``weight * mean(logsumexp_a Q(s, a) - Q(s, a_data))``. Cal-QL *calibrates* it: at the policy's
actions the value pushed down is ``max(Q(s, a), V_ref(s))``, where ``V_ref`` is the discounted
Monte-Carlo return that followed ``s`` in the data, so that the critic is pushed below what the
actor proposes only as far as the behaviour that was flown, never below it. The paper's reading is
that the unlearning at the start of online fine-tuning comes from an over-pessimistic critic and
the collapse of plain fine-tuning from an over-optimistic one; its measure here
(:mod:`agents.critic_calibration`) found the second: a SAC critic that valued its failing policy's
actions at 30 where they returned 10.

Here it is the critics' loss of :class:`agents.rlpd.RLPDSAC` (SAC, optionally RLPD's LayerNorm
critics) on the batches of :class:`CalibratedReplayBuffer`: RLPD's buffer that also holds each row's
return-to-go, the demonstrations' from their complete episodes and the online rows' from the
moment their episode ends (until then, and in an episode cut short by a time limit, it is unknown,
``-inf``, and that row's penalty is CQL's, uncalibrated). The penalty follows the paper's code
(its importance-sampled ``CQL(H)``: ``calql_actions`` uniform actions and as many of the policy's,
each less its log-density, the policy's raised to the return-to-go first). Cal-QL keeps the penalty
through online fine-tuning, as here.

``towcable train`` uses it when a SAC file's ``towcable:`` section sets ``calql_weight`` above 0
(with demonstrations and ``demonstration_fraction``); a saved model loads as SB3's ``SAC``.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import torch as th

from agents.rlpd import DemonstrationReplayBuffer, RLPDSAC, discounted_returns

__all__ = ["CalibratedSamples", "CalibratedReplayBuffer", "CalQLSAC"]


class CalibratedSamples(NamedTuple):
    """SB3's ``ReplayBufferSamples`` with each row's discounted return-to-go (``-inf``: unknown)."""

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    discounts: th.Tensor | None
    returns_to_go: th.Tensor


class CalibratedReplayBuffer(DemonstrationReplayBuffer):
    """:class:`agents.rlpd.DemonstrationReplayBuffer` whose batches are :class:`CalibratedSamples`: every row with
    its Monte-Carlo return-to-go under the buffer's ``gamma`` (Cal-QL's reference value)."""

    samples_type = CalibratedSamples

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.returns_to_go = np.full((self.buffer_size, self.n_envs), -np.inf, dtype=np.float32)
        self.open_rows: list[list[int]] = [[] for _ in range(self.n_envs)]  # each env's rows of its running episode

    def add(self, obs, next_obs, action, reward, done, infos) -> None:
        row = self.pos
        super().add(obs, next_obs, action, reward, done, infos)
        self.returns_to_go[row] = -np.inf  # the row's former episode, if the buffer wrapped, is gone
        for env in range(self.n_envs):
            rows = self.open_rows[env]
            rows.append(row)
            del rows[:-self.buffer_size]  # an episode longer than the buffer keeps the rows it still holds
            if done[env]:
                if not infos[env].get("TimeLimit.truncated", False):  # cut short, its return is not known
                    self.returns_to_go[rows, env] = discounted_returns(self.rewards[rows, env], np.zeros(len(rows)),
                                                                       self.gamma)
                self.open_rows[env] = []

    def add_demonstrations(self, observations, actions, rewards, next_observations, dones, episodes) -> None:
        super().add_demonstrations(observations, actions, rewards, next_observations, dones, episodes)
        rewards, dones, episodes = np.asarray(rewards, dtype=np.float64), np.asarray(dones, bool), np.asarray(episodes)
        references = discounted_returns(rewards, episodes, self.gamma)
        for episode in np.unique(episodes):
            rows = np.flatnonzero(episodes == episode)
            if not dones[rows[-1]]:  # an episode cut short: its return is not known
                references[rows] = -np.inf
        self.demonstrations = (*self.demonstrations, references.astype(np.float32).reshape(-1, 1))

    def _get_samples(self, batch_inds: np.ndarray, env=None) -> CalibratedSamples:
        # SB3's n-step sampler draws each row's env index with np.random as its first draw; it is replayed from the
        # same state to read those rows' returns-to-go (tests/test_calql.py checks the rows match).
        state = np.random.get_state()
        samples = super()._get_samples(batch_inds, env)
        after = np.random.get_state()
        np.random.set_state(state)
        env_indices = np.random.randint(0, self.n_envs, size=batch_inds.shape)
        np.random.set_state(after)
        references = self.to_torch(self.returns_to_go[batch_inds, env_indices].reshape(-1, 1))
        return CalibratedSamples(*samples, returns_to_go=references)


class CalQLSAC(RLPDSAC):
    """SAC (:class:`agents.rlpd.RLPDSAC`) with Cal-QL's calibrated conservative penalty on its critics' loss:
    ``calql_weight`` (the paper's ``cql_min_q_weight``; its runs use 1 to 5) times, per
    critic, ``mean(logsumexp([Q(s, u) - log p_u, max(Q(s, a_pi), G) - log pi(a_pi|s)]) - Q(s, a))`` over
    ``calql_actions`` uniform actions ``u`` and as many policy samples ``a_pi`` per state, ``G`` the row's
    return-to-go. Needs a :class:`CalibratedReplayBuffer`. Logs ``train/calql_gap`` (the penalty over the weight,
    averaged over the critics) and ``train/calql_bound_share`` (the share of policy samples valued below their
    return-to-go, where the calibration acted)."""

    required_replay_buffer = CalibratedReplayBuffer
    required_replay_buffer_holds = "the rows' returns-to-go"

    def __init__(self, *args, calql_weight: float = 1.0, calql_actions: int = 4, **kwargs):
        if isinstance(calql_weight, bool) or not isinstance(calql_weight, (int, float)) or not (
                math.isfinite(calql_weight) and calql_weight > 0):
            raise ValueError(f"calql_weight must be a number > 0, got {calql_weight!r}")
        if isinstance(calql_actions, bool) or not isinstance(calql_actions, int) or calql_actions < 1:
            raise ValueError(f"calql_actions must be an integer >= 1, got {calql_actions!r}")
        self.calql_weight, self.calql_actions = float(calql_weight), calql_actions
        super().__init__(*args, **kwargs)

    def critic_penalty(self, replay_data: CalibratedSamples, current_q_values: tuple) -> th.Tensor:
        observations = replay_data.observations
        batch, samples = observations.shape[0], self.calql_actions
        repeated = observations.repeat(samples, 1)  # sample-major: row k * batch + i is state i
        action_dim = replay_data.actions.shape[1]
        with th.no_grad():
            policy_actions, policy_log_prob = self.actor.action_log_prob(repeated)
        uniform_actions = th.empty(batch * samples, action_dim, device=observations.device).uniform_(-1.0, 1.0)
        uniform_log_density = action_dim * math.log(0.5)
        bound = replay_data.returns_to_go.reshape(1, batch)
        gaps, bounded = [], []
        for q_uniform, q_policy, q_data in zip(self.critic(repeated, uniform_actions),
                                               self.critic(repeated, policy_actions), current_q_values):
            q_policy = q_policy.reshape(samples, batch)
            bounded.append((q_policy < bound).float().mean().item())
            q_policy = th.maximum(q_policy, bound) - policy_log_prob.reshape(samples, batch)
            q_uniform = q_uniform.reshape(samples, batch) - uniform_log_density
            out_of_data = th.logsumexp(th.cat([q_uniform, q_policy]), dim=0)
            gaps.append((out_of_data - q_data.reshape(batch)).mean())
        gap = sum(gaps)
        self.update_metrics.setdefault("calql_gap", []).append(gap.item() / len(gaps))
        self.update_metrics.setdefault("calql_bound_share", []).append(float(np.mean(bounded)))
        return self.calql_weight * gap
