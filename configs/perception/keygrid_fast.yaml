# Key-Grid with the fast encoder (configs/perception_sizes/fast.yaml) and a narrow decoder: the same
# architecture and loss as `keygrid`, sized for the 25 ms CPU budget. Train with
#   python tools/train_perception.py perception=keygrid_fast dataset=data/<task>/train.npz
defaults:
  - /perception_sizes/fast@_here_
  - _self_
name: keygrid
num_keypoints: 32
model: null  # a model named in models/perception/manifest.json: its file of the task; null = the weights below
weights: ${dom_model_weights:${perception.model},${task.name},models/perception/keygrid_fast_${task.name}.pt}  # the committed model of the task (README); null = untrained
device: cpu
edge_mlp: [128, 128]
decoder: [[64, 64], [64, 64], [64, 32, 32]]
reconstruction_mlp: [32, 32, 16]
