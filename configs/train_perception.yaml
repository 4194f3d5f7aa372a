# Train a learned keypoint extractor on a dataset file (perception/dataset.py format), e.g.
#   python tools/train_perception.py dataset=data/task_a.npz perception=keygrid train.steps=500
# Resume an interrupted run by pointing Hydra at its directory: hydra.run.dir=<that run directory>.
defaults:
  # Every key, typed and with its default (seed 0, cloud_resamples 1, train.steps, train.lr, train.time_limit_s,
  # train.consistency_weight, ...): dom_experiments/config/perception_training_schema.py, from
  # perception.common.training.TrainConfig.
  - /schema/tool/train_perception@_here_
  - perception: keygrid
  - override hydra/job_logging: dom  # plain on the console, stamped in <run dir>/<tool>.log
  - _self_

perception:
  weights: null  # train from random weights (a checkpoint here fine-tunes it)

hydra:
  callbacks:  # checks and locks the output directory before anything is written (dom_experiments.storage.run_directory)
    output_directory:
      _target_: dom_experiments.storage.run_directory.OutputDirectoryGuard
      tool: tools/train_perception.py
      markers: [checkpoint.pt]
      resume_key: null  # it continues in its own directory when pointed at it again
  run:
    dir: runs/train/${now:%Y-%m-%d}/${now:%H-%M-%S}_${perception.name}_${dom_run_token:}
  job:
    chdir: false
