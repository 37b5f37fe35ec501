# rl-baselines3-zoo layout: the env id, then its hyperparameters (the zoo reads only this block).
#   python -m rl_zoo3.train --algo sac --env CableRendezvousTurbulent-v0 --gym-packages towcable_env -conf agents/hyperparams/sac_turbulent.yml
#   towcable train --algo sac --hyperparams agents/hyperparams/sac_turbulent.yml
# Plain SAC with moderate Dryden turbulence in the domain randomization (CableRendezvousTurbulent-v0:
# the random gusts plus turbulence), sac.yml's settings and demonstrations (the tuned LQR tracker).
CableRendezvousTurbulent-v0:
  n_envs: 8
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  normalize: false             # the observations are of order one already; demonstrations need raw ones
  env_kwargs:
    gamma: 0.999               # the reward's shaping at the agent's discount (towcable_env.reward)
  learning_rate: !!float 3e-5  # small: fine-tuning the pretrained policy
  buffer_size: 500000
  batch_size: 256
  learning_starts: 0           # the pretrained policy collects from the first step (no random actions)
  gamma: 0.999
  n_steps: 20                  # n-step returns: the touchdown's reward reaches back 20 steps per update
  tau: 0.005
  train_freq: 8
  gradient_steps: 8
  ent_coef: 0.001
  policy_kwargs: "dict(net_arch=[256, 256, 256])"

# towcable train's own settings; the zoo ignores this section (its --eval-freq / --save-freq are its own).
towcable:
  eval_freq: 25000             # env steps between evaluations on the seeds 5000.. (<= 0: none)
  n_eval_episodes: 100
  checkpoint_freq: 100000      # env steps between checkpoints (<= 0: none)
  actor_warmup_steps: 100000   # the critics learn the pretrained policy's returns first
  demonstrations:              # behaviour cloning from the tuned LQR tracker before RL (agents.demonstrations)
    expert: lqr
    safety_margin: 30.0
    terminal_tip_weight: !!float 1e6
    episodes: 400
    dagger_rounds: 0
    action_noise: 0.1
    epochs: 80
    batch_size: 1024
    learning_rate: !!float 1e-3
    final_learning_rate: !!float 2e-5
    log_std: -2.5
