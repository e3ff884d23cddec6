algo: ppo
batch_size: 2048
curriculum: 0.8
curriculum_window: 512
difficulty: 0
ent_coef: 0.0
env: mcdpr_gym/MCDPRKinematic-v0
gae_lambda: 0.95
gamma: 0.99
learning_rate: 0.0003
n_envs: 256
n_epochs: 5
n_steps: 64
policy: MlpPolicy
policy_kwargs:
  net_arch:
  - 128
  - 128
seed: 0
steps: 70000000
vec_env: native
