# Key-Grid's decoder at the fast size: three propagation levels to match the fast encoder, narrow layers.
edge_mlp: [128, 128]
decoder: [[64, 64], [64, 64], [64, 32, 32]]
reconstruction_mlp: [32, 32, 16]
