# Collect a task's perception datasets and G-DOOM motion data (dom_tasks/collection), e.g.
#   python tools/collect.py task=slit_open                                  # -> data/slit_open/
#   python tools/collect.py -m task=slit_open,square_grab,letter_shape      # all three tasks
# Interrupted? Rerun the same command: it continues where it stopped. Finished sets are never overwritten.
defaults:
  - task: slit_open
  - override hydra/job_logging: disabled
  - _self_

out_dir: data/${task.name}
seed: 0  # seeds every episode's motion
num_points: 2048  # points per cloud after voxel thinning, outlier removal and farthest point sampling
cloud:  # dom_experiments/loop/clouds.py
  voxel: 0.0015  # m, thinning cube (one camera point kept per cube)
  radius: 0.005  # m, radius outlier removal: a point needs min_neighbours others within radius
  min_neighbours: 4
subsets: 2  # more network inputs of each camera cloud (sampling-consistency training): farthest points from random starts, or the next pixel rankings
sampling: farthest_point  # or fixed_pixels: the points of the best-ranked pixels of fixed rankings (the loop's cloud_sampling=fixed_pixels)
threads: 1  # torch CPU threads (farthest point sampling)
max_restarts: 5  # FEM-failure restarts allowed per episode
episode_budget: null  # record at most this many new episodes now (null: all); rerun for the rest
progress: true
sets:
  train:  # 10 x 50 = 500 clouds from random arm motions near the start
    episodes: 10
    steps: 50
    sequences: false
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
