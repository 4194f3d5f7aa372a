# The best Key-Grid pipeline, the preset keygrid (PPC conditioned for learned features, with the composite
# prediction-error step; configs/experiment/keygrid.yaml; docs/study.md), on the three tasks. study.seed=10 and
# study.seed=20: held-out seeds.
name: table3_keygrid_fixed_pixels_composite_conditioned
axes:
  experiment: [keygrid]
  task: [slit_open, square_grab, letter_shape]
seeds: 5
seed: 0
# fem_time_budget_s: a FEM solve may take 30 s of wall time before it counts as failed (2 workers on a loaded 2-core CPU)
overrides: [+task.env_kwargs.fem_time_budget_s=30]
