"""Perception training runs for a CUDA machine that lacks Hydra and ManiSkill: pack the data, write the jobs, train
one job there exactly as ``tools/train_perception.py`` would.

    python tools/device/jobs.py pack           # here: runs/device/data/<task>.npz (+ .json) from data/<task>/train.npz
    python tools/device/jobs.py write          # here: runs/device/jobs.json (the grid below)
    python3 tools/device/jobs.py train INDEX   # there (tools/device/run.sh starts them all and collects)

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
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

TASKS = ("slit_open", "square_grab", "letter_shape")
OUT = Path("runs/device")
STEPS_PER_EPISODE = 50
TIME_LIMIT_S = 450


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
    from dom_experiments.config import group_config

    jobs = []
    for task in TASKS:
        plan = [("keygrid_fast", f"models/perception/keygrid_fast_consistency_{task}.pt", s, 600) for s in (5, 20, 50)]
        plan += [(n, f"models/perception/{n}_{task}.pt", 20, 600) for n in ("pointnet2_fast", "skeleton_merger_fast")]
        plan += [(n, None, 20, 100_000) for n in ("keygrid", "pointnet2", "skeleton_merger")]
        for name, weights, smoothness, steps in plan:
            tag = f"{name}_{task}_c5_s{smoothness}"
            perception = {**group_config("perception", name, [f"task={task}"]), "weights": weights}
            jobs.append({"name": tag, "seed": 0, "perception": perception, "dataset": f"{OUT}/data/{task}.npz",
                         "trained_on": task, "run_dir": f"/tmp/device_runs/{tag}",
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
                    trained_on=job["trained_on"], subsets=views[:, 1:],
                    sequence=np.repeat(np.arange(len(views) // STEPS_PER_EPISODE), STEPS_PER_EPISODE))
    (run_dir / "done.json").write_text(json.dumps({"job": job, "wall_s": time.time() - start, "last": history[-1]}))
    print(job["name"], "done in", round(time.time() - start), "s:", history[-1])


if __name__ == "__main__":
    command, *rest = sys.argv[1:] or ["help"]
    if command == "pack":
        pack()
    elif command == "write":
        write()
    elif command == "train" and rest:
        train_job(int(rest[0]), dict(arg.split("=", 1) for arg in rest[1:]))  # e.g. steps=2 device=cpu (a dry run)
    else:
        raise SystemExit(__doc__)
