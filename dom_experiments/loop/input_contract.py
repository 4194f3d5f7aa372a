"""A learned extractor's input contract in experiments: what training records, and how a run reads the network.

The contract (:class:`perception.common.input_contract.InputContract`) is what a checkpoint says of the inputs its
network was made for. Here:

* :func:`training_contract` — the contract a training run records: the dataset's task, how its clouds were made
  (the collection's recorded ``sampling``; absent there: farthest points), its points per cloud, the loop's
  ``cloud_resamples`` the model is meant for, the family and :func:`encoder_size`;
* :func:`reading_of` — how an experiment reads the network's inputs (:class:`Reading`): each setting of
  :data:`SETTINGS` as the experiment gives it, or, where it gives ``null`` (or nothing), as the checkpoint records
  it, else the setting's default; the points per input are the checkpoint's (else 2048). A setting that contradicts
  the checkpoint is refused naming both values and the file, unless ``force_contract`` is true.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import yaml

from dom_experiments.config import CONFIG_DIR
from dom_tasks.common.checks import is_integer, require
from dom_tasks.common.plain import plain
from perception import KeypointExtractor
from perception.common.dataset import CloudDataset
from perception.common.input_contract import SAMPLINGS, InputContract
from perception.common.learned import LearnedExtractor

ENCODER_KEYS = ("levels", "propagation", "head")
"""The network arguments that make an encoder's size."""
NAMED_SIZES = ("fast", "compact")
"""The sizes of ``configs/perception_sizes/<size>.yaml``."""
DEFAULT_POINTS = 2048
"""Points per network input where the checkpoint records none (the paper's)."""
FORCE_KEY = "force_contract"
"""The experiment key that runs settings contradicting the checkpoint anyway (false when absent)."""


@dataclass(frozen=True)
class Setting:
    """An experiment setting that a checkpoint's contract decides.

    Attributes:
        key: the experiment key (``cloud_sampling``); field: the :class:`InputContract` field; default: the value
            where neither the experiment nor the checkpoint gives one; says: what the checkpoint's value means,
            ``{}`` standing for it (for messages).
    """

    key: str
    field: str
    default: Any
    says: str


SETTINGS = (
    Setting("cloud_sampling", "sampling", "farthest_point", "was trained on {} clouds"),
    Setting("cloud_resamples", "resamples", 1, "is to be read averaging {} network input(s) of each camera cloud"),
)


@dataclass(frozen=True)
class Reading:
    """How an experiment makes the network inputs of a camera cloud.

    Attributes:
        sampling: one of :data:`~perception.common.input_contract.SAMPLINGS`.
        points: points per network input.
        resamples: network inputs averaged per reading of a camera cloud (>= 1).
        found: what the check against the checkpoint found, to log.
    """

    sampling: str
    points: int
    resamples: int
    found: str


def reading_of(cfg: Mapping[str, Any], extractor: KeypointExtractor) -> Reading:
    """How the experiment ``cfg`` reads ``extractor``'s inputs (``cloud_sampling``, ``cloud_resamples``: a value, or
    null for the checkpoint's; ``force_contract``), checked against the extractor's contract (module docstring).

    Raises ``ValueError`` for a bad value, and for one that contradicts the checkpoint (unless ``force_contract``),
    naming the file, both values and what to pass instead."""
    contract = extractor.contract
    source = f"perception.weights={getattr(extractor, 'checkpoint_path', None) or '(in memory)'}"
    force = cfg.get(FORCE_KEY, False)
    require(FORCE_KEY, force, isinstance(force, bool), "true or false")
    values, taken, problems = {}, [], []
    for setting in SETTINGS:
        given = cfg.get(setting.key)
        recorded = None if contract is None else getattr(contract, setting.field)
        if given is None:
            values[setting.field] = setting.default if recorded is None else recorded
            taken.append(f"{setting.key}={values[setting.field]} ({'default' if recorded is None else 'its own'})")
            continue
        values[setting.field] = given
        if recorded is not None and given != recorded:
            problems.append(f"{source} {setting.says.format(recorded)}; {setting.key}={given} contradicts it: pass "
                            f"{setting.key}={recorded} (or null: the checkpoint's)")
    require("cloud_sampling", values["sampling"], values["sampling"] in SAMPLINGS,
            f"one of {SAMPLINGS} or null (the checkpoint's)")
    resamples = values["resamples"]
    require("cloud_resamples", resamples, is_integer(resamples) and resamples >= 1,
            "a positive integer or null (the checkpoint's)")
    if problems and not force:
        raise ValueError("; ".join(problems) + f"; or pass {FORCE_KEY}=true to run it anyway")
    points = DEFAULT_POINTS if contract is None or contract.points is None else contract.points
    found = "no input contract (any input)" if contract is None else f"{source}: input contract {contract.as_dict()}"
    if taken:
        found += f"; {', '.join(taken)}"
    if problems:
        found += f"; contradicted, running anyway ({FORCE_KEY}): {'; '.join(problems)}"
    return Reading(sampling=values["sampling"], points=points, resamples=resamples, found=found)


def encoder_size(extractor: LearnedExtractor) -> str:
    """The size of ``extractor``'s encoder (its ``levels``, ``propagation``, ``head``): ``"fast"`` or ``"compact"``
    where they are ``configs/perception_sizes/<size>.yaml``'s, ``"paper"`` where they are the network's defaults,
    else ``"custom"``."""
    encoder = plain({key: extractor.config[key] for key in ENCODER_KEYS})
    for size in NAMED_SIZES:
        if plain(yaml.safe_load((CONFIG_DIR / "perception_sizes" / f"{size}.yaml").read_text())) == encoder:
            return size
    defaults = inspect.signature(extractor.net_class).parameters
    return "paper" if plain({key: defaults[key].default for key in ENCODER_KEYS}) == encoder else "custom"


def training_contract(extractor: LearnedExtractor, dataset: CloudDataset, task: str | None,
                      resamples: int) -> InputContract:
    """The contract of ``extractor`` trained on ``dataset`` (of ``task``; None: unknown), to be read averaging
    ``resamples`` inputs a reading. The sampling is the one ``tools/collect.py`` recorded in the dataset's generating
    config (which leaves it out for farthest points); a dataset without a generating config records none."""
    generating = dataset.config.get("generating_config")
    sampling = None if generating is None else generating.get("sampling", "farthest_point")
    return InputContract(family=extractor.plugin_name, task=task, sampling=sampling, points=dataset.clouds.shape[1],
                         resamples=resamples, size=encoder_size(extractor))
