# PointNet++ keypoints: Key-Grid's encoder and loss with a plain decoder (no grid heatmap), the ablation
# that isolates the heatmap. Sizes default to Key-Grid's; see PointNet2KeypointNet for the arguments.
name: pointnet2
num_keypoints: 32
weights: null  # a checkpoint from tools/train_perception.py; null = untrained
device: cpu
