# @package _global_
# The best Key-Grid pipeline (docs/study.md): keygrid_paper_ppc's perception with PPC conditioned for learned
# features and its composite step. On seeds never used before (37-39) it succeeded by the ground truth in 8/9 trials.
#   damping 0.05 m/rad (the paper's 0.001 lets the direction the features barely see lead every command),
#   kz 1e-4 m^2/s (dom's reading of the unitless Kz = I; with 1 the barrier term saturates every command),
#   prediction_step 0.5 (the composite prediction-error step on the RBF weights).
# control_plugins/ppc/ppc.py documents each with its measurement.
defaults:
  - keygrid_paper_ppc
  - _self_
preset: keygrid
controller:
  damping: 0.05
  kz: 1.0e-4
  prediction_step: 0.5
