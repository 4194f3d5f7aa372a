# @package _global_
# The best Key-Grid pipeline (keygrid) with PPC acting through the FEM's exact Jacobian of the ROI material instead
# of its RBFNN estimate: features read by Key-Grid, the Jacobian the material's. Beside `keygrid` it measures what
# the Jacobian's estimation costs, beside `oracle_exact` what perception costs (docs/jacobian.md).
defaults:
  - keygrid
  - _self_
preset: keygrid_exact
controller:
  jacobian: exact
