# table3_keygrid_fixed_pixels with PPC's damping and Kz chosen for learned features (configs/controller/
# ppc_conditioned.yaml; README, Perception, "Where the drift goes"). study.seed=10 for the held-out seeds.
name: table3_keygrid_fixed_pixels_conditioned
axes:
  controller: [ppc_conditioned]
  task: [slit_open, square_grab, letter_shape]
  perception: [keygrid_fast_fixed_pixels]
  filter: [kalman]
seeds: 5
seed: 0
# fem_time_budget_s: a FEM solve may take 30 s of wall time before it counts as failed (2 workers on a loaded 2-core CPU)
overrides: [calibration.hold_steps=5, cloud_sampling=fixed_pixels, cloud_resamples=1, +task.env_kwargs.fem_time_budget_s=30]
