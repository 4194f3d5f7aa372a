"""Key-Grid (Hou et al., NeurIPS 2024): keypoints learned by reconstructing the cloud from a grid heatmap of
the keypoint skeleton; the paper's perception. Selected by ``perception=keygrid`` (paper size; with
``perception_sizes@perception=compact`` or ``fast``, the CPU control-loop size)."""

from perception.keygrid.keygrid import KeyGridExtractor, KeyGridNet

__all__ = ["KeyGridExtractor", "KeyGridNet"]
