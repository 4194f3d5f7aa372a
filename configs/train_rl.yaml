# Train an RL baseline (SB3 PPO or SAC) on a task's features [p, p*, q, stage, t], e.g.
#   python tools/train_rl.py task=slit_open algo=ppo total_timesteps=200000 n_envs=8
# Resume an interrupted run (continues from its latest checkpoint): resume=<run directory>.
# Evaluate the result like any controller: python tools/run.py controller=rl controller.checkpoint=<run dir>/best
defaults:
  # Every key, typed and with its default (env, algo, total_timesteps, n_envs, normalize, eval, ppo, sac, ...):
  # dom_experiments/rl_training/schema.py. `python tools/train_rl.py --cfg job` prints them all.
  - /schema/tool/train_rl@_here_
  - task: slit_open
  - perception: oracle
  - env: null  # the schema's env (batched); env=batched | maniskill (configs/env/: the group tools/run.py's env=real is in)
  - override hydra/job_logging: dom  # plain on the console, stamped in <run dir>/<tool>.log
  - _self_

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
