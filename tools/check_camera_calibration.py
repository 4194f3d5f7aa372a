"""Check a camera calibration (dom_tasks/real): the reprojection error of a marker held at known TCP poses.

    python tools/check_camera_calibration.py calibration.json samples.json [--max-error-px 3]

``samples.json``: ``{"marker_offset": [x, y, z], "samples": [{"arm": 0, "tcp": [x, y, z, rx, ry, rz],
"pixel": [u, v]}, ...]}``: per sample the arm holding the marker (0 left, 1 right), its TCP pose as ur_rtde's
``getActualTCPPose()`` gives it (m, rad; base frame) and the marker's centre in the colour image (px), or instead of
``pixel`` an ``"image"`` (a PNG of the colour frame) and ``"marker_id"``, detected with OpenCV's ArUco detector.
``marker_offset``: the marker's centre from the TCP in the base frame, m. Prints each error and their mean and
maximum (px); exits 1 when the maximum is above ``--max-error-px``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from dom_tasks.real.calibration import CameraCalibration, reprojection_errors


def marker_centre(image: Path, marker_id: int) -> np.ndarray:
    """(2,) px: the centre of ArUco marker ``marker_id`` (``DICT_4X4_50``) in a colour image."""
    import cv2

    grey = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
    if grey is None:
        raise ValueError(f"{image}: not an image")
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50),
                                       cv2.aruco.DetectorParameters())
    corners, ids, _ = detector.detectMarkers(grey)
    if ids is None or marker_id not in ids.ravel():
        raise ValueError(f"{image}: marker {marker_id} not found")
    return corners[list(ids.ravel()).index(marker_id)][0].mean(axis=0) + 0.5  # OpenCV's corner centres -> dom's


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("calibration", type=Path)
    parser.add_argument("samples", type=Path)
    parser.add_argument("--max-error-px", type=float, default=3.0)
    args = parser.parse_args(argv)
    calibration = CameraCalibration.load(args.calibration)
    record = json.loads(args.samples.read_text())
    samples = record["samples"]
    pixels = [np.asarray(s["pixel"], float) if "pixel" in s
              else marker_centre(args.samples.parent / s["image"], int(s["marker_id"])) for s in samples]
    check = reprojection_errors(calibration, [s["arm"] for s in samples], [s["tcp"][:3] for s in samples],
                                np.stack(pixels), record.get("marker_offset", (0.0, 0.0, 0.0)))
    for index, error in enumerate(check.errors):
        print(f"sample {index} (arm {samples[index]['arm']}): {error:.2f} px")
    print(f"reprojection error: mean {check.mean:.2f} px, max {check.max:.2f} px (allowed {args.max_error_px} px)")
    return 0 if check.max <= args.max_error_px else 1


if __name__ == "__main__":
    sys.exit(main())
