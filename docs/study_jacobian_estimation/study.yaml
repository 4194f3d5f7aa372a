name: jacobian_estimation
axes:
  task:
  - slit_open
  - square_grab
  - letter_shape
  experiment:
  - oracle
  - oracle_exact
  - oracle_gmlc
  - keygrid
  - keygrid_exact
  - keygrid_gmlc
seeds: 5
seed: 0
overrides:
- +task.env_kwargs.fem_time_budget_s=30
