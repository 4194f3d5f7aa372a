# @package _global_
# tools/train_rl.py: one ManiSkill env per process (SubprocVecEnv), any perception (dom_experiments/rl_training/schema.py).
env: maniskill
