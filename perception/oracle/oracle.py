"""The oracle extractor: ground-truth material points, the upper bound for every learned extractor."""

from __future__ import annotations

import torch

from perception.common.extractor import KeypointExtractor
from perception.registry import register


@register("oracle")
class OracleExtractor(KeypointExtractor):
    """Returns the simulator's material points unchanged: ``(K, 3) -> (K, 3)``, metres.

    Its input is the privileged observation entry ``material_points`` (positions of fixed FEM nodes), not
    the camera cloud; only configs that name ``perception=oracle`` use it.

    Args:
        num_keypoints: how many material points the task exposes (K).
    """

    input_key = "material_points"

    def __init__(self, num_keypoints: int = 32):
        self.num_keypoints = num_keypoints

    def extract_batch(self, cloud: torch.Tensor) -> torch.Tensor:
        if cloud.shape[1] != self.num_keypoints:
            raise ValueError(f"oracle expects {self.num_keypoints} material points, got {cloud.shape[1]}")
        return cloud
