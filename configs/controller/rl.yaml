# A policy trained by tools/train_rl.py (PPO or SAC on the features [p, p*, q, stage, t]).
#   python tools/run.py controller=rl controller.checkpoint=runs/train_rl/<date>/<run>/best
name: rl
checkpoint: null     # a checkpoint directory (policy.json, policy.pt, normalization.npz): <run dir>/best or /final
deterministic: true  # act with the policy's mean action
device: cpu
