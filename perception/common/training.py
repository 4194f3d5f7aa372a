"""Self-supervised training of a :class:`LearnedExtractor` on a set of point clouds: resumable, logged.

:func:`train` runs ``TrainConfig.steps`` optimiser steps on shuffled mini-batches (a fresh permutation per
epoch, drawn from ``seed`` and the epoch number, so a resumed run sees exactly the batches an uninterrupted one
would). A run directory holds:

* ``checkpoint.pt`` — network and optimiser state, step and loss history, written every ``checkpoint_every``
  steps and at the end; :func:`train` resumes from it when it exists;
* ``log.csv`` — step, training seconds so far (summed over resumed sessions) and loss terms every
  ``log_every`` steps;
* ``extractor.pt`` — the trained extractor (:meth:`LearnedExtractor.save`, with the dataset hash and the input
  contract of the data: its task, how its clouds were made), at the end.

With ``consistency_weight > 0`` and each frame given as several farthest-point samplings of its camera cloud
(``clouds`` plus ``subsets``, :class:`perception.common.dataset.CloudDataset`), each step draws two different
samplings of every frame in the batch: the network's own losses are taken on the first, and
``consistency_weight`` times :meth:`LearnedExtractor.consistency_loss` of the two is added. Self-supervised:
the keypoints of one frame must not depend on which of its points the network sees (at run time the cloud is
sampled afresh every step).

With ``smoothness_weight > 0`` and the frames' ``sequence`` (their episode: consecutive frames of one smooth
motion, :meth:`perception.common.dataset.CloudDataset.episodes`), each step also draws ``batch_size`` triplets of
consecutive frames of one episode (each frame one random sampling when there are several) and adds
``smoothness_weight`` times :meth:`LearnedExtractor.smoothness_loss`: keypoints must follow a smooth motion of the
sponge smoothly, as its material does, not jump from frame to frame with the camera's pixels (a closed loop reads
its error from these per-step motions). Self-supervised: no material point enters any loss.

With ``time_limit_s`` a session stops after that many seconds of training, checkpoints and writes
``extractor.pt`` from the step it reached; rerunning resumes towards ``steps``.
"""

from __future__ import annotations

import csv
import io
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from dom_tasks.common.atomic_files import write_atomically
from dom_tasks.common.checks import is_finite, is_integer, is_real, require
from dom_tasks.common.torch_files import load_tensors
from perception.common.input_contract import InputContract
from perception.common.learned import LearnedExtractor

OPTIMISERS = {"adam": torch.optim.Adam, "adadelta": torch.optim.Adadelta}


@dataclass
class TrainConfig:
    """Training settings.

    Attributes:
        steps: optimiser steps in total (a resumed run continues up to this number).
        batch_size: clouds per step (at least 2: the networks use BatchNorm).
        optimiser: ``"adam"`` or ``"adadelta"`` (Key-Grid's code: Adadelta, lr 0.1).
        lr: learning rate.
        seed: seeds the batch order (seed torch before building the extractor for reproducible weights).
        checkpoint_every, log_every: in steps.
        device: ``"auto"`` (CUDA when present), ``"cpu"`` or ``"cuda"``.
        progress: show a progress bar with the loss.
        time_limit_s: stop this session after this many seconds of training (None: run to ``steps``).
        consistency_weight: weight of the sampling-consistency term (0: off; needs ``subsets``).
        smoothness_weight: weight of the temporal-smoothness term (0: off; needs ``sequence``).
    """

    steps: int = 2000
    batch_size: int = 8
    optimiser: str = "adam"
    lr: float = 1e-3
    seed: int = 0
    checkpoint_every: int = 100
    log_every: int = 10
    device: str = "auto"
    progress: bool = True
    time_limit_s: float | None = None
    consistency_weight: float = 0.0
    smoothness_weight: float = 0.0


def train(extractor: LearnedExtractor, clouds: np.ndarray | torch.Tensor, config: TrainConfig, run_dir: str | Path,
          dataset_hash: str | None = None, contract: InputContract | None = None,
          subsets: np.ndarray | torch.Tensor | None = None,
          sequence: np.ndarray | None = None) -> list[dict[str, float]]:
    """Train ``extractor`` in place on ``clouds (S, N, 3)`` (metres); returns the logged history.

    ``subsets (S, K, N, 3)`` m: more samplings of each frame, for ``config.consistency_weight > 0``.
    ``sequence (S,)`` int: each frame's episode (an episode's frames consecutive, in time order), for
    ``config.smoothness_weight > 0``.

    ``dataset_hash`` (:func:`perception.common.dataset.file_hash`) and ``contract`` (what the clouds are: their
    task, sampling, points; :class:`~perception.common.input_contract.InputContract`) go into ``extractor.pt`` and
    onto ``extractor`` (each, when given; else the extractor's own); :meth:`LearnedExtractor.check_trained_for`
    compares the contract's task with the task being run.

    Resumes from ``run_dir/checkpoint.pt`` if present (its extractor config, dataset hash and training config
    other than ``steps``/``progress``/``device``/``time_limit_s`` must match; the weights in it replace
    ``extractor``'s).
    """
    run_dir = Path(run_dir)
    clouds = torch.as_tensor(np.asarray(clouds, dtype=np.float32))
    if clouds.ndim != 3 or clouds.shape[-1] != 3:
        raise ValueError(f"clouds must be (S, N, 3), got {tuple(clouds.shape)}")
    require("batch_size", config.batch_size, is_integer(config.batch_size) and config.batch_size >= 2,
            "at least 2 (BatchNorm)")
    if len(clouds) < config.batch_size:
        raise ValueError(f"{len(clouds)} clouds are fewer than one batch of {config.batch_size}")
    limit = config.time_limit_s
    require("time_limit_s", limit, limit is None or (is_real(limit) and limit > 0), "positive (or None)")
    for name in ("consistency_weight", "smoothness_weight"):
        weight = getattr(config, name)
        require(name, weight, is_finite(weight) and weight >= 0, ">= 0")
    views = None
    if config.consistency_weight > 0:
        if subsets is None:
            raise ValueError("consistency_weight > 0 needs subsets: more samplings of each frame (collect the data "
                             "with subsets > 0, tools/collect.py)")
        subsets = torch.as_tensor(np.asarray(subsets, dtype=np.float32))
        if subsets.ndim != 4 or subsets.shape[1] < 1 or subsets.shape[::2] != clouds.shape[:2] \
                or subsets.shape[-1] != 3:
            raise ValueError(f"subsets must be ({len(clouds)}, K, {clouds.shape[1]}, 3) with K >= 1, got "
                             f"{tuple(subsets.shape)}")
        views = torch.cat([clouds[:, None], subsets], dim=1)
    centres = None
    if config.smoothness_weight > 0:
        centres = _triplet_centres(sequence, len(clouds))
    if config.optimiser not in OPTIMISERS:
        raise ValueError(f"unknown optimiser {config.optimiser!r}; choose from {sorted(OPTIMISERS)}")
    device = torch.device("cuda" if config.device == "auto" and torch.cuda.is_available()
                          else "cpu" if config.device == "auto" else config.device)

    checkpoint_path = run_dir / "checkpoint.pt"
    session_only = ("steps", "progress", "device", "time_limit_s")
    identity = {"plugin": extractor.plugin_name, "config": extractor.config, "dataset_hash": dataset_hash,
                "training": {k: v for k, v in asdict(config).items() if k not in session_only}}
    extractor.net.to(device)
    optimiser = OPTIMISERS[config.optimiser](extractor.net.parameters(), lr=config.lr)
    step, history, elapsed = 0, [], 0.0
    if checkpoint_path.exists():
        state = _read_training_checkpoint(checkpoint_path, device)
        if state["identity"] != identity:
            raise ValueError(f"{checkpoint_path} belongs to a different run: {state['identity']} != {identity}")
        extractor.net.load_state_dict(state["net"])
        optimiser.load_state_dict(state["optimiser"])
        step, history, elapsed = state["step"], state["history"], state["elapsed_s"]

    batches_per_epoch = len(clouds) // config.batch_size
    extractor.net.train()
    session_start, session_elapsed = time.perf_counter(), elapsed
    with tqdm(total=config.steps, initial=step, disable=not config.progress, desc=extractor.plugin_name) as bar:
        while step < config.steps:
            epoch, position = divmod(step, batches_per_epoch)
            order = torch.randperm(len(clouds), generator=torch.Generator().manual_seed(config.seed * 100_003 + epoch))
            frames = order[position * config.batch_size:(position + 1) * config.batch_size]
            generator = torch.Generator().manual_seed(config.seed * 100_003 + step)
            if views is None:
                losses = extractor.losses(clouds[frames].to(device))
            else:
                losses = _consistent_losses(extractor, views[frames], config.consistency_weight, generator)
            if centres is not None:
                losses["smoothness"] = _smoothness(extractor, clouds if views is None else views, centres,
                                                   config.batch_size, generator)
                losses["loss"] = losses["loss"] + config.smoothness_weight * losses["smoothness"]
            if not torch.isfinite(losses["loss"]):
                raise FloatingPointError(f"{extractor.plugin_name}: loss is {losses['loss'].item()} at step {step}")
            optimiser.zero_grad(set_to_none=True)
            losses["loss"].backward()
            optimiser.step()
            step += 1
            elapsed = session_elapsed + time.perf_counter() - session_start
            out_of_time = config.time_limit_s is not None and elapsed - session_elapsed >= config.time_limit_s
            bar.update(1)
            bar.set_postfix(loss=f"{losses['loss'].item():.4f}")
            if step % config.log_every == 0 or step == config.steps or out_of_time:
                history.append({"step": step, "elapsed_s": elapsed, **{k: v.item() for k, v in losses.items()}})
            if step % config.checkpoint_every == 0 or step == config.steps or out_of_time:
                _write_checkpoint(checkpoint_path, identity, extractor, optimiser, step, history, elapsed)
            if out_of_time:
                break
    extractor.net.eval()
    extractor.untrained = False
    extractor.dataset_hash = dataset_hash if dataset_hash is not None else extractor.dataset_hash
    extractor.contract = contract if contract is not None else extractor.contract
    extractor.save(run_dir / "extractor.pt")
    return history


def _consistent_losses(extractor: LearnedExtractor, views: torch.Tensor, weight: float,
                       generator: torch.Generator) -> dict[str, torch.Tensor]:
    """The losses of a batch given as ``views (B, V, N, 3)`` m (``V >= 2`` samplings per frame): the network's
    own on one random view per frame, plus ``weight`` times the consistency of another."""
    rows = torch.arange(len(views))
    first = torch.randint(views.shape[1], (len(views),), generator=generator)
    second = (first + torch.randint(1, views.shape[1], (len(views),), generator=generator)) % views.shape[1]
    device = extractor.device
    cloud, other = views[rows, first].to(device), views[rows, second].to(device)
    losses = extractor.losses(cloud)
    losses["consistency"] = extractor.consistency_loss(cloud, other)
    losses["loss"] = losses["loss"] + weight * losses["consistency"]
    return losses


def _triplet_centres(sequence: np.ndarray | None, frames: int) -> torch.Tensor:
    """Indices ``t`` whose frames ``t - 1, t, t + 1`` are of one episode of ``sequence (S,)``."""
    if sequence is None:
        raise ValueError("smoothness_weight > 0 needs each frame's sequence (its episode): "
                         "CloudDataset.episodes() of a collected dataset")
    sequence = np.asarray(sequence)
    if sequence.shape != (frames,):
        raise ValueError(f"sequence must be ({frames},), got {sequence.shape}")
    inner = np.flatnonzero((sequence[1:-1] == sequence[:-2]) & (sequence[1:-1] == sequence[2:])) + 1
    if len(inner) == 0:
        raise ValueError("smoothness_weight > 0 needs episodes of at least 3 consecutive frames")
    return torch.as_tensor(inner)


def _smoothness(extractor: LearnedExtractor, frames: torch.Tensor, centres: torch.Tensor, count: int,
                generator: torch.Generator) -> torch.Tensor:
    """The smoothness term on ``count`` random triplets around ``centres`` of ``frames`` (``(S, N, 3)`` clouds, or
    ``(S, V, N, 3)`` samplings of which each frame of a triplet takes a random one), metres."""
    t = centres[torch.randint(len(centres), (count,), generator=generator)]
    if frames.ndim == 3:
        batches = [frames[t + offset] for offset in (-1, 0, 1)]
    else:
        batches = [frames[t + offset, torch.randint(frames.shape[1], (count,), generator=generator)]
                   for offset in (-1, 0, 1)]
    return extractor.smoothness_loss(*(b.to(extractor.device) for b in batches))


def _write_checkpoint(path: Path, identity: dict, extractor: LearnedExtractor, optimiser: torch.optim.Optimizer,
                      step: int, history: list[dict[str, float]], elapsed_s: float) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {"identity": identity, "net": extractor.net.state_dict(), "optimiser": optimiser.state_dict(),
             "step": step, "history": history, "elapsed_s": elapsed_s}
    write_atomically(path, lambda file: torch.save(state, file))  # an interrupted write leaves the previous one
    if history:
        table = io.StringIO(newline="")
        writer = csv.DictWriter(table, fieldnames=list(history[0]))
        writer.writeheader()
        writer.writerows(history)
        write_atomically(path.parent / "log.csv", lambda file: file.write(table.getvalue().encode()))


CHECKPOINT_KEYS = ("identity", "net", "optimiser", "step", "history", "elapsed_s")
"""What :func:`_write_checkpoint` saves in a run's ``checkpoint.pt``."""


def _read_training_checkpoint(path: Path, device: torch.device) -> dict:
    """A run's ``checkpoint.pt`` (``weights_only=True``: nothing in it runs); ``ValueError`` naming it if it is empty,
    unreadable, holds objects or lacks a key (move it away to train from the start)."""

    def refuse(found: str) -> ValueError:
        return ValueError(f"{path} is not a training checkpoint: {found} (expected the {', '.join(CHECKPOINT_KEYS)} "
                          "that perception.common.training.train writes; move it away to train from the start)")

    state = load_tensors(path, refuse, map_location=device)
    if not isinstance(state, dict):
        raise refuse(f"a {type(state).__name__}")
    missing = [key for key in CHECKPOINT_KEYS if key not in state]
    if missing:
        raise refuse(f"a dict without {', '.join(missing)}")
    return state
