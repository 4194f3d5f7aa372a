# Train an RL baseline (SB3 PPO or SAC) on a task's features [p, p*, q, stage, t], e.g.
#   python tools/train_rl.py task=slit_open algo=ppo total_timesteps=200000 n_envs=8
# Resume an interrupted run (continues from its latest checkpoint): resume=<run directory>.
# Evaluate the result like any controller: python tools/run.py controller=rl controller.checkpoint=<run dir>/best
defaults:
  - task: slit_open
  - perception: oracle  # Key-Grid: env=maniskill perception=keygrid perception.weights=... env_kwargs.obs_mode=pointcloud
                        #   env_kwargs.render_backend=sapien_cpu (it reads the camera; much slower)
  - override hydra/job_logging: dom  # plain on the console, stamped in <run dir>/<tool>.log
  - _self_

env: batched            # batched: n_envs sponges in one process (oracle features, kinematic arms);
                        # maniskill: one ManiSkill env per process, any perception (SubprocVecEnv)
algo: ppo               # ppo | sac
seed: 0
total_timesteps: 200000  # environment steps in total (a resumed run continues up to this)
n_envs: 8               # envs stepped together (env=maniskill: one process each)
max_episode_steps: null  # control steps per episode; null = the task's (Task A: 400 = 40 s)
env_kwargs:             # override the task's env_kwargs for training speed: no rendering, so success
  obs_mode: state       # counts the features only (Task A's marker check needs the camera); the batched
                        # env takes only the task options (fem_device: its device)
  render_backend: none
normalize:              # VecNormalize, saved with each checkpoint
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
  clip_reward: 10.0
checkpoint_every: 10000  # environment steps
save_replay_buffer: true  # SAC: keep the replay buffer in checkpoints/ (for resuming)
eval:                   # SB3 EvalCallback on a separate env (seeds seed + 10000 + i)
  every: 10000          # environment steps
  episodes: 5
  deterministic: true
device: cpu
verbose: 1
torch_threads: 1        # the policy's torch threads (the envs take the other cores)
resume: null            # a run directory to continue

ppo:                    # stable_baselines3.PPO keyword arguments
  learning_rate: 3.0e-4
  n_steps: 1024         # per env, per rollout
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [256, 256]
sac:                    # stable_baselines3.SAC keyword arguments
  learning_rate: 3.0e-4
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  policy_kwargs:
    net_arch: [256, 256]

hydra:
  callbacks:  # checks and locks the output directory before anything is written (dom_experiments.storage.run_directory)
    output_directory:
      _target_: dom_experiments.storage.run_directory.OutputDirectoryGuard
      tool: tools/train_rl.py
      markers: [train_rl.yaml]
  run:
    # A new directory per run (date, time, and a token unique to the process): nothing is overwritten.
    dir: ${dom_run_dir:${resume},runs/train_rl/${now:%Y-%m-%d}/${now:%H-%M-%S}_${task.name}_${perception.name}_${algo}_${dom_run_token:}}
  job:
    chdir: false
