# The default experiment: one option from each group. Override on the command line, e.g.
#   python tools/run.py task=pick_cube_camera controller=hold steps=20
defaults:
  - task: pick_cube_camera
  - perception: oracle
  - controller: hold
  - _self_

seed: 0
steps: 10  # control steps to run

hydra:
  run:
    # A new directory per run (date, time, and a token unique to the process): nothing is overwritten.
    dir: runs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${task.name}_${controller.name}_${dom_run_token:}
  sweep:
    dir: runs/${now:%Y-%m-%d}/${now:%H-%M-%S}_multirun_${dom_run_token:}
    subdir: ${hydra.job.num}
  job:
    chdir: false
