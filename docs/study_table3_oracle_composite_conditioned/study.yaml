name: table3_oracle
axes:
  task:
  - slit_open
  - square_grab
  - letter_shape
  controller:
  - ppc_composite_conditioned
  perception:
  - oracle
seeds: 5
seed: 0
overrides: []
