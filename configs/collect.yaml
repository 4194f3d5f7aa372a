# Collect a task's perception datasets and G-DOOM motion data (dom_tasks/collection), e.g.
#   python tools/collect.py task=slit_open                                  # -> data/slit_open/
#   python tools/collect.py -m task=slit_open,square_grab,letter_shape      # all three tasks
# Interrupted? Rerun the same command: it continues where it stopped. Finished sets are never overwritten.
defaults:
  # Every key, typed and with its default: dom_experiments/collection/schema.py, from CollectionConfig, SetSpec and
  # collect() (dom_experiments/collection/datasets.py). Those this file does not set:
  #   seed: seeds every episode's motion; num_points: points per cloud after voxel thinning, outlier removal and
  #   farthest point sampling; cloud.voxel / cloud.radius / cloud.min_neighbours: the cloud preparation
  #   (dom_experiments/loop/clouds.py); sampling: farthest_point, or fixed_pixels (the points of the best-ranked
  #   pixels of fixed rankings: the loop's cloud_sampling=fixed_pixels); threads: torch CPU threads;
  #   max_restarts: FEM-failure restarts allowed per episode; episode_budget: record at most this many new
  #   episodes now (null: all), rerun for the rest; progress: a progress bar.
  - /schema/tool/collect@_here_
  - task: slit_open
  - override hydra/job_logging: disabled
  - _self_

out_dir: data/${task.name}
subsets: 2  # more network inputs of each camera cloud (sampling-consistency training): farthest points from random starts, or the next pixel rankings
sets:
  train:  # 10 x 50 = 500 clouds from random arm motions near the start
    episodes: 10
    steps: 50
    motion: {kind: waypoints, reach: 0.15, max_hold: 20, time_constant: 1.0}  # rad, steps, s
  eval:  # held-out smooth deformation sequences, 10 x 50 frames
    episodes: 10
    steps: 50
    sequences: true
    motion: {kind: smooth, components: 2, min_hz: 0.03, max_hz: 0.15}

hydra:
  callbacks:  # checks and locks the output directory before anything is written (dom_experiments.storage.run_directory)
    output_directory:
      _target_: dom_experiments.storage.run_directory.OutputDirectoryGuard
      tool: tools/collect.py
      markers: ['*.partial/config.json', '*_motions.json']
      resume_key: null  # it continues in its own directory when pointed at it again
  run:
    dir: ${out_dir}
  sweep:
    dir: data
    subdir: ${task.name}
  output_subdir: null
  job:
    chdir: false
