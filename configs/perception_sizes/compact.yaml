# The compact PointNet++ MSG encoder (perception_sizes@perception=compact): half the centroids of the paper's
# levels (512/128/32/8) and half the channels, for CPU control loops (tools/bench_perception.py measures it).
# Shared by the learned families; <family>/compact.yaml sizes each one's decoder to match.
# Encoder keys only: dom_experiments.loop.input_contract.encoder_size reads this file to name a checkpoint's size.
levels:
  - {centroids: 512, radii: [0.05, 0.1], samples: [16, 32], mlps: [[8, 8, 16], [16, 16, 32]]}
  - {centroids: 128, radii: [0.1, 0.2], samples: [16, 32], mlps: [[32, 32, 64], [32, 48, 64]]}
  - {centroids: 32, radii: [0.2, 0.4], samples: [16, 32], mlps: [[64, 98, 128], [64, 98, 128]]}
  - {centroids: 8, radii: [0.4, 0.8], samples: [16, 32], mlps: [[128, 128, 256], [128, 192, 256]]}
propagation: [[128, 128], [128, 128], [128, 64], [64, 64, 64]]
head: [64]
