# SAC hyperparameters for ridegym, in RL Zoo's format (python -m rl_zoo3.train --algo sac reads this
# file; `ridegym train --algo SAC` reads the same entry). The network is PPO's size (two layers of
# 128) and gamma PPO's (0.95, docs/learning/reward_horizon.md); one gradient step per vector step
# of the 8 envs (8 transitions), which is what 2 CPU cores afford (docs/LEARNING.md).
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
  policy_kwargs: "dict(net_arch=[128, 128])"
