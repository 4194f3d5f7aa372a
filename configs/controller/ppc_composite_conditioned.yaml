# ppc_conditioned (damping 0.05 m/rad, Kz 1e-4 m^2/s) plus ppc_composite's prediction-error step on the RBF weights,
# which learns from the features' measured response: README, Perception, "Where the drift goes".
defaults:
  - ppc_conditioned
  - _self_
name: ppc_composite
prediction_step: 0.5  # normalised prediction-error step per control step
