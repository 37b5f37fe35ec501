# Ablation of ppo_anystart.yml, the decision period: actions held 1 s (control_period 1.0) instead of 0.1 s, and
# everything set in seconds: the discount (0.999 per 0.1 s = 0.990 per second), GAE's lambda (0.98 ** 10 = 0.82),
# the rollout (64 s per env, 8 minibatches of 512: as many updates per simulated second), the critic's warm-up
# and the evaluations. The history covers 8 s instead of 0.8 s. Otherwise the same file.
#   towcable train --algo ppo --hyperparams agents/hyperparams/ppo_anystart_1s.yml --max-minutes 60
CableRendezvousAnyStart-v0:
  n_envs: 64
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: false             # demonstrations are fitted on raw observations
  env_wrapper:                 # the last 8 observations, each with the action that led to it (towcable_env.wrappers)
    - towcable_env.wrappers.LastActionObservation
    - gymnasium.wrappers.FrameStackObservation:
        stack_size: 8
    - gymnasium.wrappers.FlattenObservation
  env_kwargs:
    control_period: 1.0
    gamma: 0.99                # the reward's shaping at the agent's discount
  n_steps: 64
  batch_size: 512
  n_epochs: 3
  gamma: 0.99                  # 0.999 ** 10: the same 100-s horizon as at 0.1 s
  gae_lambda: 0.82             # 0.98 ** 10: the same 5-s advantage horizon
  learning_rate: !!float 1e-5
  clip_range: 0.1
  ent_coef: 0.0
  max_grad_norm: 5.0
  policy_kwargs: "dict(log_std_init=-2.5, net_arch=dict(pi=[256, 256, 256], vf=[256, 256, 256]))"

towcable:
  eval_freq: 10000             # 10,000 s flown between evaluations, as at 0.1 s
  n_eval_episodes: 50
  checkpoint_freq: 0
  actor_warmup_steps: 30000
  demonstrations:              # DAgger from NMPC (agents.demonstrations): the same starts every round
    expert: nmpc
    episodes: 80
    dagger_rounds: 3
    new_episodes_every_round: false
    action_noise: 0.1
    epochs: 60
    batch_size: 1024
    learning_rate: !!float 1e-3
    final_learning_rate: !!float 2e-5
    log_std: -2.5
