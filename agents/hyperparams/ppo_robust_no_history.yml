# Ablation of ppo_robust.yml, the observation history: the policy sees the present observation only. Otherwise the
# same file.
#   towcable train --algo ppo --hyperparams agents/hyperparams/ppo_robust_no_history.yml --max-minutes 60
CableRendezvousRobust-v0:
  n_envs: 64
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  normalize: false             # demonstrations are fitted on raw observations
  env_kwargs:
    gamma: 0.999
  n_steps: 512
  batch_size: 4096
  n_epochs: 3
  gamma: 0.999
  gae_lambda: 0.98
  learning_rate: !!float 1e-5
  clip_range: 0.1
  ent_coef: 0.0
  max_grad_norm: 5.0
  policy_kwargs: "dict(log_std_init=-2.5, net_arch=dict(pi=[256, 256, 256], vf=[256, 256, 256]))"

towcable:
  eval_freq: 100000
  n_eval_episodes: 50
  checkpoint_freq: 0
  actor_warmup_steps: 300000
  demonstrations:              # DAgger from the oracle NMPC (agents.demonstrations): the same starts every round
    expert: oracle-nmpc-penalty  # the ending with which the adaptive NMPC landed more in severe air
    episodes: 80
    dagger_rounds: 3
    new_episodes_every_round: false
    action_noise: 0.1
    epochs: 60
    batch_size: 1024
    learning_rate: !!float 1e-3
    final_learning_rate: !!float 2e-5
    log_std: -2.5
