"""Checkpoints that are not dom's are refused with their path and what was found; a checkpoint says which task's
data it was trained on (its input contract's task), and the caller can check that against the task it runs (issue 16,
finding D)."""

from pathlib import Path

import numpy as np
import pytest
import torch

import perception
from perception.common.input_contract import InputContract
from perception.common.learned import CHECKPOINT_FORMAT, V1_FORMAT, LearnedExtractor
from perception.common.training import TrainConfig, train

MODELS = Path(__file__).resolve().parents[2] / "models" / "perception"
TASKS = ("letter_shape", "slit_open", "square_grab")
FORCE = "pass perception.force_task_mismatch=true to run anyway"


def open_both_ways(path, build_small):
    """The two doors a checkpoint comes in by: ``LearnedExtractor.load`` and a plugin's ``weights=``."""
    yield lambda: LearnedExtractor.load(path)
    yield lambda: build_small("keygrid", weights=str(path))


@pytest.mark.parametrize(
    ("content", "found"),
    [
        (b"", r"an empty file \(0 bytes\)"),
        (b"hello, I am not a checkpoint\n", r"29 bytes that torch.load cannot read \(KeyError\), starting b'hello"),
        (b"PK\x03\x04truncated", r"13 bytes that torch.load cannot read \(RuntimeError\), starting b.PK"),
    ],
)
def test_files_torch_cannot_read_are_refused_with_their_path(tmp_path, build_small, content, found):
    path = tmp_path / "model.pt"
    path.write_bytes(content)
    for door in open_both_ways(path, build_small):
        with pytest.raises(ValueError, match=rf"not a dom checkpoint: {path}: {found}") as err:
            door()
        assert "weights_only" not in str(err.value) and err.value.__cause__ is None


@pytest.mark.parametrize(
    ("payload", "found"),
    [
        ({"a": np.zeros(3)}, "a torch file holding objects other than tensors and plain containers"),
        (torch.zeros(3), "a Tensor"),
        ({"weights": torch.zeros(3)}, r"a dict with keys \['weights'\] and no format"),
        ({"identity": {}, "net": {}, "optimiser": {}, "step": 1}, "a training run's checkpoint.pt .*extractor.pt"),
        ({"format": "dom.other.v9"}, "format 'dom.other.v9'"),
        ({"format": CHECKPOINT_FORMAT, "plugin": "keygrid"},
         r"a dom.learned_extractor.v2 file that lacks \['config', 'state_dict', 'contract'\]"),
    ],
)
def test_torch_files_that_are_not_extractor_checkpoints_are_refused(tmp_path, build_small, payload, found):
    path = tmp_path / "model.pt"
    torch.save(payload, path)
    for door in open_both_ways(path, build_small):
        with pytest.raises(ValueError, match=rf"not a dom checkpoint: {path}: {found}") as err:
            door()
        assert "weights_only" not in str(err.value)
    with pytest.raises(FileNotFoundError, match="no checkpoint at .*missing.pt"):
        LearnedExtractor.load(tmp_path / "missing.pt")


def test_a_checkpoint_records_its_task_and_the_caller_checks_it(tmp_path, build_small):
    build_small("keygrid").save(tmp_path / "anything.pt", dataset_hash="abc",
                                contract=InputContract(family="keygrid", task="letter_shape"))
    loaded = LearnedExtractor.load(tmp_path / "anything.pt")
    assert loaded.trained_on == "letter_shape" and loaded.dataset_hash == "abc"
    assert "letter_shape" in loaded.check_trained_for("letter_shape")
    with pytest.raises(ValueError, match=f"trained on letter_shape data, running slit_open; {FORCE}"):
        loaded.check_trained_for("slit_open")
    assert "slit_open" in loaded.check_trained_for("slit_open", force=True)
    loaded.save(tmp_path / "again.pt")  # a re-save keeps what it was trained on
    assert LearnedExtractor.load(tmp_path / "again.pt").trained_on == "letter_shape"


def test_training_records_the_task(tmp_path, build_small, boxes):
    extractor = build_small("pointnet2")
    train(extractor, boxes(4), TrainConfig(steps=1, batch_size=2, progress=False), tmp_path, dataset_hash="h",
          contract=InputContract(family="pointnet2", task="square_grab"))
    assert extractor.trained_on == "square_grab"
    assert LearnedExtractor.load(tmp_path / "extractor.pt").trained_on == "square_grab"


def legacy(tmp_path, build_small, name):
    """A checkpoint as they were written before the task was recorded (v1, no ``trained_on``), saved as ``name``."""
    build_small("keygrid").save(tmp_path / "new.pt", dataset_hash="abc")
    checkpoint = torch.load(tmp_path / "new.pt", weights_only=True)
    checkpoint["format"] = V1_FORMAT
    del checkpoint["contract"]
    torch.save(checkpoint, tmp_path / name)
    return LearnedExtractor.load(tmp_path / name)


def test_a_checkpoint_without_a_task_is_judged_by_its_file_name(tmp_path, build_small):
    named = legacy(tmp_path, build_small, "keygrid_fast_letter_shape.pt")
    assert named.trained_on is None
    assert "file name" in named.check_trained_for("letter_shape")
    with pytest.raises(ValueError, match=rf"keygrid_fast_letter_shape.pt records no task.*<config>_<task>.pt.*"
                                         rf"not trained for slit_open.*{FORCE}"):
        named.check_trained_for("slit_open")
    assert "slit_open" in named.check_trained_for("slit_open", force=True)
    anonymous = legacy(tmp_path, build_small, "extractor.pt")  # a run directory's output: no convention to read
    assert "unknown" in anonymous.check_trained_for("slit_open")


def test_extractors_without_training_data_pass_any_task(build_small):
    assert "not trained" in perception.make("oracle").check_trained_for("slit_open")
    assert "untrained" in build_small("keygrid").check_trained_for("slit_open")


def test_committed_models_load_and_match_the_task_in_their_name():
    models = sorted(MODELS.glob("*.pt"))
    assert len(models) >= 10
    for path in models:
        task = next(t for t in TASKS if path.stem.endswith("_" + t))
        extractor = LearnedExtractor.load(path)
        assert extractor.dataset_hash
        other = next(t for t in TASKS if t != task)
        assert extractor.trained_on == task and "recorded" in extractor.check_trained_for(task)
        with pytest.raises(ValueError, match=f"trained on {task} data, running {other}"):
            extractor.check_trained_for(other)
