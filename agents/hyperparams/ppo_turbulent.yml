# rl-baselines3-zoo layout: the env id, then its hyperparameters (the zoo reads only this block).
#   python -m rl_zoo3.train --algo ppo --env CableRendezvousTurbulent-v0 --gym-packages towcable_env -conf agents/hyperparams/ppo_turbulent.yml
#   towcable train --algo ppo --hyperparams agents/hyperparams/ppo_turbulent.yml
# Plain PPO with moderate Dryden turbulence in the domain randomization (CableRendezvousTurbulent-v0:
# the random gusts plus turbulence), ppo.yml's settings and demonstrations (the tuned LQR tracker).
CableRendezvousTurbulent-v0:
  n_envs: 64                   # large batches: a rollout of 32,768 steps holds about 80 episodes' ends
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  normalize: false             # the observations are of order one already; demonstrations need raw ones
  env_kwargs:
    gamma: 0.999               # the reward's shaping at the agent's discount (towcable_env.reward)
  n_steps: 512
  batch_size: 4096
  n_epochs: 3
  gamma: 0.999                 # a 40-s manoeuvre at 10 Hz: an effective horizon of about 1000 steps
  gae_lambda: 0.98
  learning_rate: !!float 1e-5  # small: fine-tuning the pretrained policy, not learning from scratch
  clip_range: 0.1
  ent_coef: 0.0
  max_grad_norm: 5.0           # the value loss (returns of order 10-50) must not clip the policy's gradient away
  policy_kwargs: "dict(log_std_init=-2.5, net_arch=dict(pi=[256, 256, 256], vf=[256, 256, 256]))"

# towcable train's own settings; the zoo ignores this section (its --eval-freq / --save-freq are its own).
towcable:
  eval_freq: 50000             # env steps between evaluations on the seeds 5000.. (<= 0: none)
  n_eval_episodes: 100
  checkpoint_freq: 250000      # env steps between checkpoints (<= 0: none)
  actor_warmup_steps: 300000   # the value function learns the pretrained policy's returns first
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
