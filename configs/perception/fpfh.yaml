# FPFH (Rusu et al., ICRA 2009), learning-free: the paper's descriptor baseline. Keypoints are tracked by matching
# each cloud's descriptors to a template's (the episode's or sequence's first cloud). Every argument of
# perception.fpfh.FPFHExtractor (radius in m: 0.015, about 5 point spacings of a 2048-point sponge cloud), typed and
# with its default, comes from its signature (schema/perception/fpfh). Evaluate with
# tools/eval_perception.py --extractor fpfh=config:fpfh.
defaults:
  - /schema/perception/fpfh@_here_
  - _self_
