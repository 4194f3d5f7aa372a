# Table III with Key-Grid read through fixed pixels (README, Perception, "Fixed-pixel inputs"): the models
# fine-tuned on fixed-pixel clouds (models/perception/keygrid_fast_fixed_pixels_<task>.pt), one pixel ranking per
# reading (the loop's 100 ms budget), otherwise as table3_keygrid (Kalman filter, calibration velocities held 5
# control periods). study.seeds=5 for a quicker first look; study.seed=10 for the seeds the README had not shown.
# The controller axis first: the PPC cells of all three tasks finish first.
name: table3_keygrid_fixed_pixels
axes:
  controller: [ppc, gmlc, gdoom]
  task: [slit_open, square_grab, letter_shape]
  perception: [keygrid_fast_fixed_pixels]
  filter: [kalman]
seeds: 20
seed: 0
# fem_time_budget_s: a FEM solve may take 30 s of wall time before it counts as failed (2 workers on a loaded 2-core CPU)
overrides: [calibration.hold_steps=5, cloud_sampling=fixed_pixels, cloud_resamples=1, +task.env_kwargs.fem_time_budget_s=30]
