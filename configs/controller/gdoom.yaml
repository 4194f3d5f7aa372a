# Baseline 2 (Ma, Hsu, Lee, ICRA 2022): keypoint interaction-network dynamics + MPPI over joint velocities.
# The model is trained offline: python tools/train_gdoom.py DATA.npz --out MODEL.pt (DATA from tools/collect.py),
# then run with controller.checkpoint=MODEL.pt. Without one the controller builds but refuses to act.
name: gdoom
checkpoint: null      # path of a KeypointGraphDynamics checkpoint
horizon: 8            # control steps planned ahead
samples: 256          # candidate sequences per MPPI iteration
noise: 0.015          # std of the perturbations, rad/s
temperature: 0.1      # relative to the cost spread
control_cost: 0.0001  # weight of |q_dot|^2, m^2 per (rad/s)^2
speed_limit: 0.03     # rad/s per joint
iterations: 2         # MPPI updates per control step
seed: 0
