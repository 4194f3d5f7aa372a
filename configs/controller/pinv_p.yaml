# Baseline: q_dot = sat(-Jhat^+ K e) through the calibrated (frozen) RBFNN Jacobian, no bounds. Every argument of
# control_plugins.pinv_p.PseudoInversePController comes from its signature (schema/controller/pinv_p).
defaults:
  - /schema/controller/pinv_p@_here_
  - _self_
