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
seeds: 20
seed: 0
overrides:
- +task.env_kwargs.fem_time_budget_s=30
