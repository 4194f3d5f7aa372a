# The paper's controller (sec. III): prescribed-performance control + adaptive RBFNN Jacobian.
# Paper values: k1, kz, k_eta, speed_limit, bounds (Table I). The rest are dom's choices (the paper gives none).
name: ppc
# Table I column: task_a | task_b | task_c (values in control_plugins/performance.py TABLE_I), or per axis
# {x: [mu0, mu_inf, alpha], y: [...], z: [...]} in m, m, 1/s. A task selects its column with an override,
# e.g. `controller.bounds=task_b` on the command line or in that task's experiment config.
bounds: ${task.ppc_bounds}  # the task's column by default
delta: 1.0
k1: 2.0          # K1 = k1 I, 1/s
kz: 1.0          # Kz = kz I
k_eta: 0.5       # K_eta of eq. 19
speed_limit: 0.03  # rad/s per joint
damping: 0.001   # damped pseudo-inverse, m/rad
clip_eps: 0.02   # |xi| <= 1 - clip_eps; every clip is counted
start_outside: widen  # a stage starting outside its bounds: widen mu0 of those components (logged), or refuse
widen_margin: 0.1  # widened so that the start is at |xi| = 1 - widen_margin
adapt_gain: 0.001  # Gamma of eq. 21 (1 drifts at 10 Hz, see ppc.py)
leak: 0.001      # sigma-modification gamma, 1/s
prediction_step: 0.0  # composite prediction-error term off
min_motion: 0.0001
num_centres: 10  # RBF units, k-means over the calibration states
width: 1.0       # Gaussian width in x = [q; p] units (rad, m); null = median-distance rule
width_scale: 1.0
ridge: 0.001     # W(0) ridge least squares, relative to the data
seed: 0
