"""FPFH (Rusu et al., ICRA 2009): learning-free descriptor keypoints tracked by matching; the paper's
descriptor baseline. Selected by ``perception=fpfh``."""

from perception.fpfh.fpfh import FPFHExtractor, pair_features

__all__ = ["FPFHExtractor", "pair_features"]
