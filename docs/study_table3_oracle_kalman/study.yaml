name: table3_oracle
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
  - oracle
  filter:
  - kalman
seeds: 5
seed: 0
overrides:
- +task.env_kwargs.fem_time_budget_s=30
