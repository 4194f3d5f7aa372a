# `skeleton_merger` with the encoder of keygrid_fast: the comparison at equal encoder size.
defaults:
  - /perception_sizes/fast@_here_
  - _self_
name: skeleton_merger
num_keypoints: 32
model: null  # a model named in models/perception/manifest.json: its file of the task; null = the weights below
weights: ${dom_model_weights:${perception.model},${task.name},null}  # a checkpoint from tools/train_perception.py; null = untrained
device: cpu
edge_mlp: [128, 128]
