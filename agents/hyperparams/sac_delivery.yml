# rl-baselines3-zoo layout: the env id, then its hyperparameters (the zoo reads only this block).
#   python -m rl_zoo3.train --algo sac --env CableDelivery-v0 --gym-packages towcable_env -conf agents/hyperparams/sac_delivery.yml
#   towcable train --algo sac --hyperparams agents/hyperparams/sac_delivery.yml
# Plain SAC on the soft delivery (CableDelivery-v0: the tip at most 5 m/s over the ground at touchdown),
# sac.yml's settings; the demonstrations from the LQR tracker about the soft optimum (solution_soft5.npz), then
# three rounds of DAgger (behaviour cloning alone, 400 episodes: 3 % success on the test seeds 1000-1199).
CableDelivery-v0:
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
  demonstrations:              # behaviour cloning from the soft expert before RL (agents.demonstrations)
    expert: lqr
    touchdown: soft              # the LQR tracker about the soft optimum (agents/trained/solution_soft5.npz) ...
    safety_margin: 1.0           # ... solved with the default margin (the shipped file)
    terminal_tip_weight: !!float 1e6
    terminal_tip_velocity_weight: !!float 1e4
    episodes: 200                # per round
    dagger_rounds: 3             # DAgger: the learner flies, the expert labels (behaviour cloning alone: 3 % success)
    action_noise: 0.1
    epochs: 80
    batch_size: 1024
    learning_rate: !!float 1e-3
    final_learning_rate: !!float 2e-5
    log_std: -2.5
