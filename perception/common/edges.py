"""Keypoint pairs: the ``K(K-1)/2`` edges of a complete keypoint graph, as Key-Grid and Skeleton Merger use them."""

from __future__ import annotations

import torch


def edge_index(num_keypoints: int, device: torch.device | str | None = None) -> torch.Tensor:
    """Pairs ``(2, K(K-1)/2)`` (int64) of keypoint indices ``i < j`` in row-major order."""
    return torch.triu_indices(num_keypoints, num_keypoints, offset=1, device=device)
