# Baseline: q_dot = sat(-Jhat^+ K e) through the calibrated (frozen) RBFNN Jacobian, no bounds.
name: pinv_p
gain: 2.0        # K, 1/s (= the paper's K1)
speed_limit: 0.03
damping: 0.001
num_centres: 10
width: 1.0
width_scale: 1.0
ridge: 0.001
seed: 0
