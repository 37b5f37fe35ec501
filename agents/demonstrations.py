"""Demonstrations for plain agents: behaviour cloning and DAgger from a baseline expert.

The tip answers the controls tens of seconds late, so a coordinated 40-s manoeuvre is
hard to find by exploration alone (issue 7's measurements). The field's standard aid
is to start from demonstrations: an *expert* (a baseline policy, by default the tuned
LQR tracker) labels observations with its actions, the learner's own policy network
(an SB3 PPO or SAC model) is fitted to those labels by supervised learning, and
DAgger (Ross, Gordon and Bagnell, 2011) then flies the learner, has the expert
label the states the learner visits, and refits on everything gathered. The first
round flies the expert with Gaussian action noise (DART, Laskey et al., 2017), so
that the data holds the corrections from slightly-off states.

The expert is used in training only. The result is an ordinary SB3 model, observation
in, action out: RL (``model.learn``) goes on from it, and at run time nothing of the
expert remains.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

#: The oracle experts' ending (:class:`baselines.adaptive_mpc.AdaptiveNMPCPolicy`'s ``terminal``).
ORACLE_TERMINALS = {"oracle-nmpc": "hard", "oracle-nmpc-penalty": "penalty"}
#: The experts a policy can be pretrained from: the tuned LQR tracker, NMPC, and the oracle NMPC (privileged:
#: the episode's parameters and the present wind; the learner still sees only its observations) with the hard
#: terminal conditions or the penalty ending (with which the adaptive NMPC landed more in severe air:
#: docs/studies/uncertainty.md).
EXPERTS = ("lqr", "nmpc", *ORACLE_TERMINALS)
#: The tracker's margin above the floors where a file names none (m): the tuned tracker's.
TRACKER_SAFETY_MARGIN = 30.0

__all__ = ["EXPERTS", "ORACLE_TERMINALS", "TRACKER_SAFETY_MARGIN", "DemonstrationConfig", "collect", "deterministic_actions", "fit_policy", "policy_parameters", "pretrain"]


@dataclasses.dataclass(frozen=True)
class DemonstrationConfig:
    """How a model is pretrained from an expert (the ``demonstrations`` section of a YAML).

    ``expert``: ``"nmpc"`` (:class:`baselines.mpc.NMPCPolicy`, of ``touchdown``), ``"oracle-nmpc"``
    (:class:`baselines.adaptive_mpc.OracleNMPCPolicy`, privileged: told each episode's parameters and present
    wind; ``"oracle-nmpc-penalty"`` the same with the penalty ending) or ``"lqr"`` (the LQR tracker,
    :func:`agents.residual.lqr_policy`). ``safety_margin`` (m) raises the expert's altitude and pull-out
    floors: its plans keep that far above them, so that a clone's small errors do not cross them (None: the
    expert's default, 30 m for the tracker, the tuned one, and the NMPCs' own 1 m). The tracker's
    ``terminal_tip_weight``, about the optimum of ``touchdown``:
    ``"fly-through"`` (the paper's, CableRendezvous-v0's) or ``"soft"`` (the delivery's,
    the tip at most 5 m/s over the ground: CableDelivery-v0's; shipped for the default
    ``safety_margin: 1.0`` as ``agents/trained/solution_soft5.npz``, any other margin is
    solved once, in minutes, and cached), with ``terminal_tip_velocity_weight`` on the
    tip's terminal velocity (the tuned soft expert: ``terminal_tip_weight: 1e6``,
    ``terminal_tip_velocity_weight: 1e4``). ``episodes`` per round,
    ``dagger_rounds`` after the first, ``action_noise`` (std of the noise added to the
    expert's actions in the first round), ``epochs``, ``batch_size`` and
    ``learning_rate`` of each fit (Adam, the rate decaying geometrically to
    ``final_learning_rate``: the last, small steps are what make the fit precise
    enough to land within metres), ``log_std`` the exploration the fitted policy
    starts RL with (its Gaussian's log standard deviation, before SAC's squashing);
    ``new_episodes_every_round``: DAgger's rounds fly fresh seeds (true) or the first round's again
    (false: the learner's own states from the same starts, whose optima NMPC has solved and kept once).
    """

    expert: str = "lqr"
    safety_margin: float | None = None
    terminal_tip_weight: float = 1e6
    episodes: int = 200
    dagger_rounds: int = 4
    action_noise: float = 0.1
    epochs: int = 80
    batch_size: int = 1024
    learning_rate: float = 1e-3
    final_learning_rate: float = 2e-5
    log_std: float = -2.5
    touchdown: str = "fly-through"
    terminal_tip_velocity_weight: float = 0.0
    new_episodes_every_round: bool = True

    def __post_init__(self) -> None:
        from baselines.transcription import TOUCHDOWNS

        if self.expert not in EXPERTS:
            raise ValueError(f"demonstrations.expert must be one of {list(EXPERTS)}, got {self.expert!r}")
        if self.touchdown not in TOUCHDOWNS:
            raise ValueError(f"demonstrations.touchdown must be one of {list(TOUCHDOWNS)} (the expert's optimum: "
                             f"the paper's rendezvous or the soft delivery), got {self.touchdown!r}")
        for name in ("episodes", "epochs", "batch_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"demonstrations.{name} must be an integer >= 1, got {value!r}")
        if not isinstance(self.new_episodes_every_round, bool):
            raise ValueError(f"demonstrations.new_episodes_every_round must be true or false, got "
                             f"{self.new_episodes_every_round!r}")
        if isinstance(self.dagger_rounds, bool) or not isinstance(self.dagger_rounds, (int, np.integer)) \
                or self.dagger_rounds < 0:
            raise ValueError(f"demonstrations.dagger_rounds must be an integer >= 0, got {self.dagger_rounds!r}")
        # Each number: (its least value, whether that value itself is refused); None: no bound (log_std).
        bounds = {"safety_margin": (0.0, False), "terminal_tip_weight": (0.0, False), "action_noise": (0.0, False),
                  "learning_rate": (0.0, True), "final_learning_rate": (0.0, True), "log_std": None,
                  "terminal_tip_velocity_weight": (0.0, False)}
        for name, bound in bounds.items():
            value = getattr(self, name)
            if name == "safety_margin" and value is None:  # the expert's own margin
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not np.isfinite(value):
                raise ValueError(f"demonstrations.{name} must be a finite number, got {value!r}")
            if bound is not None and (value <= bound[0] if bound[1] else value < bound[0]):
                raise ValueError(f"demonstrations.{name} must be {'>' if bound[1] else '>='} {bound[0]:g}, "
                                 f"got {value!r}")

    def make_expert(self, control_period: float = 0.1):
        """The expert, acting every ``control_period`` (s, the env's: a receding-horizon expert holds its plan's
        mean control over each period)."""
        margin = {} if self.safety_margin is None else {"safety_margin": float(self.safety_margin)}
        if self.expert == "nmpc":
            from baselines.mpc import NMPCPolicy

            return NMPCPolicy(touchdown=self.touchdown, control_period=control_period, **margin)
        if self.expert in ORACLE_TERMINALS:
            from baselines.adaptive_mpc import OracleNMPCPolicy

            return OracleNMPCPolicy(control_period=control_period, terminal=ORACLE_TERMINALS[self.expert], **margin)
        from agents.residual import lqr_policy

        tracker_margin = TRACKER_SAFETY_MARGIN if self.safety_margin is None else float(self.safety_margin)
        if self.touchdown == "fly-through" and not self.terminal_tip_velocity_weight:
            return lqr_policy(tracker_margin, self.terminal_tip_weight)  # as before the soft delivery
        return lqr_policy(tracker_margin, self.terminal_tip_weight, touchdown=self.touchdown,
                          terminal_tip_velocity_weight=self.terminal_tip_velocity_weight)


def collect(expert, episodes: int, seed: int, env_kwargs: dict | None = None, learner=None,
            action_noise: float = 0.0, batch: int = 256, env_id: str = "CableRendezvous-v0",
            history_length: int | None = None, transitions: list | None = None,
            label: bool = True) -> tuple[np.ndarray, np.ndarray, dict]:
    """Fly ``episodes`` episodes of ``env_id`` (seeds ``seed + i``) and label every observation with
    ``expert``'s action.

    The flying policy is ``learner`` (an SB3 model: ``predict`` on what it observes) or, if None,
    the expert, with ``N(0, action_noise^2)`` added to its actions. The expert is called as SB3
    calls a recurrent policy (``state``, ``episode_start``: a per-episode baseline such as NMPC keeps
    one controller per episode, re-planned from the states the learner flies to) and, privileged
    (``expert.privileged``: the oracle NMPC), told each episode's scenario. With ``history_length``
    the learner observes, and the returned observations are, the history of that many frames
    (:class:`towcable_env.wrappers.HistoryBuffer`, as in training). Returns (observations (k, d),
    expert actions (k, 3), statistics of the flown episodes). ``transitions`` (a list) gets the flown
    transitions appended, ``(observations, actions flown, rewards, next observations, terminated, episode
    seeds)`` arrays of the k steps, the prior data of :mod:`agents.rlpd`. ``label=False`` (with a ``learner``)
    flies without asking the expert (which may then be None): the observations and labels come back empty, the statistics and
    ``transitions`` as they would be (DAgger's last flight, whose labels no fit reads).
    """
    if not label and learner is None:
        raise ValueError("label=False needs a learner to fly: without one the expert flies, and is asked")
    from agents.env_ids import make_vector_env
    from towcable_env.wrappers import HistoryBuffer

    rng = np.random.default_rng(seed)
    observations, labels, successes, misses = [], [], [], []
    privileged = getattr(expert, "privileged", False)
    flown_steps = []
    for first in range(0, episodes, batch):
        n = min(batch, episodes - first)
        env = make_vector_env(env_id, n, **(env_kwargs or {}))
        obs, _ = env.reset(seed=[seed + first + i for i in range(n)])
        history = None
        if history_length is not None:
            history = HistoryBuffer(n, history_length, obs.shape[1], env.single_action_space.shape[0])
            history.start(range(n), obs)
        if hasattr(expert, "reset"):
            expert.reset()
        active = np.ones(n, dtype=bool)
        starts = np.ones(n, dtype=bool)
        expert_state = np.full(n, -1, dtype=np.int64)
        actions = np.zeros((n, 3))
        while active.any():
            rows = np.flatnonzero(active)
            seen = history.vectors(rows) if history is not None else obs[rows].copy()
            if label:
                truth = {"scenarios": [env.scenarios[i] for i in rows]} if privileged else {}
                expert_action, state = expert.predict(obs[rows], state=expert_state[rows],
                                                      episode_start=starts[rows], deterministic=True, **truth)
                if state is not None:
                    expert_state[rows] = np.asarray(state).reshape(rows.size)
                observations.append(seen)
                labels.append(np.asarray(expert_action, dtype=np.float32))
            starts[rows] = False
            if learner is None:
                flown = expert_action + action_noise * rng.standard_normal(expert_action.shape)
            else:
                flown, _ = learner.predict(seen, deterministic=True)
            actions[:] = 0.0
            actions[rows] = np.clip(flown, -1.0, 1.0)
            obs, rewards, terminated, truncated, info = env.step(actions)
            if history is not None:
                history.push(rows, obs[rows], actions[rows])
            if transitions is not None:
                following = history.vectors(rows) if history is not None else obs[rows].copy()
                flown_steps.append((seen, actions[rows].astype(np.float32), rewards[rows].astype(np.float32),
                                    following, terminated[rows].copy(), seed + first + rows))
            for i in rows[(terminated | truncated)[rows]]:
                successes.append(bool(info["is_success"][i]))
                misses.append(float(info["miss_distance"][i]))
                active[i] = False
        env.close()
    if transitions is not None:
        transitions.append(tuple(np.concatenate(part) for part in zip(*flown_steps)))
    stats = {"episodes": episodes, "success_rate": float(np.mean(successes)),
             "miss_median_m": float(np.median(misses)), "samples": int(sum(len(o) for o in observations))}
    if not label:
        return np.zeros((0, seen.shape[1]), dtype=seen.dtype), np.zeros((0, 3), dtype=np.float32), stats
    return np.concatenate(observations), np.concatenate(labels), stats


def deterministic_actions(model, observations):
    """The policy's deterministic action in [-1, 1] as a differentiable tensor, and its log-std tensor.

    SAC and TQC (the same actor): the squashed mean, ``tanh(mu)``, and the actor's log-std output; PPO: the
    Gaussian's mean (SB3 clips it to the action bounds when it acts) and its
    state-independent log-std parameter.
    """
    from sb3_contrib import TQC
    from stable_baselines3 import PPO, SAC

    if isinstance(model, (SAC, TQC)):
        mean, log_std, _ = model.actor.get_action_dist_params(observations)
        return model.actor.action_dist.actions_from_params(mean, log_std, deterministic=True), log_std
    if isinstance(model, PPO):
        distribution = model.policy.get_distribution(observations)
        return distribution.distribution.mean, model.policy.log_std
    raise ValueError(f"demonstrations support PPO, SAC and TQC models, got {type(model).__name__}")


def policy_parameters(model) -> list:
    """The parameters of ``model``'s policy (actor) alone: SAC's or TQC's actor, PPO's policy network, action head
    and log-std."""
    from sb3_contrib import TQC
    from stable_baselines3 import PPO, SAC

    if isinstance(model, (SAC, TQC)):
        return list(model.actor.parameters())
    if isinstance(model, PPO):
        policy = model.policy
        if not getattr(policy, "share_features_extractor", True) or list(policy.features_extractor.parameters()):
            # A learned feature extractor shared with the value function would be frozen or fitted with it.
            raise ValueError("demonstrations and actor_warmup_steps need PPO's default feature extractor (Flatten)")
        return [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters(), policy.log_std]
    raise ValueError(f"demonstrations support PPO, SAC and TQC models, got {type(model).__name__}")


def fit_policy(model, observations: np.ndarray, labels: np.ndarray, epochs: int, batch_size: int,
               learning_rate: float, log_std: float, seed: int = 0, final_learning_rate: float | None = None,
               progress: bool = False) -> float:
    """Fit ``model``'s policy to the labels (mean squared error) and its log-std to ``log_std``; the last epoch's loss.

    The learning rate decays geometrically from ``learning_rate`` to ``final_learning_rate``
    (default: constant) over the epochs.
    """
    import torch

    generator = torch.Generator().manual_seed(seed)
    policy = model.actor if hasattr(model, "actor") else model.policy
    optimizer = torch.optim.Adam(policy_parameters(model), lr=learning_rate)
    decay = (final_learning_rate / learning_rate) ** (1.0 / max(epochs - 1, 1)) if final_learning_rate else 1.0
    scheduler = torch.optim.lr_scheduler.ExponentialLR(optimizer, gamma=decay)
    obs = torch.as_tensor(observations, dtype=torch.float32)
    # tanh cannot reach +-1: saturated labels are fitted to just inside, as SB3 clips SAC's actions.
    target = torch.as_tensor(np.clip(labels, -0.995, 0.995), dtype=torch.float32)
    policy.set_training_mode(True)
    last = float("nan")
    from tqdm.auto import trange

    for _ in trange(epochs, desc="behaviour cloning", unit="epoch", disable=not progress, leave=False):
        order = torch.randperm(len(obs), generator=generator)
        total, count = 0.0, 0
        for start in range(0, len(obs), batch_size):
            index = order[start:start + batch_size]
            action, predicted_log_std = deterministic_actions(model, obs[index])
            loss = ((action - target[index]) ** 2).sum(dim=1).mean()
            loss = loss + 0.01 * ((predicted_log_std - log_std) ** 2).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total, count = total + float(loss.detach()) * len(index), count + len(index)
        last = total / count
        scheduler.step()
    policy.set_training_mode(False)
    return last


def pretrain(model, config: DemonstrationConfig, seed: int, env_kwargs: dict | None = None, log=print,
             progress: bool = False, env_id: str = "CableRendezvous-v0", history_length: int | None = None,
             transitions: list | None = None, labelled: list | None = None) -> list[dict]:
    """Behaviour cloning, then ``config.dagger_rounds`` rounds of DAgger, on ``model``, in ``env_id``'s episodes;
    one record per round.

    Episodes are seeded from ``seed`` on (``config.episodes`` fresh seeds per round): keep
    them apart from the evaluation and test seeds. ``transitions`` (a list) gets every round's flown
    transitions (:func:`collect`); ``labelled`` (a list) gets the set the last fit read, ``(observations,
    expert actions)``, every round's labelled states.
    """
    expert = config.make_expert((env_kwargs or {}).get("control_period", 0.1))
    history = []
    started = time.perf_counter()
    observations, labels, stats = collect(expert, config.episodes, seed, env_kwargs, action_noise=config.action_noise,
                                          env_id=env_id, history_length=history_length, transitions=transitions)
    data = [(observations, labels)]
    for round_index in range(config.dagger_rounds + 1):
        all_obs = np.concatenate([o for o, _ in data])
        all_labels = np.concatenate([a for _, a in data])
        loss = fit_policy(model, all_obs, all_labels, config.epochs, config.batch_size, config.learning_rate,
                          config.log_std, seed=seed + round_index, final_learning_rate=config.final_learning_rate,
                          progress=progress)
        # The learner flies new episodes (fresh seeds every round); the expert labels what it sees.
        round_seed = seed + (round_index + 1) * config.episodes if config.new_episodes_every_round else seed
        # The last round's flight only measures the clone (and gives RLPD its transitions): no fit reads its labels.
        observations, labels, flown = collect(expert, config.episodes, round_seed, env_kwargs, learner=model,
                                              env_id=env_id, history_length=history_length, transitions=transitions,
                                              label=round_index < config.dagger_rounds)
        data.append((observations, labels))
        if labelled is not None and round_index == config.dagger_rounds:
            labelled.append((all_obs, all_labels))
        record = {"round": round_index, "samples": int(len(all_obs)), "loss": loss,
                  "learner_success_rate": flown["success_rate"], "learner_miss_median_m": flown["miss_median_m"],
                  "expert_success_rate": stats["success_rate"] if round_index == 0 else None,
                  "wall_time_s": time.perf_counter() - started}
        history.append(record)
        log(f"demonstrations round {round_index}: {len(all_obs)} samples, loss {loss:.2e}, learner success "
            f"{100 * flown['success_rate']:.0f} % (median miss {flown['miss_median_m']:.2f} m), "
            f"{record['wall_time_s']:.0f} s")
    return history
