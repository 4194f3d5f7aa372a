"""A checkpoint records its input contract (issue 32, item 4): what its network was trained to read. Checked at
construction, kept through save and load (plain values: ``weights_only=True`` reads them), refused when it is of
another family than the network; a v1 file (before the contract) reads as its task alone."""

import pytest
import torch

from perception.common.input_contract import InputContract
from perception.common.learned import V1_FORMAT, LearnedExtractor

FULL = InputContract(family="keygrid", task="slit_open", sampling="fixed_pixels", points=2048, resamples=1,
                     size="custom")


@pytest.mark.parametrize(("field", "value", "message"), [
    ("family", "", "family must be a plugin name"),
    ("task", 3, "task must be a task name"),
    ("sampling", "voxels", r"sampling must be one of \('farthest_point', 'fixed_pixels'\) or None, got 'voxels'"),
    ("points", 0, "points must be a positive integer or None, got 0"),
    ("resamples", True, "resamples must be a positive integer or None, got True"),
    ("size", "huge", r"size must be one of \('fast', 'compact', 'paper', 'custom'\) or None, got 'huge'"),
])
def test_every_field_is_checked(field, value, message):
    with pytest.raises(ValueError, match=message):
        InputContract(**{**FULL.as_dict(), field: value})


def test_a_mapping_with_unknown_keys_is_refused_naming_its_source():
    with pytest.raises(ValueError, match="model.pt: the input contract must be a mapping of"):
        InputContract.from_dict({**FULL.as_dict(), "colour": "red"}, "model.pt")
    with pytest.raises(ValueError, match="model.pt: input contract: points must be"):
        InputContract.from_dict({**FULL.as_dict(), "points": -1}, "model.pt")


def test_the_contract_is_saved_and_loaded_as_plain_values(tmp_path, build_small):
    build_small("keygrid").save(tmp_path / "model.pt", dataset_hash="abc", contract=FULL)
    assert torch.load(tmp_path / "model.pt", weights_only=True)["contract"] == FULL.as_dict()
    loaded = LearnedExtractor.load(tmp_path / "model.pt")
    assert loaded.contract == FULL and loaded.trained_on == "slit_open"
    loaded.save(tmp_path / "again.pt")  # a re-save keeps it
    assert LearnedExtractor.load(tmp_path / "again.pt").contract == FULL


def test_an_untrained_network_saves_a_contract_of_its_family_alone(tmp_path, build_small):
    assert build_small("pointnet2").contract is None
    build_small("pointnet2").save(tmp_path / "model.pt")
    assert LearnedExtractor.load(tmp_path / "model.pt").contract == InputContract(family="pointnet2")


def test_a_contract_of_another_family_is_refused(tmp_path, build_small):
    with pytest.raises(ValueError, match="a keygrid network cannot record the input contract of a pointnet2 one"):
        build_small("keygrid").save(tmp_path / "model.pt", contract=InputContract(family="pointnet2"))
    build_small("keygrid").save(tmp_path / "model.pt", contract=FULL)
    checkpoint = torch.load(tmp_path / "model.pt", weights_only=True)
    checkpoint["contract"]["family"] = "pointnet2"
    torch.save(checkpoint, tmp_path / "planted.pt")
    with pytest.raises(ValueError, match="planted.pt: holds a 'keygrid' network whose input contract is of family"):
        LearnedExtractor.load(tmp_path / "planted.pt")


def test_a_v1_checkpoint_reads_as_its_task_alone(tmp_path, build_small):
    build_small("keygrid").save(tmp_path / "model.pt", contract=FULL)
    checkpoint = torch.load(tmp_path / "model.pt", weights_only=True)
    checkpoint["format"] = V1_FORMAT
    checkpoint["trained_on"] = checkpoint.pop("contract")["task"]
    torch.save(checkpoint, tmp_path / "old.pt")
    assert LearnedExtractor.load(tmp_path / "old.pt").contract == InputContract(family="keygrid", task="slit_open")
