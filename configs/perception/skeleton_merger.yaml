# Skeleton Merger (Shi et al., CVPR 2021): keypoints whose pairwise segments (16 points each plus learned offsets)
# reconstruct the cloud under the composite Chamfer loss. Every argument of
# perception.skeleton_merger.SkeletonMergerExtractor and its network SkeletonMergerNet comes from their signatures
# (schema/perception/skeleton_merger); this file holds only what differs. The options are keygrid's
# (configs/perception/keygrid.yaml): perception_sizes@perception=paper|compact|fast, perception.model=<name>
# (e.g. skeleton_merger_fast with perception_sizes@perception=fast), perception.weights=<file>.
defaults:
  - /schema/perception/skeleton_merger@_here_
  - /perception_sizes@_here_: paper
  - optional /perception_sizes/skeleton_merger@_here_: ${perception_sizes@perception}
  - _self_
weights: ${dom_model_weights:${perception.model},${task.name},null}  # the model's file of the task; null = untrained
