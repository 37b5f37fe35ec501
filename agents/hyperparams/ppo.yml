# rl-baselines3-zoo layout: the env id, then its hyperparameters (the zoo reads only this block).
#   python -m rl_zoo3.train --algo ppo --env CableRendezvous-v0 --gym-packages towcable_env -conf agents/hyperparams/ppo.yml
#   towcable train --algo ppo
# Plain PPO: the agent's action goes to the environment as it is. Residual variant: ppo_residual.yml.
CableRendezvous-v0:
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# towcable train's own settings; the zoo ignores this section (its --eval-freq / --save-freq are its own).
towcable:
  eval_freq: 40000          # env steps between evaluations on the seeds 5000.. (<= 0: none)
  n_eval_episodes: 50
  checkpoint_freq: 200000   # env steps between checkpoints (<= 0: none)
