# Key-Grid with the compact encoder (configs/perception_sizes/compact.yaml) and half-width decoder: the same
# architecture and loss as `keygrid`, sized for a CPU control loop. Train with
#   python tools/train_perception.py perception=keygrid_compact dataset=data/<task>/train.npz
defaults:
  - /perception_sizes/compact@_here_
  - _self_
name: keygrid
num_keypoints: 32
model: null  # a model named in models/perception/manifest.json: its file of the task; null = the weights below
weights: ${dom_model_weights:${perception.model},${task.name},null}  # a checkpoint from tools/train_perception.py (<run dir>/extractor.pt); null = untrained
device: cpu
edge_mlp: [256, 128]
decoder: [[128, 128], [128, 128], [128, 64], [64, 64, 64]]
reconstruction_mlp: [64, 64, 64, 32, 16]
