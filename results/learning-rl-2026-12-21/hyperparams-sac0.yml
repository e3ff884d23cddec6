algo: sac
batch_size: 256
buffer_size: 200000
curriculum: null
curriculum_window: 100
difficulty: 0
env: mcdpr_gym/MCDPRKinematic-v0
gamma: 0.99
learning_rate: 0.0003
learning_starts: 1000
n_envs: 16
policy: MlpPolicy
policy_kwargs:
  net_arch:
  - 128
  - 128
seed: 0
steps: 400000
tau: 0.005
train_freq: 1
vec_env: native
