# Issue 35's study: how much of each method's error is the Jacobian's estimation and how much perception.
# 3 tasks x {PPC, PPC with the FEM's exact Jacobian, GMLC} x {the oracle's features, Key-Grid (the keygrid pipeline)}
# x seeds 0-4; every trial also scores the controllers' Jacobian estimates against the exact one (jacobian_every).
# Results and the command: docs/jacobian.md.
name: jacobian_estimation
axes:
  task: [slit_open, square_grab, letter_shape]
  experiment: [oracle, oracle_exact, oracle_gmlc, keygrid, keygrid_exact, keygrid_gmlc]
seeds: 5
seed: 0
# fem_time_budget_s: a FEM solve may take 30 s of wall time before it counts as failed (2 workers on a loaded 2-core CPU)
overrides: [+task.env_kwargs.fem_time_budget_s=30]
