# Table III with the committed fast Key-Grid model trained with the sampling-consistency term
# (perception.model=keygrid_fast_consistency: models/perception/keygrid_fast_consistency_<task>.pt, docs/research/2026-12-17-sampling-consistency.md) and the Kalman feature
# filter, each calibration velocity held 5 control periods (docs/experiments.md, Feature filter: with learned keypoint noise
# the one-period calibration diverges). study.seeds=5 for a quicker first look.
name: table3_keygrid
axes:
  task: [slit_open, square_grab, letter_shape]
  controller: [ppc, gmlc, gdoom]
  perception: [keygrid]
  filter: [kalman]
seeds: 20
seed: 0
overrides: [perception_sizes@perception=fast, perception.model=keygrid_fast_consistency, calibration.hold_steps=5]
