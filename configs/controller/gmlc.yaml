# Baseline 1 (Yu et al., T-RO): offline RBF Jacobian + online window/task-error learning + box-constrained QP.
# Authors' values: gain, error_limit (0.2/8 m per point), lambda_gain, window_time, iterations, task_gain,
# speed_floor, max_feature_speed. dom's: prediction_step (normalised, see gmlc.py), speed_limit (the paper's).
name: gmlc
gain: 1.0             # v_ref = -gain e_lim, 1/s
error_limit: 0.025    # per-keypoint norm limit of e, m
lambda_gain: 0.1      # lambda = lambda_gain |e_lim|
window_time: 2.0      # sliding window of (p_dot, q_dot) pairs, s
prediction_step: 1.0  # normalised gradient step of the window prediction loss, per iteration, in (0, 2)
iterations: 5         # gradient iterations per control step
task_gain: 1.0        # W += dt task_gain theta e_lim q_dot^T, 1/rad^2
speed_floor: 0.01     # |p_dot| normalisation floor, m/s
max_feature_speed: 0.3  # faster motions are not learned from, m/s
min_motion: null      # normalised-step regulariser, rad/m; null = from the calibration motions
speed_limit: 0.03     # rad/s per joint (box constraint of the QP)
num_centres: 10       # RBF units, k-means over the calibration states (shared estimator with ppc)
width: 1.0            # Gaussian width in x = [q; p] units (rad, m)
width_scale: 1.0
ridge: 0.001          # offline W ridge least squares, relative to the data
seed: 0
