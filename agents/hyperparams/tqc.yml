# TQC (sb3-contrib) hyperparameters for ridegym, in RL Zoo's format (python -m rl_zoo3.train --algo
# tqc reads this file; `ridegym train --algo TQC` reads the same entry): SAC's settings
# (agents/hyperparams/sac.yml) with TQC's distributional critics (2 nets of 25 quantiles, the 2 top
# quantiles of each dropped: sb3-contrib's defaults).
ridegym/Motorcycle5DOF-v0:
  n_envs: 8
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 3e-4
  buffer_size: 300000
  learning_starts: 10000
  batch_size: 256
  tau: 0.005
  gamma: 0.95
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: "dict(net_arch=[128, 128], n_quantiles=25, n_critics=2)"
