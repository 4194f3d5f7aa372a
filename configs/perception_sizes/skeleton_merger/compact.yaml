# Skeleton Merger's edge activations at the compact size: Key-Grid's edge widths (keygrid/compact.yaml).
edge_mlp: [256, 128]
