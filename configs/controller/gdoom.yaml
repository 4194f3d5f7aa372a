# Baseline 2 (Ma, Hsu, Lee, ICRA 2022): keypoint interaction-network dynamics + MPPI over joint velocities.
# The model is trained offline per task, from tools/collect.py's motion data:
#   .venv/bin/python tools/train_gdoom.py data/<task>/train_motions.npz --eval data/<task>/eval_motions.npz \
#       --out models/gdoom/<task>.pt
# Every argument of control_plugins.gdoom.GDOOMController and its MPPIPlanner (horizon, samples, noise, ...) comes
# from their signatures (schema/controller/gdoom); a bad model file is refused before any trial runs.
defaults:
  - /schema/controller/gdoom@_here_
  - _self_
checkpoint: models/gdoom/${task.name}.pt  # the task's model, relative to the working directory
