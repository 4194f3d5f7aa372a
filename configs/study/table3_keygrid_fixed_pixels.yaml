# Table III with Key-Grid read through fixed pixels (docs/research/2026-12-17-fixed-pixels.md), the paper's PPC
# constants and the two baselines with theirs: a grid over the presets keygrid_paper_ppc, keygrid_gmlc and
# keygrid_gdoom (configs/experiment/: models/perception/keygrid_fast_fixed_pixels_<task>.pt, one pixel ranking per
# reading, the Kalman filter, calibration velocities held 5 control periods). study.seeds=5 for a quicker first look;
# study.seed=10 for seeds no earlier study had shown. The method axis first: the PPC cells of all three tasks
# finish first.
name: table3_keygrid_fixed_pixels
axes:
  experiment: [keygrid_paper_ppc, keygrid_gmlc, keygrid_gdoom]
  task: [slit_open, square_grab, letter_shape]
seeds: 20
seed: 0
# fem_time_budget_s: a FEM solve may take 30 s of wall time before it counts as failed (2 workers on a loaded 2-core CPU)
overrides: [+task.env_kwargs.fem_time_budget_s=30]
