"""``models/perception/manifest.json`` names every committed model (issue 32, item 2): each entry's file exists,
loads and records the manifest's task and input contract; ``perception.model=<name>`` selects the task's file."""

import json

import pytest

import perception
from dom_experiments.config import group_config
from dom_experiments.loop.input_contract import encoder_size
from perception.common.learned import LearnedExtractor
from perception.common.model_manifest import MANIFEST, MODELS_DIR, load_manifest, model_file

MODELS = load_manifest()


@pytest.mark.parametrize("name", sorted(MODELS))
def test_every_entry_s_file_exists_loads_and_agrees_with_the_manifest(name):
    model = MODELS[name]
    for task, file in model.files.items():
        assert file.path.is_file(), file.path
        extractor = LearnedExtractor.load(file.path)
        assert extractor.plugin_name == model.family and extractor.trained_on == task
        assert extractor.contract == model.contract(task)
        assert encoder_size(extractor) == model.size
        chosen = group_config("perception", model.family, [f"task={task}", f"perception_sizes@perception={model.size}",
                                                           f"perception.model={name}"])
        assert chosen["weights"] == str(file.path.relative_to(MODELS_DIR.parents[1]))
        assert perception.make(chosen).config == extractor.config  # its family and size are the config that runs it


def test_every_committed_model_is_in_the_manifest():
    listed = {file.path.name for model in MODELS.values() for file in model.files.values()}
    assert listed == {path.name for path in MODELS_DIR.glob("*.pt")}


def test_perception_model_selects_the_task_s_file_of_that_model():
    fast = ["task=square_grab", "perception_sizes@perception=fast"]
    cfg = group_config("perception", "keygrid", [*fast, "perception.model=keygrid_fast_fixed_pixels"])
    assert cfg["weights"] == "models/perception/keygrid_fast_fixed_pixels_square_grab.pt"
    assert perception.make(cfg).contract.sampling == "fixed_pixels"
    assert group_config("perception", "keygrid", fast)["weights"] is None  # no model: untrained
    with pytest.raises(ValueError, match="is not perception.model=keygrid_fast_fixed_pixels, whose square_grab file"):
        perception.make({**cfg, "weights": str(model_file("keygrid_fast", "square_grab"))})


def test_an_unknown_model_or_task_is_refused_naming_what_there_is():
    with pytest.raises(ValueError, match="perception.model=keygrid_huge is not in .*; its models: keygrid_compact"):
        model_file("keygrid_huge", "slit_open")
    with pytest.raises(ValueError, match="keygrid_compact has no file for task square_grab .*; it has: slit_open"):
        model_file("keygrid_compact", "square_grab")


def test_a_bad_manifest_is_refused_naming_the_model_and_key(tmp_path):
    data = json.loads(MANIFEST.read_text())
    data["models"]["keygrid_fast"]["size"] = "huge"
    (tmp_path / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match="manifest.json: model keygrid_fast: size must be one of"):
        load_manifest(tmp_path / "manifest.json")
    data["models"]["keygrid_fast"]["size"] = "fast"
    data["models"]["keygrid_fast"]["tasks"]["slit_open"]["held_out"]["pck_10mm"] = 70
    (tmp_path / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match="task slit_open: held_out pck_10mm must be a number in"):
        load_manifest(tmp_path / "manifest.json")


def test_each_models_config_is_the_overrides_that_select_its_network():
    """The manifest's ``config`` of a model is its family and size as experiment overrides (what
    ``perception_overrides`` gives tools for the model's name, less the model itself)."""
    from dom_experiments.config import perception_overrides

    for name, entry in load_manifest().items():
        assert entry.config.split() == perception_overrides(name)[:2] == [
            f"perception={entry.family}", f"perception_sizes@perception={entry.size}"], name
