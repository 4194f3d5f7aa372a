# PointNet++ keypoints: Key-Grid's encoder and loss with a plain decoder (no grid heatmap), the ablation
# that isolates the heatmap. Sizes default to Key-Grid's; see PointNet2KeypointNet for the arguments.
name: pointnet2
num_keypoints: 32
model: null  # a model named in models/perception/manifest.json: its file of the task; null = the weights below
weights: ${dom_model_weights:${perception.model},${task.name},null}  # a checkpoint from tools/train_perception.py; null = untrained
device: cpu
