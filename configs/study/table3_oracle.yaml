# The paper's Table III in simulation with the oracle's features (the upper bound for learned perception):
# 3 tasks x PPC, GMLC, G-DOOM x 20 seeds, the experiment defaults otherwise (configs/experiment.yaml).
name: table3_oracle
axes:                 # each an experiment override with its values; the grid is their product (first: slowest)
  task: [slit_open, square_grab, letter_shape]
  controller: [ppc, gmlc, gdoom]
  perception: [oracle]
seeds: 20             # trials per cell, seeds seed .. seed + seeds - 1 (the paper: 20 trials)
seed: 0
overrides: []         # experiment overrides for every cell, e.g. [duration_s=60]
