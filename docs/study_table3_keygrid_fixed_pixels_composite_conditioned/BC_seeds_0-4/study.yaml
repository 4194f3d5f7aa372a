name: table3_keygrid_fixed_pixels_conditioned
axes:
  controller:
  - ppc_composite_conditioned
  task:
  - square_grab
  - letter_shape
  perception:
  - keygrid_fast_fixed_pixels
  filter:
  - kalman
seeds: 5
seed: 0
overrides:
- calibration.hold_steps=5
- cloud_sampling=fixed_pixels
- cloud_resamples=1
- +task.env_kwargs.fem_time_budget_s=30
