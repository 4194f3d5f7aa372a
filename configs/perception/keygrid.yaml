# Key-Grid (Hou et al., NeurIPS 2024): the paper's extractor. Network sizes default to the paper's
# (PointNet++ MSG 1024/256/64/16 centroids, 16 x 16 x 8 grid, nu 2.5e-3, M/K 1.4); override any
# KeyGridNet argument here or on the command line (levels, propagation, head, edge_mlp, decoder,
# reconstruction_mlp, grid_shape, nu, fps_ratio). Train with tools/train_perception.py.
name: keygrid
num_keypoints: 32
model: null  # a model named in models/perception/manifest.json: its file of the task; null = the weights below
weights: ${dom_model_weights:${perception.model},${task.name},null}  # a checkpoint from tools/train_perception.py (<run dir>/extractor.pt); null = untrained
device: cpu
