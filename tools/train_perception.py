"""Train a learned keypoint extractor on a dataset file: ``python tools/train_perception.py dataset=PATH.npz``.

Configured by ``configs/train_perception.yaml`` (Hydra; ``perception=keygrid|pointnet2|skeleton_merger``,
``train.*`` for :class:`perception.common.training.TrainConfig`). Writes ``checkpoint.pt``, ``log.csv`` and the trained
``extractor.pt`` into the run directory; rerunning with ``hydra.run.dir=<run directory>`` resumes. ``extractor.pt``
records its input contract (:func:`dom_experiments.loop.input_contract.training_contract`): the dataset's task, sampling
and points per cloud, ``cloud_resamples`` (how the loop is to read it), the family and the encoder's size.
"""

from __future__ import annotations

import logging
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

import perception
from dom_experiments.config import CONFIG_DIR, register_resolvers, task_name
from dom_experiments.config.perception_training_schema import TrainPerceptionToolSchema
from dom_experiments.config.plugin_schema import refuse_unknown_keys
from dom_experiments.loop.input_contract import training_contract
from dom_experiments.storage.run_directory import launch
from perception.common.dataset import CloudDataset, file_hash
from perception.common.learned import LearnedExtractor
from perception.common.training import TrainConfig, train

register_resolvers()
log = logging.getLogger("tools.train_perception")


@hydra.main(config_path=str(CONFIG_DIR), config_name="train_perception", version_base="1.3")
def main(cfg: DictConfig) -> None:
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    with launch(run_dir):
        train_extractor(cfg, run_dir)


def train_extractor(cfg: DictConfig, run_dir: Path) -> None:
    """Train ``cfg.perception`` on ``cfg.dataset`` into ``run_dir`` (continuing its ``checkpoint.pt``)."""
    refuse_unknown_keys(OmegaConf.to_container(cfg), TrainPerceptionToolSchema, "tools/train_perception.py's config")
    dataset = CloudDataset.load(cfg.dataset)
    torch.manual_seed(cfg.seed)
    extractor = perception.make(OmegaConf.to_container(cfg.perception, throw_on_missing=True))
    if not isinstance(extractor, LearnedExtractor):
        raise ValueError(f"perception={cfg.perception.name} has nothing to train")
    env_id = dataset.config.get("generating_config", {}).get("env_id")  # tools/collect.py records it
    trained_on = task_name(env_id) if env_id else None  # recorded in the checkpoint; None: unknown
    contract = training_contract(extractor, dataset, trained_on, cfg.cloud_resamples)
    config = TrainConfig(seed=cfg.seed, **OmegaConf.to_container(cfg.train))
    log.info(f"training {cfg.perception.name} on {cfg.dataset}: {dataset.clouds.shape[0]} clouds of "
             f"{dataset.clouds.shape[1]} points of task {trained_on or '(unknown)'}; run directory {run_dir}; "
             f"input contract {contract.as_dict()}")
    history = train(extractor, dataset.clouds, config, run_dir, dataset_hash=file_hash(cfg.dataset),
                    contract=contract, subsets=dataset.subsets,
                    sequence=dataset.episodes() if config.smoothness_weight > 0 else None)
    last = history[-1]
    stopped = "" if last["step"] == config.steps else f" (time limit; rerun with hydra.run.dir={run_dir} to go on)"
    log.info(f"final loss {last['loss']:.4f} at step {last['step']} of {config.steps}{stopped} after "
             f"{last['elapsed_s'] / 60:.1f} min of training; extractor saved to {run_dir / 'extractor.pt'}")


if __name__ == "__main__":
    main()
