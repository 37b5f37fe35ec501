# rl-baselines3-zoo layout: the env id, then its hyperparameters (the zoo reads only this block).
#   python -m rl_zoo3.train --algo ppo --env CableRendezvous-v0 --gym-packages towcable_env -conf agents/hyperparams/ppo_residual.yml
#   towcable train --algo ppo --residual
# Residual PPO on the LQR tracker: env action = clip(LQR(obs) + scale * agent action, -1, 1).
# The zoo applies env_wrapper to each single env; towcable train applies the same residual on its batch.
# (The shipped agents of December also had env_kwargs miss_weight: 200, success_bonus: 10 and a terminal
# miss term of ours; the environment's reward now grades misses itself.)
CableRendezvous-v0:
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=True)"
  env_wrapper:
    - agents.residual.ResidualActionWrapper:
        scale: 0.1
        safety_margin: 30.0                # LQR on the optimum solved 30 m above the pull-out floor
        terminal_tip_weight: !!float 1e6   # ... aiming the tip at the target (baselines.lqr)
  n_steps: 512
  batch_size: 512
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: !!float 5e-5
  clip_range: 0.1
  target_kl: 0.01
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.5, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# towcable train's own settings; the zoo ignores this section.
towcable:
  eval_freq: 40000
  n_eval_episodes: 50
  checkpoint_freq: 200000
