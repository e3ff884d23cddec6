algo: her
batch_size: 256
buffer_size: 200000
curriculum: null
curriculum_window: 100
difficulty: 0
env: mcdpr_gym/MCDPRGoalKinematic-v0
gamma: 0.98
learning_starts: 1000
n_envs: 16
policy: MultiInputPolicy
policy_kwargs:
  net_arch:
  - 128
  - 128
replay_buffer_class: HerReplayBuffer
replay_buffer_kwargs:
  goal_selection_strategy: future
  n_sampled_goal: 4
seed: 0
steps: 300000
tau: 0.005
vec_env: native
