# The default experiment: one option from each group, run over seeded trials. Override on the command line:
#   python tools/run.py task=square_grab perception=oracle controller=pinv_p trials=3
defaults:
  # Every key of an experiment, typed and with its default (seed, trials, hold_s, calibration, cloud_sampling, ...):
  # dom_experiments/loop/schema.py (ExperimentSchema). This file holds only the groups it chooses and Hydra's settings;
  # `python tools/run.py --cfg job` prints them all.
  - /schema/experiment@_here_
  - task: slit_open
  - perception: oracle
  - controller: ppc
  - filter: none  # feature filter between perception and controller: none | ema | kalman (configs/filter/)
  - depth_noise: none  # the top camera's depth noise: none | d435 (configs/depth_noise/; a task option, task.env_kwargs)
  - _self_
  - experiment: null  # a preset of configs/experiment/ (after _self_: it sets the keys below too)
  - env: null  # null: the task's sim env; real: two UR3s and a RealSense, or their dry run (configs/env/real.yaml)
  - override hydra/job_logging: dom  # plain on the console, stamped in <run dir>/<tool>.log

hydra:
  callbacks:  # checks and locks the output directory before anything is written (dom_experiments.storage.run_directory)
    output_directory:
      _target_: dom_experiments.storage.run_directory.OutputDirectoryGuard
      tool: tools/run.py
      markers: [experiment.yaml]
  run:
    # A new directory per run (date, time, and a token unique to the process): nothing is overwritten.
    # Labelled by what was chosen: the preset, else the perception and controller options (not the plugins' names).
    dir: ${dom_run_dir:${resume},runs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${task.name}_${dom_label:${preset},${hydra.runtime.choices.perception},${hydra.runtime.choices.controller}}_${dom_run_token:}}
  sweep:
    dir: runs/${now:%Y-%m-%d}/${now:%H-%M-%S}_multirun_${dom_run_token:}
    subdir: ${hydra.job.num}
  # The launch record (.hydra/): a resumed run's goes to a new subfolder, keeping the original's.
  output_subdir: ${dom_launch_subdir:${resume},${now:%Y-%m-%d_%H-%M-%S}}
  job:
    chdir: false
