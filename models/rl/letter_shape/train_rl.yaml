algo: sac
checkpoint_every: 10000
device: cpu
env: batched
env_kwargs:
  mesh_pitch: 0.02
  obs_mode: state
  render_backend: none
eval:
  deterministic: true
  episodes: 5
  every: 10000
fem_workers: 1
max_episode_steps: 250
n_envs: 16
normalize:
  clip_obs: 10.0
  clip_reward: 10.0
  norm_obs: true
  norm_reward: true
observation: error
perception:
  name: oracle
  noise_mm: 0.0
  noise_seed: null
  num_keypoints: 32
ppo:
  batch_size: 64
  clip_range: 0.2
  ent_coef: 0.0
  gae_lambda: 0.95
  gamma: 0.99
  learning_rate: 0.0003
  n_epochs: 10
  n_steps: 1024
  policy_kwargs:
    net_arch:
    - 256
    - 256
progress: true
reward:
  error_weight: 1.0
  progress_weight: 100.0
  success_bonus: 1.0
  terminate_on_success: false
sac:
  batch_size: 256
  buffer_size: 200000
  gamma: 0.95
  gradient_steps: 8
  learning_rate: 0.0003
  learning_starts: 1000
  policy_kwargs:
    net_arch:
    - 256
    - 256
  tau: 0.005
  train_freq: 1
save_replay_buffer: true
seed: 0
task:
  duration_s: 120.0
  env_id: DOM-LetterShape-v1
  env_kwargs:
    fem_device: cpu
    obs_mode: pointcloud
    render_backend: sapien_cpu
    sim_backend: physx_cpu
  name: letter_shape
  ppc_bounds: task_c
total_timesteps: 100000
verbose: 0
