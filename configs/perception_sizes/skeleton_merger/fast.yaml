# Skeleton Merger's edge activations at the fast size: Key-Grid's edge widths (keygrid/fast.yaml).
edge_mlp: [128, 128]
