# ppc plus a composite prediction-error term on the RBF weights (Jhat dq - dp of the last motion); everything
# else, the task's bounds included, as configs/controller/ppc.yaml.
defaults:
  - ppc
  - _self_
name: ppc_composite
prediction_step: 0.5  # normalised prediction-error step per control step
