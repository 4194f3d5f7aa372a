# PointNet++ keypoints: Key-Grid's encoder and loss with a plain decoder (no grid heatmap), the ablation that
# isolates the heatmap. Every argument of perception.pointnet2.PointNet2Extractor and its network
# PointNet2KeypointNet comes from their signatures (schema/perception/pointnet2); this file holds only what differs.
# The options are keygrid's (configs/perception/keygrid.yaml): perception_sizes@perception=paper|compact|fast,
# perception.model=<name> (e.g. pointnet2_fast with perception_sizes@perception=fast), perception.weights=<file>.
defaults:
  - /schema/perception/pointnet2@_here_
  - /perception_sizes@_here_: paper
  - optional /perception_sizes/pointnet2@_here_: ${perception_sizes@perception}
  - _self_
weights: ${dom_model_weights:${perception.model},${task.name},null}  # the model's file of the task; null = untrained
