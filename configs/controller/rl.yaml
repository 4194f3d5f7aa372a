# A policy trained by tools/train_rl.py (PPO or SAC on the features [p, p*, q, stage, t]).
#   python tools/run.py controller=rl controller.checkpoint=runs/train_rl/<date>/<run>/best
# checkpoint: a checkpoint directory (policy.json, policy.pt, normalization.npz): <run dir>/best or /final.
# Every argument of control_plugins.rl.RLController comes from its signature (schema/controller/rl).
defaults:
  - /schema/controller/rl@_here_
  - _self_
