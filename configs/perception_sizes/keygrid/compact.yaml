# Key-Grid's decoder at the compact size: half the paper's widths (edge weights, feature propagation, reconstruction).
edge_mlp: [256, 128]
decoder: [[128, 128], [128, 128], [128, 64], [64, 64, 64]]
reconstruction_mlp: [64, 64, 64, 32, 16]
