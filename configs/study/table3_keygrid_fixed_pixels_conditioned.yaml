# The preset keygrid without its composite step (controller.prediction_step=0): PPC's damping and Kz chosen for
# learned features alone (docs/research/2026-12-17-surface-drift.md). study.seed=10 for the held-out seeds.
name: table3_keygrid_fixed_pixels_conditioned
axes:
  experiment: [keygrid]
  task: [slit_open, square_grab, letter_shape]
seeds: 5
seed: 0
# fem_time_budget_s: a FEM solve may take 30 s of wall time before it counts as failed (2 workers on a loaded 2-core CPU)
overrides: [controller.prediction_step=0.0, +task.env_kwargs.fem_time_budget_s=30]
