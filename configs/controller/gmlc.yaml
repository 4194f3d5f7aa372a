# Baseline 1 (Yu et al., T-RO): offline RBF Jacobian + online window/task-error learning + box-constrained QP.
# Every argument of control_plugins.gmlc.GMLCController (the authors' values, and dom's prediction_step and
# speed_limit; the class docstring says which) comes from its signature (schema/controller/gmlc).
defaults:
  - /schema/controller/gmlc@_here_
  - _self_
