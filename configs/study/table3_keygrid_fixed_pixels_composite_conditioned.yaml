# table3_keygrid_fixed_pixels_conditioned with the composite prediction-error step as well
# (configs/controller/ppc_composite_conditioned.yaml; README, Study). study.seed=10 and study.seed=20: held-out seeds.
name: table3_keygrid_fixed_pixels_composite_conditioned
axes:
  controller: [ppc_composite_conditioned]
  task: [slit_open, square_grab, letter_shape]
  perception: [keygrid_fast_fixed_pixels]
  filter: [kalman]
seeds: 5
seed: 0
# fem_time_budget_s: a FEM solve may take 30 s of wall time before it counts as failed (2 workers on a loaded 2-core CPU)
overrides: [calibration.hold_steps=5, cloud_sampling=fixed_pixels, cloud_resamples=1, +task.env_kwargs.fem_time_budget_s=30]
