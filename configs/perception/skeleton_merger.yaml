# Skeleton Merger (Shi et al., CVPR 2021): keypoints whose pairwise segments (16 points each plus learned
# offsets) reconstruct the cloud under the composite Chamfer loss. See SkeletonMergerNet for the arguments.
name: skeleton_merger
num_keypoints: 32
weights: null  # a checkpoint from tools/train_perception.py; null = untrained
device: cpu
