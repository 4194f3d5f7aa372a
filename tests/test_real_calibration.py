"""tools/check_camera_calibration.py: the marker reprojection check of a calibration file (no extra needed)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from dom_tasks.real.calibration import CameraCalibration

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
import check_camera_calibration  # noqa: E402


def test_the_tool_passes_a_good_calibration_and_fails_a_bad_one(tmp_path, capsys):
    camera = np.eye(4)
    camera[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking down from 0.6 m
    camera[:3, 3] = [0.0, 0.0, 0.6]
    base = np.stack([np.eye(4), np.eye(4)])
    base[:, :3, :3] = np.diag([-1.0, -1.0, 1.0])
    base[0, :3, 3], base[1, :3, 3] = [-0.4, 0, 0], [0.4, 0, 0]
    calibration = CameraCalibration(camera, [[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]], 320, 240, base)
    tcp = np.array([[-0.37, 0.0, 0.1], [-0.35, 0.05, 0.12], [-0.38, -0.04, 0.09]])
    arms = [0, 1, 1]
    cell = np.einsum("nij,nj->ni", base[arms, :3, :3], tcp + [0, 0, 0.01]) + base[arms, :3, 3]
    pixels = calibration.project(cell)
    calibration.save(tmp_path / "camera.json")
    samples = {"marker_offset": [0, 0, 0.01],
               "samples": [{"arm": a, "tcp": [*t, 0, 0, 0], "pixel": list(p)}
                           for a, t, p in zip(arms, tcp, pixels, strict=True)]}
    (tmp_path / "samples.json").write_text(json.dumps(samples))
    assert check_camera_calibration.main([str(tmp_path / "camera.json"), str(tmp_path / "samples.json")]) == 0
    assert "max 0.00 px" in capsys.readouterr().out
    samples["samples"][1]["pixel"][0] += 4.0
    (tmp_path / "samples.json").write_text(json.dumps(samples))
    assert check_camera_calibration.main([str(tmp_path / "camera.json"), str(tmp_path / "samples.json")]) == 1
    assert "sample 1 (arm 1): 4.00 px" in capsys.readouterr().out
