# `pointnet2` (Key-Grid without the grid heatmap) at the sizes of keygrid_fast: the ablation at equal size.
defaults:
  - /perception_sizes/fast@_here_
  - _self_
name: pointnet2
num_keypoints: 32
model: null  # a model named in models/perception/manifest.json: its file of the task; null = the weights below
weights: ${dom_model_weights:${perception.model},${task.name},null}  # a checkpoint from tools/train_perception.py; null = untrained
device: cpu
decoder: [[64, 64], [64, 64], [64, 32, 32]]
reconstruction_mlp: [32, 32, 16]
