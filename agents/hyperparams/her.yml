# SAC + HER on the goal-conditioned envs (rl-zoo3's layout; its "her" entries are SAC with a
# HerReplayBuffer). Starting points for a CPU machine.
mcdpr_gym/MCDPRGoalKinematic-v0:
  n_envs: 1
  n_timesteps: 100000
  policy: MultiInputPolicy
  buffer_size: 200000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.98
  tau: 0.005
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: {n_sampled_goal: 4, goal_selection_strategy: future}
  policy_kwargs: {net_arch: [128, 128]}
mcdpr_gym/MCDPRGoal-v0:
  n_envs: 1
  n_timesteps: 30000
  policy: MultiInputPolicy
  learning_starts: 1000
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: {n_sampled_goal: 4, goal_selection_strategy: future}
  policy_kwargs: {net_arch: [128, 128]}
