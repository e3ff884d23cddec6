# PPO hyperparameters per env id (rl-zoo3's layout, with YAML mappings where rl-zoo3 evaluates
# strings). Our starting points for this 2-core CPU
# machine, not tuned results: small networks, short rollouts, many parallel kinematic envs.
mcdpr_gym/MCDPRKinematic-v0:
  n_envs: 8
  n_timesteps: 200000
  policy: MlpPolicy
  n_steps: 256
  batch_size: 256
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  ent_coef: 0.0
  policy_kwargs: {net_arch: [128, 128]}
mcdpr_gym/MCDPR-v0:
  n_envs: 2
  n_timesteps: 50000
  policy: MlpPolicy
  n_steps: 512
  batch_size: 256
  n_epochs: 5
  learning_rate: 3.0e-4
  policy_kwargs: {net_arch: [128, 128]}
