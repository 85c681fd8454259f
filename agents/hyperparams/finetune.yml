# PPO hyperparameters for fine-tuning a policy folder (agents/finetune.py): small steps that keep
# the copied actor (a low learning rate, a narrow clip range and a KL limit per update), little
# exploration noise to start from (log_std -2: a standard deviation of 0.14 in the [-1, 1]
# action), and the critic trained alone first (critic_warmup_steps of the run). The hidden layers
# and the activation are the folder's (set by finetune_config, not here).
ridegym/Motorcycle5DOF-v0:
  n_envs: 8
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 512
  batch_size: 512
  gamma: 0.95
  gae_lambda: 0.92
  n_epochs: 5
  ent_coef: 0.0
  learning_rate: !!float 3e-5
  clip_range: 0.1
  target_kl: 0.02
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: "dict(log_std_init=-2.0)"
