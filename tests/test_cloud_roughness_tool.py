"""tools/bench_cloud_roughness.py: it runs a smooth motion and reports every preparation stage beside the
material, and the material moves more smoothly than any camera cloud of it."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_roughness_tool_reports_each_stage_and_the_material_is_the_smoothest():
    done = subprocess.run([sys.executable, str(ROOT / "tools" / "bench_cloud_roughness.py"), "--steps", "6",
                           "--resamples", "2", "--perception", "keygrid"], capture_output=True, text=True,
                          cwd=ROOT, timeout=600)
    assert done.returncode == 0, done.stderr
    values = {name.strip(): float(v) for name, v in re.findall(r"^(.+?)\s+centroid roughness\s+([\d.]+) mm$",
                                                                done.stdout, flags=re.M)}
    assert len(values) == 8 and "fixed pixels" in values, done.stdout
    material = values.pop("FEM material (all nodes)")
    assert all(material < v for v in values.values()), done.stdout
    keypoints = re.findall(r"^keygrid on (.+?)\s+keypoint roughness\s+([\d.]+) mm$", done.stdout, flags=re.M)
    assert [name for name, _ in keypoints] == ["farthest-point, first", "farthest-point, random",
                                               "mean of 2 farthest-point", "fixed pixels",
                                               "mean of 2 fixed-pixel rankings"], done.stdout
    assert all(float(value) > material for _, value in keypoints), done.stdout


def test_the_roughness_tool_refuses_too_few_steps():
    done = subprocess.run([sys.executable, str(ROOT / "tools" / "bench_cloud_roughness.py"), "--steps", "2"],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode != 0 and "--steps must be at least 3" in done.stderr
