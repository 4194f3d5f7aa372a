"""Every saver of dom writes atomically (:func:`dom_tasks.common.atomic_files.write_atomically`): checkpoints,
datasets, episodes and results alike. A write that fails leaves what was there before and no temporary file."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
import torch

from control_plugins.gdoom.dynamics import GraphDynamicsConfig, KeypointGraphDynamics
from control_plugins.gdoom.motion_data import MotionSequences
from dom_tasks.common.atomic_files import FILE_MODE, write_atomically

ROOT = Path(__file__).resolve().parents[1]
SAVERS = {("torch", "save"): 1, ("np", "savez"): 0, ("np", "savez_compressed"): 0}
"""A saving call -> the position of its file argument."""


def direct_saves(package: str) -> list[str]:
    """``file:line`` of each ``torch.save`` / ``np.savez*`` in ``package`` whose file is not the open file a
    :func:`write_atomically` writer gets (a lambda's ``file``)."""
    found = []
    for path in sorted((ROOT / package).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                    and isinstance(node.func.value, ast.Name):
                position = SAVERS.get((node.func.value.id, node.func.attr))
                if position is not None and not (len(node.args) > position and isinstance(node.args[position], ast.Name)
                                                 and node.args[position].id == "file"):
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    return found


@pytest.mark.parametrize("package", ["dom_tasks", "perception", "control_plugins", "dom_experiments"])
def test_no_saver_writes_a_file_in_place(package):
    assert direct_saves(package) == []


def test_the_checker_catches_a_save_in_place(tmp_path, monkeypatch):
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "bad.py").write_text("torch.save(state, path)\nnp.savez(path, a=a)\n"
                                            "write_atomically(path, lambda file: np.savez(file, a=a))\n")
    monkeypatch.setitem(globals(), "ROOT", tmp_path)
    assert direct_saves("pkg") == ["pkg/bad.py:1", "pkg/bad.py:2"]


def _failing_after_a_partial_write(file):
    file.write(b"half")
    raise RuntimeError("killed")


def test_a_failed_write_leaves_the_previous_file_and_no_temporary(tmp_path):
    target = tmp_path / "checkpoint.pt"
    write_atomically(target, lambda file: torch.save({"step": 1}, file))
    with pytest.raises(RuntimeError, match="killed"):
        write_atomically(target, _failing_after_a_partial_write)
    assert torch.load(target, weights_only=True) == {"step": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.pt"]
    assert target.stat().st_mode & 0o777 == FILE_MODE


def test_a_gdoom_checkpoint_interrupted_while_saving_keeps_the_old_one(tmp_path, monkeypatch):
    model = KeypointGraphDynamics(GraphDynamicsConfig(num_keypoints=2, dt=0.1))
    path = tmp_path / "gdoom.pt"
    model.save(path)
    saved = path.read_bytes()
    monkeypatch.setattr(torch, "save", lambda obj, file: _failing_after_a_partial_write(file))
    with pytest.raises(RuntimeError, match="killed"):
        model.save(path)
    assert path.read_bytes() == saved
    assert [p.name for p in tmp_path.iterdir()] == ["gdoom.pt"]
    monkeypatch.undo()
    assert KeypointGraphDynamics.load(path).config == model.config


def test_motion_data_is_saved_under_the_name_numpy_would_give(tmp_path):
    data = MotionSequences(q=np.zeros((1, 3, 12)), q_dot=np.zeros((1, 2, 12)), p=np.zeros((1, 3, 18)), dt=0.1)
    data.save(tmp_path / "motions")  # np.savez's own rule: .npz appended
    assert [p.name for p in tmp_path.iterdir()] == ["motions.npz"]
    assert MotionSequences.load(tmp_path / "motions.npz").p.shape == (1, 3, 18)
