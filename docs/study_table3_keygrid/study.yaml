name: table3_keygrid
axes:
  task:
  - slit_open
  - square_grab
  - letter_shape
  controller:
  - ppc
  - gmlc
  - gdoom
  perception:
  - keygrid_fast_consistency
  filter:
  - kalman
seeds: 5
seed: 0
overrides:
- calibration.hold_steps=5
- +task.env_kwargs.fem_time_budget_s=30
