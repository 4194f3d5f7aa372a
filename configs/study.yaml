# A study: the grid of configs/study/<name>.yaml (tasks x controllers x perceptions x ... x seeds), each trial a
# Ray task; one run directory per cell, as tools/run.py writes them, then table.md/.csv/.json and table.png.
#   python tools/study.py study=table3_oracle [study.workers=N] [study.ray_address=auto] [study.seeds=5]
#   python tools/study.py study=table3_oracle resume=<study dir>     # keeps finished trials, runs the rest
defaults:
  # Every key, typed and with its default (study.workers, study.threads_per_worker, study.ray_address,
  # study.worker_start_timeout_s, resume): dom_experiments/study/schema.py, from StudySpec and ExecutionOptions.
  #   study.workers: trials at once; null: every CPU Ray has / threads_per_worker
  #   study.threads_per_worker: torch / OpenMP / BLAS threads per worker: N workers on N cores, not oversubscribed
  #   study.ray_address: null: a local Ray on this machine; auto (or host:port): join a `ray start` cluster
  #   study.worker_start_timeout_s: s; workers not up by then stop the study, before anything is written
  #   resume: a study directory to resume: finished trials are kept, the others run
  - /schema/tool/study@_here_
  - _self_
  - study: ???  # configs/study/: table3_oracle, table3_keygrid, table3_keygrid_fixed_pixels, tiny; tune_keygrid (tuning)
  - override hydra/job_logging: dom  # plain on the console, stamped in <run dir>/<tool>.log

hydra:
  callbacks:  # checks and locks the output directory before anything is written (dom_experiments.storage.run_directory)
    output_directory:
      _target_: dom_experiments.storage.run_directory.OutputDirectoryGuard
      tool: tools/study.py
      markers: [study.yaml]
  run:
    dir: ${dom_run_dir:${resume},runs/studies/${now:%Y-%m-%d}/${now:%H-%M-%S}_${study.name}_${dom_run_token:}}
  output_subdir: ${dom_launch_subdir:${resume},${now:%Y-%m-%d_%H-%M-%S}}
  job:
    chdir: false
