# @package _global_
# The RL baseline on the oracle's features: the committed SAC policy of the task (models/rl/<task>/policy, trained
# by tools/train_rl.py on the coarse batched env; docs/rl.md), evaluated like any controller.
defaults:
  - override /controller: rl
preset: oracle_rl
controller:
  checkpoint: models/rl/${task.name}/policy
