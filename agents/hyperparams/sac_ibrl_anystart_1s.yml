# The any-start task (agents.tasks) with the decision period as the lever: actions held 1 s (control_period 1.0)
# instead of 0.1 s, the discount set for the same horizon in seconds (0.999 per 0.1 s = 0.990 per second), the
# n-step returns, the history and the critics' warm-up likewise in seconds. At 0.1 s one action moves the return so
# little that a critic's action-gradient is mostly its error (Tallec, Blier and Ollivier 2019, "Making Deep
# Q-learning Methods Robust to Time Discretization"); at 1 s each action weighs ten times more. (It did not stop the
# collapse: run sac_ibrl_anystart_1s_seed0, docs/agents.md.)
# Otherwise sac_ibrl_anystart.yml: DAgger from NMPC (acting every second, as it re-plans), then SAC with IBRL's
# proposals (agents.ibrl) and RLPD's symmetric sampling (agents.rlpd).
#   towcable train --algo sac --hyperparams agents/hyperparams/sac_ibrl_anystart_1s.yml --max-minutes 60
CableRendezvousAnyStart-v0:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: false             # demonstrations are fitted on raw observations
  env_wrapper:                 # the last 8 observations (8 s), each with the action that led to it
    - towcable_env.wrappers.LastActionObservation
    - gymnasium.wrappers.FrameStackObservation:
        stack_size: 8
    - gymnasium.wrappers.FlattenObservation
  env_kwargs:
    control_period: 1.0
    gamma: 0.99                # the reward's shaping at the agent's discount
  learning_rate: !!float 3e-5
  buffer_size: 500000
  batch_size: 256
  learning_starts: 0           # the pretrained policy collects from the first step (no random actions)
  gamma: 0.99                  # 0.999 ** 10: the same 100-s horizon as at 0.1 s
  n_steps: 2                   # n-step returns over 2 s, as 20 steps at 0.1 s
  tau: 0.005
  train_freq: 8
  gradient_steps: 16           # two updates per env step (RLPD's high update-to-data ratio)
  ent_coef: 0.001
  policy_kwargs: "dict(net_arch=[256, 256, 256])"

towcable:
  eval_freq: 5000              # 83 episodes of 60 s between evaluations
  n_eval_episodes: 50
  checkpoint_freq: 0
  actor_warmup_steps: 10000    # the critics learn the pretrained policy's returns first (167 episodes)
  demonstration_fraction: 0.5  # RLPD's symmetric sampling
  imitation_bootstrap: true    # IBRL's actor and bootstrap proposals (agents.ibrl)
  demonstrations:
    expert: nmpc
    episodes: 80
    dagger_rounds: 3
    new_episodes_every_round: false
    action_noise: 0.1
    epochs: 200                # ten times fewer decisions to fit than at 0.1 s: more, smaller batches
    batch_size: 256
    learning_rate: !!float 1e-3
    final_learning_rate: !!float 2e-5
    log_std: -2.5
