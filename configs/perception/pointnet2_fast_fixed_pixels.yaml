# pointnet2_fast for fixed-pixel inputs, trained as keygrid_fast_fixed_pixels's last stage (README "The three extractors
# at equal size, with the new training"): the task's committed pointnet2_fast model, 300 more steps on clouds collected
# with sampling=fixed_pixels, with the consistency (across pixel rankings) and temporal-smoothness terms, e.g.
#   python tools/train_perception.py dataset=data/<task>_fixed_pixels/train.npz perception=pointnet2_fast
#     perception.weights=models/perception/pointnet2_fast_<task>.pt train.steps=300
#     train.consistency_weight=5 train.smoothness_weight=20
# Its checkpoint records that it reads fixed-pixel clouds (its input contract): cloud_sampling=null reads them,
# cloud_sampling=farthest_point is refused (force_contract=true runs it anyway).
defaults:
  - pointnet2_fast
  - _self_
weights: ${dom_model_weights:${perception.model},${task.name},models/perception/pointnet2_fast_fixed_pixels_${task.name}.pt}
