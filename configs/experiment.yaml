# The default experiment: one option from each group, run over seeded trials. Override on the command line:
#   python tools/run.py task=square_grab perception=oracle controller=pinv_p trials=3
defaults:
  - task: slit_open
  - perception: oracle
  - controller: ppc
  - filter: none  # feature filter between perception and controller: none | ema | kalman (configs/filter/)
  - _self_
  - experiment: null  # a preset of configs/experiment/ (after _self_: it sets the keys below too)
  - override hydra/job_logging: dom  # plain on the console, stamped in <run dir>/<tool>.log

preset: null  # the preset this experiment is (configs/experiment/<name>.yaml sets its name): its label
seed: 0                 # trial i uses seed + i
trials: 5
duration_s: ${task.duration_s}  # longest trial, s
hold_s: 2.0             # a trial ends once the task has succeeded, with the error settled, this long, s
calibration:  # random motions near the start, for controllers that need a Jacobian
  samples: 100  # motions (the paper: 100)
  hold_steps: 1  # control periods each random velocity is held: longer motions rise above keypoint jitter
cloud_sampling: null  # network inputs of a camera cloud: null = as the perception checkpoint was trained (its
                      # input contract), else farthest_point (the paper's); or fixed_pixels (the points of fixed
                      # pixel rankings: smooth along a motion). A run records what it read.
cloud_resamples: null  # learned keypoints averaged over this many inputs of each camera cloud; null = the
                       # checkpoint's, else 1
target_resamples: 16  # the same for each stage's target cloud (read once: its noise would be a fixed bias)
force_task_mismatch: false  # true: run a perception checkpoint trained on another task's data anyway
force_contract: false  # true: run cloud settings that contradict the perception checkpoint's input contract anyway
stage_switch: perceived  # a stage ends on the perceived feature error (the paper's protocol), or: ground_truth
resume: null            # a run directory to resume: finished trials are kept, the others run
threads: 1  # torch CPU threads of tools/run.py: with more, any other job on the machine stalls the loop (bench_loop.py)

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
