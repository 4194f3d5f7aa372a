# @package _global_
# The bound of the paper's law: the oracle's features and PPC acting through the FEM's exact Jacobian instead of its
# RBFNN estimate (no calibration, nothing learnt; controller.jacobian, control_plugins/common/estimator_controller.py).
# Beside `oracle` it measures what the Jacobian's estimation costs the method (docs/jacobian.md).
defaults:
  - oracle
  - _self_
preset: oracle_exact
controller:
  jacobian: exact
