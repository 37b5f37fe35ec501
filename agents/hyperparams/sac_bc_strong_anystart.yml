# sac_bc_anystart.yml with a ten times stronger behaviour-cloning term: actor_bc_weight 4.0 (TD3+BC's alpha 0.25).
# At 0.4 the actor stayed within a mean squared 0.008 of NMPC's actions on the labelled states and still fell from
# 96 % to 0 % within 25k steps of its release (run sac_bc_anystart_seed0, docs/agents.md).
#   towcable train --algo sac --hyperparams agents/hyperparams/sac_bc_strong_anystart.yml --max-minutes 60
CableRendezvousAnyStart-v0:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: false             # demonstrations are fitted on raw observations
  env_wrapper:                 # the last 8 observations, each with the action that led to it (towcable_env.wrappers)
    - towcable_env.wrappers.LastActionObservation
    - gymnasium.wrappers.FrameStackObservation:
        stack_size: 8
    - gymnasium.wrappers.FlattenObservation
  env_kwargs:
    gamma: 0.999
  learning_rate: !!float 3e-5
  buffer_size: 500000
  batch_size: 256
  learning_starts: 0           # the pretrained policy collects from the first step (no random actions)
  gamma: 0.999
  n_steps: 20                  # n-step returns (online and demonstrated alike)
  tau: 0.005
  train_freq: 8
  gradient_steps: 16           # two updates per env step (RLPD's high update-to-data ratio)
  ent_coef: 0.001
  policy_kwargs: "dict(net_arch=[256, 256, 256])"

towcable:
  eval_freq: 25000
  n_eval_episodes: 50
  checkpoint_freq: 0
  actor_warmup_steps: 50000    # the critics learn the pretrained policy's returns first
  demonstration_fraction: 0.5  # RLPD's symmetric sampling
  critic_layer_norm: true      # RLPD's LayerNorm critics (agents.rlpd)
  actor_bc_weight: 4.0         # TD3+BC's term on the actor (agents.actor_bc), 1 / alpha: alpha 0.25
  demonstrations:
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
