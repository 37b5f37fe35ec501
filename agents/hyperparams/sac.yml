# rl-baselines3-zoo layout: the env id, then its hyperparameters (the zoo reads only this block).
#   python -m rl_zoo3.train --algo sac --env CableRendezvous-v0 --gym-packages towcable_env -conf agents/hyperparams/sac.yml
#   towcable train --algo sac
# Plain SAC: the agent's action goes to the environment as it is. Residual variant: sac_residual.yml.
CableRendezvous-v0:
  n_envs: 8
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.99
  tau: 0.005
  train_freq: 8
  gradient_steps: 8
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[256, 256])"

# towcable train's own settings; the zoo ignores this section (its --eval-freq / --save-freq are its own).
towcable:
  eval_freq: 20000          # env steps between evaluations on the seeds 5000.. (<= 0: none)
  n_eval_episodes: 50
  checkpoint_freq: 100000   # env steps between checkpoints (<= 0: none)
