"""Collect a task's perception datasets and G-DOOM motion data, resumably, into one directory.

For each set (``train``: random waypoints near the start; ``eval``: smooth deformation sequences) the
directory gets, once every episode is recorded::

    <set>.npz / <set>.json                 perception.common.dataset.CloudDataset (clouds (S, N, 3); material_points
                                           (S, P, 3) = all P FEM nodes; rest_material_points (P, 3) = the
                                           undeformed mesh; eval: sequence (S,) = episode index; with
                                           ``subsets`` K > 0: subsets (S, K, N, 3), more farthest-point
                                           subsets of each camera cloud, for a sampling-consistency loss)
    <set>_motions.npz / <set>_motions.json control_plugins.gdoom.motion_data.MotionSequences of the same episodes
                                           (q, q_dot, and p = the 6 ROI material points, the oracle's features)

``S = episodes x steps`` (one frame after each step). The JSON holds the generating config plus
``material_point_ids`` (the task's 32 material points as indices into the FEM nodes: ``material_points[:, ids]``
equals ``info["material_points"]``), ``roi`` (6 indices into those 32), ``surface_node_ids`` and the FEM
restart count. While a set is incomplete its episodes live in ``<set>.partial/`` (one file each, written
atomically), so an interrupted collection continues where it stopped and gives the same files as an
uninterrupted one. A finished set is never overwritten: rerunning with the same config skips it, with another
config raises ``FileExistsError``.

The collection env uses ``target_scale=0`` (the targets play no part in the data; this also keeps resets cheap).
"""

from __future__ import annotations

import json
import shutil
import time
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import dom_tasks.envs  # noqa: F401  (registers the tasks)
from control_plugins.gdoom.motion_data import MotionSequences
from dom_experiments.collection.clouds import SAMPLINGS
from dom_experiments.collection.episodes import EpisodeRecord, record_episode
from dom_tasks.common.plain import plain
from perception.common.dataset import CloudDataset


@dataclass(frozen=True)
class SetSpec:
    """One dataset of a task: ``episodes`` episodes of ``steps`` steps of ``motion`` (a ``make_motion`` config);
    ``sequences`` labels each episode as an evaluation sequence."""

    name: str
    episodes: int
    steps: int
    motion: dict[str, Any]
    sequences: bool = False

    def __post_init__(self) -> None:
        if self.episodes < 1 or self.steps < 1:
            raise ValueError(f"set {self.name!r}: need episodes, steps >= 1, got {self.episodes}, {self.steps}")


@dataclass(frozen=True)
class CollectionConfig:
    """What to collect for one task.

    Attributes:
        env_id: the task's gymnasium id; ``env_kwargs`` its options (``obs_mode`` is forced to ``"pointcloud"``).
        sets: the datasets to collect, in order.
        seed: seeds every episode's motion (with the set name and episode index).
        num_points: points per prepared cloud ``N``.
        voxel, radius, min_neighbours: voxel thinning (m) and radius outlier filter (m, count) of
            :func:`dom_experiments.collection.clouds.prepare_cloud`.
        max_restarts: FEM-failure restarts allowed per episode.
        subsets: extra network inputs ``K`` of each camera cloud (0: none), for a sampling-consistency loss.
        sampling: how the network inputs are made of a camera cloud: ``"farthest_point"`` (voxels, outliers,
            farthest points; extra subsets from random starts) or ``"fixed_pixels"`` (outliers, then the best-ranked
            pixels of fixed rankings, as the loop's ``cloud_sampling=fixed_pixels``; ``voxel`` plays no part).
    """

    env_id: str
    sets: tuple[SetSpec, ...]
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    num_points: int = 2048
    voxel: float = 0.0015
    radius: float = 0.005
    min_neighbours: int = 4
    max_restarts: int = 5
    subsets: int = 0
    sampling: str = "farthest_point"

    def __post_init__(self) -> None:
        if self.subsets < 0:
            raise ValueError(f"subsets must be >= 0, got {self.subsets}")
        if self.sampling not in SAMPLINGS:
            raise ValueError(f"sampling must be one of {SAMPLINGS}, got {self.sampling!r}")

    def generating_config(self, spec: SetSpec) -> dict[str, Any]:
        """The JSON-able config that determines the contents of set ``spec`` (``subsets`` only when > 0 and
        ``sampling`` only when not farthest points, so that sets collected before the options existed still
        match)."""
        everything = asdict(self)
        del everything["sets"]
        if not self.subsets:
            del everything["subsets"]
        if self.sampling == "farthest_point":
            del everything["sampling"]
        return {**everything, "env_kwargs": self.collection_env_kwargs(), "set": asdict(spec)}

    def collection_env_kwargs(self) -> dict[str, Any]:
        return {**self.env_kwargs, "obs_mode": "pointcloud", "target_scale": 0.0}


def collect(config: CollectionConfig, out_dir: str | Path, episode_budget: int | None = None,
            progress: bool = True) -> dict[str, dict[str, Any]]:
    """Collect every set of ``config`` into ``out_dir``; returns per set its ``status`` (``"complete"``,
    ``"existing"`` or ``"partial"``), episodes done, FEM restarts and the wall time of the new frames.

    Args:
        episode_budget: record at most this many new episodes in this call (``None``: all); the remaining
            ones are recorded by a later call with the same arguments.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    pending = [spec for spec in config.sets if not _finished(out_dir, spec, config)]
    report = {spec.name: {"status": "existing"} for spec in config.sets if spec not in pending}
    if not pending:
        return report
    env = gym.make(config.env_id, **config.collection_env_kwargs())
    try:
        for spec in pending:
            report[spec.name] = _collect_set(env, config, spec, out_dir, episode_budget, progress)
            if episode_budget is not None:
                episode_budget -= report[spec.name]["new_episodes"]
    finally:
        env.close()
    return report


def _finished(out_dir: Path, spec: SetSpec, config: CollectionConfig) -> bool:
    """Whether set ``spec`` is complete in ``out_dir`` (its dataset JSON, written last, exists)."""
    meta = out_dir / f"{spec.name}.json"
    if not meta.exists():
        return False
    if json.loads(meta.read_text())["generating_config"] != plain(config.generating_config(spec)):
        raise FileExistsError(f"{meta.with_suffix('.npz')} exists with another generating config; it is never "
                              "overwritten: collect into another directory")
    return True


def _collect_set(env, config: CollectionConfig, spec: SetSpec, out_dir: Path, episode_budget: int | None,
                 progress: bool) -> dict[str, Any]:
    partial = out_dir / f"{spec.name}.partial"
    partial.mkdir(exist_ok=True)
    generating = plain(config.generating_config(spec))
    meta = partial / "config.json"
    if meta.exists() and json.loads(meta.read_text()) != generating:
        raise ValueError(f"{partial} holds episodes of another config: collect into another directory or delete it")
    meta.write_text(json.dumps(generating, indent=2, sort_keys=True))
    paths = [partial / f"episode_{index:05d}.npz" for index in range(spec.episodes)]
    todo = [index for index, path in enumerate(paths) if not path.exists()]
    if episode_budget is not None:
        todo = todo[:max(episode_budget, 0)]
    cloud_options = dict(num_points=config.num_points, voxel=config.voxel, radius=config.radius,
                         min_neighbours=config.min_neighbours)
    stream = zlib.crc32(spec.name.encode())
    bar = tqdm(total=spec.episodes * spec.steps, initial=(spec.episodes - sum(not p.exists() for p in paths))
               * spec.steps, desc=f"{config.env_id} {spec.name}", unit="frame", disable=not progress)
    restarts, start = 0, time.perf_counter()
    with bar:
        for index in todo:
            record = record_episode(env, spec.motion, spec.steps, (config.seed, stream, index), cloud_options,
                                    config.max_restarts, on_step=bar.update, subsets=config.subsets,
                                    sampling=config.sampling)
            record.save(paths[index])
            restarts += record.restarts
            bar.set_postfix(fem_restarts=restarts)
    elapsed = time.perf_counter() - start
    done = sum(path.exists() for path in paths)
    status = dict(status="partial", episodes_done=done, new_episodes=len(todo), new_fem_restarts=restarts,
                  new_seconds=elapsed, seconds_per_frame=elapsed / max(len(todo) * spec.steps, 1))
    if done == spec.episodes:
        _merge(env.unwrapped, [EpisodeRecord.load(path) for path in paths], spec, generating, out_dir)
        shutil.rmtree(partial)
        status["status"] = "complete"
    return status


def _merge(task, records: list[EpisodeRecord], spec: SetSpec, generating: dict[str, Any], out_dir: Path) -> None:
    """Write the set's motion file, then its dataset (whose JSON marks the set complete)."""
    meta = dict(generating_config=generating, fem_restarts=sum(r.restarts for r in records),
                material_point_ids=task.material_ids.tolist(), roi=task.roi.tolist(),
                surface_node_ids=task.mesh.surface_node_ids.tolist(), dt=task.control_timestep)
    motions = MotionSequences(q=np.stack([r.q for r in records]), q_dot=np.stack([r.q_dot for r in records]),
                              p=np.stack([r.p for r in records]), dt=task.control_timestep)
    motions.save(out_dir / f"{spec.name}_motions.npz")
    (out_dir / f"{spec.name}_motions.json").write_text(json.dumps(meta, indent=2, sort_keys=True))
    sequence = np.repeat(np.arange(len(records)), spec.steps) if spec.sequences else None
    subsets = np.concatenate([r.subsets for r in records])
    dataset = CloudDataset(clouds=np.concatenate([r.clouds for r in records]),
                           material_points=np.concatenate([r.nodes for r in records]), config=meta,
                           subsets=subsets if subsets.shape[1] else None,
                           sequence=sequence, rest_material_points=task.mesh.vertices.astype(np.float32))
    dataset.save(out_dir / spec.name)
