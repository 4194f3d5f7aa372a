# A study: the grid of configs/study/<name>.yaml (tasks x controllers x perceptions x ... x seeds), each trial a
# Ray task; one run directory per cell, as tools/run.py writes them, then table.md/.csv/.json and table.png.
#   python tools/study.py study=table3_oracle [study.workers=N] [study.ray_address=auto] [study.seeds=5]
#   python tools/study.py study=table3_oracle resume=<study dir>     # keeps finished trials, runs the rest
defaults:
  - _self_
  - study: ???  # configs/study/: table3_oracle, table3_keygrid, table3_keygrid_fixed_pixels, tiny
  - override hydra/job_logging: dom  # plain on the console, stamped in <run dir>/<tool>.log

study:
  workers: null            # trials at once; null: every CPU Ray has / threads_per_worker
  threads_per_worker: 1    # torch / OpenMP / BLAS threads per worker: N workers on N cores, not oversubscribed
  ray_address: null        # null: a local Ray on this machine; auto (or host:port): join a `ray start` cluster
  worker_start_timeout_s: 180  # s: workers not up by then stop the study, before anything is written
resume: null               # a study directory to resume: finished trials are kept, the others run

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
