# rl-baselines3-zoo layout: the env id, then its hyperparameters (the zoo reads only this block).
#   python -m rl_zoo3.train --algo sac --env CableRendezvous-v0 --gym-packages towcable_env -conf agents/hyperparams/sac_residual.yml
#   towcable train --algo sac --residual
# Residual SAC on the LQR tracker: env action = clip(LQR(obs) + scale * agent action, -1, 1).
# The zoo applies env_wrapper to each single env; towcable train applies the same residual on its batch.
# (The shipped agents of December also had env_kwargs miss_weight: 200, success_bonus: 10; the
# environment's reward now grades misses itself.)
CableRendezvous-v0:
  n_envs: 8
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - agents.residual.ResidualActionWrapper:
        scale: 0.1
        safety_margin: 30.0                # LQR on the optimum solved 30 m above the pull-out floor
        terminal_tip_weight: !!float 1e6   # ... aiming the tip at the target (baselines.lqr)
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.995
  tau: 0.01
  train_freq: 8
  gradient_steps: 2
  ent_coef: 'auto_0.05'
  policy_kwargs: "dict(net_arch=[128, 128])"

# towcable train's own settings; the zoo ignores this section.
towcable:
  eval_freq: 20000
  n_eval_episodes: 50
  checkpoint_freq: 100000
