# Train a learned keypoint extractor on a dataset file (perception/dataset.py format), e.g.
#   python tools/train_perception.py dataset=data/task_a.npz perception=keygrid train.steps=500
# Resume an interrupted run by pointing Hydra at its directory: hydra.run.dir=<that run directory>.
defaults:
  - perception: keygrid
  - override hydra/job_logging: dom  # plain on the console, stamped in <run dir>/<tool>.log
  - _self_

perception:
  weights: null  # train from random weights (a checkpoint here fine-tunes it)

dataset: ???  # path to <name>.npz (with <name>.json beside it)
seed: 0  # seeds the initial weights and the batch order
cloud_resamples: 1  # how the loop is to read the model (network inputs averaged per camera cloud): recorded in
                    # extractor.pt's input contract, with the dataset's task, sampling and points per cloud
train:  # perception.common.training.TrainConfig
  steps: 2000
  batch_size: 8
  optimiser: adam
  lr: 1.0e-3
  checkpoint_every: 100
  log_every: 10
  device: auto
  progress: true
  time_limit_s: null  # stop (checkpoint + extractor.pt) after this many seconds; rerun to continue
  consistency_weight: 0.0  # sampling-consistency term (needs a dataset collected with subsets > 0)
  smoothness_weight: 0.0  # temporal-smoothness term over consecutive frames of each episode (any collected set)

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
