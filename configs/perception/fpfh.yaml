# FPFH (Rusu et al., ICRA 2009), learning-free: the paper's descriptor baseline. Keypoints are tracked by
# matching each cloud's descriptors to a template's (the episode's or sequence's first cloud); see
# perception/fpfh.py. Evaluate with tools/eval_perception.py --extractor fpfh=config:fpfh.
name: fpfh
num_keypoints: 32
normal_neighbours: 16
radius: 0.015  # m: about 5 point spacings of a 2048-point sponge cloud
max_neighbours: 64
salient_fraction: 0.25
