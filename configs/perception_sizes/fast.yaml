# The smallest PointNet++ encoder (perception_sizes@perception=fast), for a CPU control loop at camera rate: three
# single-scale levels (256/64/16 centroids, 16 neighbours each) and narrow layers (tools/bench_perception.py
# measures it). Shared by the learned families; <family>/fast.yaml sizes each one's decoder to match.
# Encoder keys only: dom_experiments.loop.input_contract.encoder_size reads this file to name a checkpoint's size.
levels:
  - {centroids: 256, radii: [0.1], samples: [16], mlps: [[16, 16, 32]]}
  - {centroids: 64, radii: [0.2], samples: [16], mlps: [[32, 32, 64]]}
  - {centroids: 16, radii: [0.4], samples: [16], mlps: [[64, 64, 128]]}
propagation: [[64, 64], [64, 32], [32, 32]]
head: [32]
