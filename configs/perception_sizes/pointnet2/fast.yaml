# pointnet2's decoder at the fast size: Key-Grid's (keygrid/fast.yaml), which it has no edge weights of.
decoder: [[64, 64], [64, 64], [64, 32, 32]]
reconstruction_mlp: [32, 32, 16]
