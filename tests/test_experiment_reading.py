"""The experiment reads a network's inputs as its checkpoint says they were made (issue 32, item 4): each contract
field is refused when an experiment setting contradicts it, accepted when equal or not recorded, taken from the
checkpoint where the setting is null, and run anyway with ``force_contract``; checked at the door, in seconds."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import perception
from dom_experiments.config import group_config
from dom_experiments.loop.features import FeatureReader
from dom_experiments.loop.input_contract import encoder_size, reading_of, training_contract
from dom_experiments.loop.runner import make_extractor
from perception.common.dataset import CloudDataset
from perception.common.input_contract import InputContract

FILE = Path("models/perception/some_model.pt")
CONTRACT = InputContract(family="keygrid", task="slit_open", sampling="fixed_pixels", points=1024, resamples=2)
RECORDED = {"cloud_sampling": "fixed_pixels", "cloud_resamples": 2}
OTHER = {"cloud_sampling": "farthest_point", "cloud_resamples": 8}


def extractor(contract=CONTRACT):
    """What :func:`reading_of` reads of an extractor: its contract and file."""
    return SimpleNamespace(contract=contract, checkpoint_path=FILE)


@pytest.mark.parametrize("key", sorted(RECORDED))
def test_a_setting_that_contradicts_the_checkpoint_is_refused_naming_both_and_the_file(key):
    with pytest.raises(ValueError, match=rf"perception.weights={FILE} .*{RECORDED[key]}.*; {key}={OTHER[key]} "
                                         rf"contradicts it: pass {key}={RECORDED[key]} \(or null: the checkpoint's\); "
                                         r"or pass force_contract=true to run it anyway"):
        reading_of({**RECORDED, key: OTHER[key]}, extractor())


@pytest.mark.parametrize("key", sorted(RECORDED))
def test_a_setting_equal_to_the_checkpoint_null_or_absent_reads_it_as_recorded(key):
    for cfg in (RECORDED, {**RECORDED, key: None}, {k: v for k, v in RECORDED.items() if k != key}):
        reading = reading_of(cfg, extractor())
        assert (reading.sampling, reading.points, reading.resamples) == ("fixed_pixels", 1024, 2)


@pytest.mark.parametrize("key", sorted(RECORDED))
def test_force_contract_runs_a_contradicting_setting_anyway_and_says_so(key):
    reading = reading_of({**RECORDED, key: OTHER[key], "force_contract": True}, extractor())
    field = "sampling" if key == "cloud_sampling" else "resamples"
    assert getattr(reading, field) == OTHER[key] and "running anyway (force_contract)" in reading.found


def test_a_field_the_checkpoint_does_not_record_constrains_nothing():
    reading = reading_of(OTHER, extractor(InputContract(family="keygrid", task="slit_open")))
    assert (reading.sampling, reading.points, reading.resamples) == ("farthest_point", 2048, 8)
    reading = reading_of({"cloud_sampling": None, "cloud_resamples": None}, extractor(None))  # learning-free
    assert (reading.sampling, reading.points, reading.resamples) == ("farthest_point", 2048, 1)


def test_bad_values_are_refused_whatever_the_checkpoint():
    with pytest.raises(ValueError, match="cloud_sampling must be one of .* or null"):
        reading_of({"cloud_sampling": "voxels"}, extractor(None))
    with pytest.raises(ValueError, match="cloud_resamples must be a positive integer or null"):
        reading_of({"cloud_resamples": 0}, extractor(None))
    with pytest.raises(ValueError, match="force_contract must be true or false"):
        reading_of({"force_contract": "yes"}, extractor())


FIXED_PIXEL_MODEL = ["perception=keygrid", "perception_sizes@perception=fast",
                     "perception.model=keygrid_fast_fixed_pixels"]
"""The experiment overrides of the committed fixed-pixel Key-Grid model."""


def door(**settings):
    """A run's config as far as :func:`make_extractor` reads it: the committed fixed-pixel Key-Grid of Task A."""
    return {"perception": group_config("perception", "keygrid", ["task=slit_open", *FIXED_PIXEL_MODEL[1:]]),
            "task": {"name": "slit_open"}, "force_task_mismatch": False, "cloud_resamples": 1, **settings}


def test_the_door_refuses_farthest_points_for_the_committed_fixed_pixel_model():
    weights = "models/perception/keygrid_fast_fixed_pixels_slit_open.pt"
    with pytest.raises(ValueError, match=rf"perception.weights={weights} was trained on fixed_pixels clouds; "
                                         "cloud_sampling=farthest_point contradicts it"):
        make_extractor(door(cloud_sampling="farthest_point"))
    for sampling in ("fixed_pixels", None):
        assert make_extractor(door(cloud_sampling=sampling)).contract.sampling == "fixed_pixels"
    make_extractor(door(cloud_sampling="farthest_point", force_contract=True))


def test_the_reader_of_an_experiment_takes_its_inputs_from_the_checkpoint():
    env = SimpleNamespace(unwrapped=SimpleNamespace(task_options=SimpleNamespace(camera_pixels=64)))
    cfg = {"cloud_sampling": None, "cloud_resamples": None, "target_resamples": 3}
    model = SimpleNamespace(contract=CONTRACT, checkpoint_path=FILE, input_key="point_cloud")
    reader = FeatureReader.from_config(model, env, cfg, seed=0)
    assert (reader.sampling, reader.num_points, reader.resamples, reader.target_resamples) == \
        ("fixed_pixels", 1024, 2, 3)
    with pytest.raises(ValueError, match="contradicts it"):
        FeatureReader.from_config(model, env, {**cfg, "cloud_sampling": "farthest_point"}, seed=0)


def test_training_records_the_dataset_s_sampling_and_points_and_the_encoder_s_size():
    fast = perception.make(group_config("perception", "keygrid", ["perception_sizes@perception=fast"]), weights=None)
    assert encoder_size(fast) == "fast"
    assert encoder_size(perception.make("pointnet2")) == "paper"
    assert encoder_size(perception.make("pointnet2", head=[16])) == "custom"
    clouds = np.zeros((2, 300, 3), np.float32)
    for generating, sampling in (({"sampling": "fixed_pixels"}, "fixed_pixels"), ({}, "farthest_point"),
                                 (None, None)):
        config = {} if generating is None else {"generating_config": generating}
        dataset = CloudDataset(clouds=clouds, material_points=clouds, config=config)
        assert training_contract(fast, dataset, "square_grab", 1) == InputContract(
            family="keygrid", task="square_grab", sampling=sampling, points=300, resamples=1, size="fast")


def test_a_run_reads_the_network_as_its_checkpoint_says_and_records_what_it_read(tmp_path):
    """The experiment's default (cloud_sampling and cloud_resamples null) takes the checkpoint's contract: a
    fixed-pixel model is read through fixed pixels without a word, and the run's record says so (a resume with the
    settings spelled out, or left null, is the same experiment)."""
    import yaml

    from dom_experiments.config import compose_experiment
    from dom_experiments.loop.runner import check_resume, open_run

    cfg = {k: v for k, v in compose_experiment(FIXED_PIXEL_MODEL).items() if k != "resume"}
    assert cfg["cloud_sampling"] is None and cfg["cloud_resamples"] is None
    run = open_run(cfg, tmp_path / "run")
    recorded = yaml.safe_load((tmp_path / "run" / "experiment.yaml").read_text())
    assert (recorded["cloud_sampling"], recorded["cloud_resamples"]) == ("fixed_pixels", 1) == (
        run.cfg["cloud_sampling"], run.cfg["cloud_resamples"])
    check_resume(cfg, tmp_path / "run")
    check_resume({**cfg, "cloud_sampling": "fixed_pixels", "cloud_resamples": 1}, tmp_path / "run")
