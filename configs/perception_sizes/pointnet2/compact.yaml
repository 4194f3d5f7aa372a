# pointnet2's decoder at the compact size: Key-Grid's (keygrid/compact.yaml), which it has no edge weights of.
decoder: [[128, 128], [128, 128], [128, 64], [64, 64, 64]]
reconstruction_mlp: [64, 64, 64, 32, 16]
