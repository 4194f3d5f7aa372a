"""tools/eval_perception.py end to end on a tiny synthetic dataset: a checkpoint and a learning-free config."""

import json
import os
import subprocess
import sys
from pathlib import Path

from perception.common.dataset import CloudDataset

ROOT = Path(__file__).resolve().parents[2]


def run_tool(*arguments):
    command = [sys.executable, str(ROOT / "tools" / "eval_perception.py"), "--threads", "1", *arguments]
    return subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=180,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})


def test_compares_a_checkpoint_and_fpfh_and_refuses_bad_specs(boxes, build_small, tmp_path):
    clouds = boxes(4, points=96, seed=2)
    data = CloudDataset(clouds=clouds, material_points=clouds, rest_material_points=clouds[0],
                        sequence=[0, 0, 1, 1]).save(tmp_path / "eval")
    checkpoint = tmp_path / "keygrid.pt"
    build_small("keygrid").save(checkpoint)
    done = run_tool("--data", str(data), "--out", str(tmp_path / "out"), "--extractor", f"small={checkpoint}",
                    "--extractor", "fpfh=config:fpfh")
    assert done.returncode == 0, done.stderr
    assert "fpfh: FPFHExtractor, learning-free" in done.stdout
    (result,) = (tmp_path / "out").iterdir()
    rows = json.loads((result / "results.json").read_text())["rows"]
    assert [row["extractor"] for row in rows] == ["small", "fpfh"]
    assert all(0 <= row["pck@20mm"] <= 1 and row["drift_mm"] >= 0 for row in rows)
    assert (result / "keypoints.png").stat().st_size > 1000
    for spec, message in (("nolabel", "LABEL=CHECKPOINT"), ("x=config:nope", "nope"),
                          (f"x={tmp_path / 'missing.pt'}", "no checkpoint")):
        done = run_tool("--data", str(data), "--out", str(tmp_path / "bad"), "--extractor", spec)
        assert done.returncode != 0 and message in done.stderr, (spec, done.stderr[-500:])
