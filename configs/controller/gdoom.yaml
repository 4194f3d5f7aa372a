# Baseline 2 (Ma, Hsu, Lee, ICRA 2022): keypoint interaction-network dynamics + MPPI over joint velocities.
# The model is trained offline per task, from tools/collect.py's motion data:
#   .venv/bin/python tools/train_gdoom.py data/<task>/train_motions.npz --eval data/<task>/eval_motions.npz \
#       --out models/gdoom/<task>.pt
# The task's model is the default; controller.checkpoint=MODEL.pt runs another. A missing file fails at reset.
name: gdoom
checkpoint: models/gdoom/${task.name}.pt  # KeypointGraphDynamics checkpoint, relative to the working directory
horizon: 8            # control steps planned ahead
samples: 256          # candidate sequences per MPPI iteration
noise: 0.015          # std of the perturbations, rad/s
temperature: 0.1      # relative to the cost spread
control_cost: 0.0001  # weight of |q_dot|^2, m^2 per (rad/s)^2
speed_limit: 0.03     # rad/s per joint
iterations: 2         # MPPI updates per control step
seed: 0
