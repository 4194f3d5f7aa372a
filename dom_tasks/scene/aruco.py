"""An ArUco marker lying on the table (Task A's goal), generated at run time, and its detector.

The marker texture comes from OpenCV's ``cv2.aruco`` (no asset files). :func:`marker_texture` returns the
RGBA image to put on a plane; :func:`detect_marker` runs OpenCV's detector on a camera RGB frame.
"""

from __future__ import annotations

import numpy as np

DICTIONARY = "DICT_4X4_50"
BORDER_FRACTION = 1 / 6  # white quiet zone around the black border, as a fraction of the marker side


def marker_texture(marker_id: int, pixels: int = 120) -> np.ndarray:
    """RGBA uint8 image ``(P, P, 4)`` of marker ``marker_id`` with a white quiet zone around it.

    The image is mirrored left-right because SAPIEN maps a plane's texture mirrored when seen from above.
    """
    cv2 = _cv2()
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICTIONARY))
    if not 0 <= marker_id < dictionary.bytesList.shape[0]:
        raise ValueError(f"marker_id must be in [0, {dictionary.bytesList.shape[0]}), got {marker_id}")
    marker = cv2.aruco.generateImageMarker(dictionary, marker_id, pixels, borderBits=1)
    pad = round(pixels * BORDER_FRACTION)
    grey = np.pad(marker, pad, constant_values=255)[:, ::-1]
    return np.ascontiguousarray(np.dstack([grey, grey, grey, np.full_like(grey, 255)]))


def detect_marker(rgb: np.ndarray, marker_id: int) -> bool:
    """Whether OpenCV finds marker ``marker_id`` in an RGB uint8 frame ``(H, W, 3)``."""
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected an RGB frame (H, W, 3), got {rgb.shape}")
    cv2 = _cv2()
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICTIONARY))
    detector = cv2.aruco.ArucoDetector(dictionary, cv2.aruco.DetectorParameters())
    _, ids, _ = detector.detectMarkers(cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2GRAY))
    return ids is not None and marker_id in ids.ravel()


def _cv2():
    """OpenCV, imported on first use: only Task A needs it, so the other tasks run where it is missing."""
    import cv2

    return cv2
