# keygrid_fast for fixed-pixel inputs (README "Fixed-pixel inputs"): the task's keygrid_fast_consistency model,
# 300 more steps on clouds collected with sampling=fixed_pixels, with the consistency (across pixel rankings) and
# temporal-smoothness terms, e.g.
#   python tools/collect.py task=<task> sampling=fixed_pixels out_dir=data/<task>_fixed_pixels
#   python tools/train_perception.py dataset=data/<task>_fixed_pixels/train.npz perception=keygrid_fast
#     perception.weights=models/perception/keygrid_fast_consistency_<task>.pt train.steps=300
#     train.consistency_weight=5 train.smoothness_weight=20
# Its checkpoint records that it reads fixed-pixel clouds (its input contract): cloud_sampling=null reads them,
# cloud_sampling=farthest_point is refused (force_contract=true runs it anyway).
defaults:
  - keygrid_fast
  - _self_
weights: ${dom_model_weights:${perception.model},${task.name},models/perception/keygrid_fast_fixed_pixels_${task.name}.pt}
