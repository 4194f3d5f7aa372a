"""tools/train_perception.py end to end on a tiny synthetic dataset: trains, saves, resumes."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from perception.common.dataset import CloudDataset, file_hash
from perception.common.learned import LearnedExtractor

ROOT = Path(__file__).resolve().parents[2]
SMALL = [
    "perception.num_keypoints=4",
    "perception.levels=[{centroids:16,radii:[0.5],samples:[8],mlps:[[16]]},"
    "{centroids:4,radii:[1.0],samples:[4],mlps:[[16]]}]",
    "perception.propagation=[[16],[16]]", "perception.head=[16]", "perception.edge_mlp=[16]",
    "perception.decoder=[[16],[16]]", "perception.reconstruction_mlp=[16]", "perception.grid_shape=[4,4,2]",
    "train.batch_size=2", "train.progress=false", "train.log_every=1", "train.device=cpu",
]


def run_tool(*overrides):
    command = [sys.executable, str(ROOT / "tools" / "train_perception.py"), *SMALL, *overrides]
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_trains_saves_and_resumes(boxes, tmp_path):
    dataset = CloudDataset(clouds=boxes(4, points=48), material_points=boxes(4, points=10), config={"n": 4})
    path = dataset.save(tmp_path / "data")
    run_dir = tmp_path / "run"
    run_tool(f"dataset={path}", "train.steps=2", f"hydra.run.dir={run_dir}")
    out = run_tool(f"dataset={path}", "train.steps=3", f"hydra.run.dir={run_dir}")
    assert "at step 3" in out
    extractor = LearnedExtractor.load(run_dir / "extractor.pt")
    assert extractor.plugin_name == "keygrid" and extractor.dataset_hash == file_hash(path)
    assert extractor(dataset.clouds).shape == (4, 4, 3) and np.isfinite(extractor(dataset.clouds)).all()
    assert (run_dir / "log.csv").read_text().count("\n") == 4  # header and steps 1-3


def test_a_collected_dataset_records_its_task_and_trains_with_the_consistency_term(boxes, tmp_path):
    """A dataset from tools/collect.py names its env; the checkpoint records the task (composed inside the tool's
    own Hydra app), and its subsets feed train.consistency_weight."""
    clouds = boxes(4, points=48)
    dataset = CloudDataset(clouds=clouds, material_points=boxes(4, points=10), subsets=clouds[:, None, ::-1],
                           config={"generating_config": {"env_id": "DOM-SquareGrab-v1"}})
    path = dataset.save(tmp_path / "data")
    out = run_tool(f"dataset={path}", "train.steps=2", "train.consistency_weight=1.0",
                   f"hydra.run.dir={tmp_path / 'run'}")
    assert "of task square_grab" in out
    assert LearnedExtractor.load(tmp_path / "run" / "extractor.pt").trained_on == "square_grab"
    assert "consistency" in (tmp_path / "run" / "log.csv").read_text().splitlines()[0]
