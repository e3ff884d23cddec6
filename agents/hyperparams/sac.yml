# SAC hyperparameters per env id (rl-zoo3's layout); starting points for a CPU machine.
mcdpr_gym/MCDPRKinematic-v0:
  n_envs: 1
  n_timesteps: 100000
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 200000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  policy_kwargs: {net_arch: [128, 128]}
mcdpr_gym/MCDPR-v0:
  n_envs: 1
  n_timesteps: 30000
  policy: MlpPolicy
  learning_starts: 1000
  policy_kwargs: {net_arch: [128, 128]}
