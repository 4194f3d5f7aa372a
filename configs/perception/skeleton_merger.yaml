# Skeleton Merger (Shi et al., CVPR 2021): keypoints whose pairwise segments (16 points each plus learned
# offsets) reconstruct the cloud under the composite Chamfer loss. See SkeletonMergerNet for the arguments.
name: skeleton_merger
num_keypoints: 32
model: null  # a model named in models/perception/manifest.json: its file of the task; null = the weights below
weights: ${dom_model_weights:${perception.model},${task.name},null}  # a checkpoint from tools/train_perception.py; null = untrained
device: cpu
