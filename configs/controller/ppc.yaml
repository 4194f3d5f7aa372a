# The paper's controller (sec. III): prescribed-performance control + adaptive RBFNN Jacobian. Every argument of
# control_plugins.ppc.PPCController, typed and with its default, comes from its signature (schema/controller/ppc);
# this file holds only what differs. Paper values: k1, kz, k_eta, speed_limit, bounds (Table I); the rest are dom's
# (the class docstring says why). `python tools/run.py --cfg job` prints them all.
defaults:
  - /schema/controller/ppc@_here_
  - _self_
# Table I column: task_a | task_b | task_c (values in control_plugins/ppc/performance.py TABLE_I), or per axis
# {x: [mu0, mu_inf, alpha], y: [...], z: [...]} in m, m, 1/s: the task's column by default.
bounds: ${task.ppc_bounds}
