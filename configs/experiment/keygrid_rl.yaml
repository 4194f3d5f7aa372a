# @package _global_
# The RL baseline on the Key-Grid pipeline of keygrid_paper_ppc: the policy of oracle_rl (trained on the oracle's
# features) reading Key-Grid's filtered features instead.
defaults:
  - keygrid_paper_ppc
  - override /controller: rl
  - _self_
preset: keygrid_rl
controller:
  checkpoint: models/rl/${task.name}/policy
