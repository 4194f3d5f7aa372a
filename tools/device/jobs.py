"""Perception training runs for a CUDA machine that lacks Hydra and ManiSkill: pack the data, write the jobs, train
one job there exactly as ``tools/train_perception.py`` would.

    python tools/device/jobs.py pack           # here: runs/device/data/<task>.npz (+ .json) from data/<task>/train.npz
    python tools/device/jobs.py write          # here: runs/device/jobs.json (the grid below)
    python3 tools/device/jobs.py train INDEX   # there (tools/device/run.sh starts them all and collects)
    python3 tools/device/jobs.py collect RUNS OUT  # there: the results as files the device lets come back
    python tools/device/jobs.py receive DIR...     # here: runs/device/results/<job>/ from those files

``pack`` keeps what training reads, the clouds and their first extra farthest-point subset, as int16 over the
set's bounding box (steps of 2-4 um, max error 2 um) so the three tasks fit one 64 MiB transfer, with the original
file's SHA-256 (the models record the data they came from). ``write`` composes each job's perception config
(``configs/perception/<name>.yaml`` with ``task=<task>``) and TrainConfig: the fast keygrid fine-tuned from the
committed consistency model with the smoothness term (w 5, 20, 50), pointnet2_fast and skeleton_merger_fast
fine-tuned from their committed models with both terms, and the paper-size extractors from scratch with both
terms, each stopped by ``time_limit_s``. The CUDA machine lacks tqdm too: put its wheel in ``runs/device/wheels/``
(``pip download tqdm --no-deps -d runs/device/wheels`` where there is a network). ``train`` seeds, builds and
trains one job with :func:`perception.common.training.train` (the collection's layout, 10 episodes x 50 steps,
gives the sequence).

The device returns at most 8 files of 16 MiB (64 MiB) a call, and the 24 extractors are ~120 MB, so ``collect``
writes, by priority: ``small.tar`` (every job's log.csv and done.json, the fast extractors whole) and, for each
paper-size family, its three extractors with the weights in float16 (relative rounding 5e-4; a tensor that would
overflow stays float32) in parts of at most 15 MB, ``<family>.pt.<k>``. ``receive`` reassembles them, casts the
weights back to float32 and writes ``runs/device/results/<job>/{extractor.pt, log.csv, done.json}``.
"""

from __future__ import annotations

import io
import json
import sys
import tarfile
import time
from pathlib import Path

import numpy as np

TASKS = ("slit_open", "square_grab", "letter_shape")
OUT = Path("runs/device")
STEPS_PER_EPISODE = 50
TIME_LIMIT_S = 450
PART_BYTES = 15_000_000
PAPER_SIZE = ("keygrid", "pointnet2", "skeleton_merger")


def pack() -> None:
    from perception.common.dataset import file_hash

    (OUT / "data").mkdir(parents=True, exist_ok=True)
    for task in TASKS:
        source = Path(f"data/{task}/train.npz")
        with np.load(source) as data:
            views = np.concatenate([data["clouds"][:, None], data["subsets"][:, :1]], axis=1).astype(np.float64)
        low, high = views.min(axis=(0, 1, 2)), views.max(axis=(0, 1, 2))
        scale = (high - low) / 65000.0
        packed = np.round((views - low) / scale - 32500).astype(np.int16)
        np.savez(OUT / "data" / f"{task}.npz", views=packed, low=low, scale=scale)
        (OUT / "data" / f"{task}.json").write_text(json.dumps({"hash": file_hash(source)}))
        print(task, "packed; max error", float(np.abs(unpack(packed, low, scale) - views).max()), "m")


def unpack(packed: np.ndarray, low: np.ndarray, scale: np.ndarray) -> np.ndarray:
    return (packed.astype(np.float64) + 32500) * scale + low


def write() -> None:
    from dom_experiments.config import perception_config

    jobs = []
    for task in TASKS:
        plan = [("keygrid_fast", f"models/perception/keygrid_fast_consistency_{task}.pt", s, 600) for s in (5, 20, 50)]
        plan += [(n, f"models/perception/{n}_{task}.pt", 20, 600) for n in ("pointnet2_fast", "skeleton_merger_fast")]
        plan += [(n, None, 20, 100_000) for n in PAPER_SIZE]
        for name, weights, smoothness, steps in plan:
            tag = f"{name}_{task}_c5_s{smoothness}"
            perception = {**perception_config(name, [f"task={task}"]), "weights": weights}
            contract = {"family": perception["name"], "task": task, "sampling": "farthest_point", "points": 2048,
                        "resamples": 1, "size": "paper" if name in PAPER_SIZE else "fast"}  # data/<task>/train.npz
            jobs.append({"name": tag, "seed": 0, "perception": perception, "dataset": f"{OUT}/data/{task}.npz",
                         "contract": contract, "run_dir": f"/tmp/device_runs/{tag}",
                         "train": {"steps": steps, "batch_size": 8, "optimiser": "adam", "lr": 1e-3,
                                   "checkpoint_every": 100, "log_every": 10, "device": "cuda", "progress": False,
                                   "time_limit_s": TIME_LIMIT_S, "consistency_weight": 5.0,
                                   "smoothness_weight": float(smoothness)}})
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "jobs.json").write_text(json.dumps(jobs, indent=1))
    print(len(jobs), "jobs:", ", ".join(job["name"] for job in jobs))


def train_job(index: int, overrides: dict[str, str]) -> None:
    import torch

    import perception
    from perception.common.input_contract import InputContract
    from perception.common.training import TrainConfig, train

    torch.set_num_threads(1)
    job = json.loads((OUT / "jobs.json").read_text())[index]
    run_dir = Path(overrides.pop("run_dir", job["run_dir"]))
    run_dir.mkdir(parents=True, exist_ok=True)
    with np.load(job["dataset"]) as packed:
        views = unpack(packed["views"], packed["low"], packed["scale"]).astype(np.float32)
    torch.manual_seed(job["seed"])
    extractor = perception.make(job["perception"])
    settings = dict(job["train"])
    settings.update({key: type(settings[key])(value) for key, value in overrides.items()})
    config = TrainConfig(seed=job["seed"], **settings)
    start = time.time()
    history = train(extractor, views[:, 0], config, run_dir,
                    dataset_hash=json.loads(Path(job["dataset"]).with_suffix(".json").read_text())["hash"],
                    contract=InputContract(**job["contract"]), subsets=views[:, 1:],
                    sequence=np.repeat(np.arange(len(views) // STEPS_PER_EPISODE), STEPS_PER_EPISODE))
    (run_dir / "done.json").write_text(json.dumps({"job": job, "wall_s": time.time() - start, "last": history[-1]}))
    print(job["name"], "done in", round(time.time() - start), "s:", history[-1])


def collect(runs: Path, out: Path) -> None:
    """Write the results under ``runs`` (one folder per job) as ``small.tar`` and float16 parts in ``out``."""
    import torch

    out.mkdir(parents=True, exist_ok=True)
    jobs = json.loads((OUT / "jobs.json").read_text())
    paper = {job["name"] for job in jobs if job["perception"]["name"] in PAPER_SIZE}
    with tarfile.open(out / "small.tar", "w") as tar:
        for job in jobs:
            for name in ("log.csv", "done.json") + (() if job["name"] in paper else ("extractor.pt",)):
                if (runs / job["name"] / name).exists():
                    tar.add(runs / job["name"] / name, arcname=f"{job['name']}/{name}")
    for family in PAPER_SIZE:
        halved = {}
        for job in jobs:
            path = runs / job["name"] / "extractor.pt"
            if job["perception"]["name"] == family and path.exists():
                checkpoint = _load_weights(path, str(path))
                checkpoint["state_dict"] = {k: _half(v) for k, v in checkpoint["state_dict"].items()}
                halved[job["name"]] = checkpoint
        buffer = io.BytesIO()
        torch.save(halved, buffer)
        data = buffer.getvalue()
        for k in range(0, len(data), PART_BYTES):
            (out / f"{family}.pt.{k // PART_BYTES}").write_bytes(data[k:k + PART_BYTES])
        print(family, len(halved), "extractors,", len(data), "bytes")


def _load_weights(source, label: str):
    """``torch.load(source, weights_only=True)`` (tensors and plain containers: nothing in the file runs);
    ``SystemExit`` naming ``label`` if it does not load so."""
    import torch

    try:
        return torch.load(source, map_location="cpu", weights_only=True)
    except Exception as err:  # UnpicklingError (objects, garbage), RuntimeError / EOFError (truncated), ...
        found = "it holds other objects, which would run code" if "Unsupported global" in str(err) else \
            f"torch.load cannot read it: {type(err).__name__}"
        raise SystemExit(f"{label}: not a checkpoint of tensors and plain containers ({found}); nothing of it was "
                         "loaded") from None


def _half(tensor):
    import torch

    if not tensor.is_floating_point() or tensor.abs().max() >= torch.finfo(torch.float16).max:
        return tensor
    return tensor.half()


def receive(folders: list[Path]) -> None:
    """Unpack what :func:`collect` wrote (its files may have come back in several folders) into
    ``runs/device/results/<job>/``, the paper-size weights cast back to float32."""
    import torch

    results = OUT / "results"
    for folder in folders:
        if (folder / "small.tar").exists():
            with tarfile.open(folder / "small.tar") as tar:
                tar.extractall(results, filter="data")
    for family in PAPER_SIZE:
        parts = sorted((p for folder in folders for p in folder.glob(f"{family}.pt.*")),
                       key=lambda p: int(p.suffix[1:]))
        if not parts:
            continue
        if [int(p.suffix[1:]) for p in parts] != list(range(len(parts))):
            raise SystemExit(f"{family}: parts {[p.name for p in parts]} are not all there")
        halved = _load_weights(io.BytesIO(b"".join(p.read_bytes() for p in parts)),
                               f"{family}: parts {', '.join(str(p) for p in parts)}")
        for name, checkpoint in halved.items():
            checkpoint["state_dict"] = {k: v.float() if v.is_floating_point() else v
                                        for k, v in checkpoint["state_dict"].items()}
            (results / name).mkdir(parents=True, exist_ok=True)
            torch.save(checkpoint, results / name / "extractor.pt")
    print("received:", ", ".join(sorted(p.name for p in results.iterdir())) if results.exists() else "nothing")


if __name__ == "__main__":
    command, *rest = sys.argv[1:] or ["help"]
    if command == "pack":
        pack()
    elif command == "write":
        write()
    elif command == "train" and rest:
        train_job(int(rest[0]), dict(arg.split("=", 1) for arg in rest[1:]))  # e.g. steps=2 device=cpu (a dry run)
    elif command == "collect" and len(rest) == 2:
        collect(Path(rest[0]), Path(rest[1]))
    elif command == "receive" and rest:
        receive([Path(r) for r in rest])
    else:
        raise SystemExit(__doc__)
