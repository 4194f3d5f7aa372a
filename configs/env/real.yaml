# @package _global_
# The loop on two UR3s and a RealSense (dom_tasks/real, docs/real.md): python tools/run.py env=real real.calibration_file=...
# real.targets_file=... ; with real.dry_run=true on the simulator behind the stand-in controllers and a software RealSense.
# Every key of `real` and its default: dom_tasks/real/options.py (RealEnvOptions; `python tools/run.py env=real --cfg job`
# prints only what is set here). Unknown keys are refused at the door, naming the allowed ones.
real:
  dry_run: false
  log_dir: ${hydra:runtime.output_dir}/real  # every command and reading of each episode (bridge_episode_<n>.npz)
  camera:
    depth_units: 0.001  # a D435's (checked against the camera); the dry run's software device streams 0.1 mm
