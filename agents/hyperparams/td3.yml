# TD3 hyperparameters for ridegym, in RL Zoo's format (python -m rl_zoo3.train --algo td3 reads this
# file; `ridegym train --algo TD3` reads the same entry): SAC's network, gamma, buffer and update
# rate (agents/hyperparams/sac.yml), Gaussian exploration noise of 0.1 on the [-1, 1] actions.
ridegym/Motorcycle5DOF-v0:
  n_envs: 8
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 1e-3
  buffer_size: 300000
  learning_starts: 10000
  batch_size: 256
  tau: 0.005
  gamma: 0.95
  train_freq: 1
  gradient_steps: 1
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[128, 128])"
