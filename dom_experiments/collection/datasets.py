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
restart count. While a set is incomplete its episodes live in ``<set>.partial/`` (``config.json``, the set's
generating config, and one ``episode_NNNNN.npz`` each, written atomically), so an interrupted collection
continues where it stopped and gives the same files as an uninterrupted one. Once the set is merged, dom removes
what it wrote there (``config.json`` and the episodes) and the folder if it is then empty: anything else stays,
and the folder with it (the set's report says so in ``notes``). A finished set is never overwritten: rerunning
with the same config skips it, with another config raises ``FileExistsError``. A ``<set>.partial/`` holding no
episode is taken over by any config (its ``config.json`` rewritten, noted in the report); one holding episodes of
another config is refused with a ``ValueError`` naming it and what differs.

Everything is checked before the env is built or a file written: :class:`SetSpec` and :class:`CollectionConfig`
check their fields at construction (a ValueError naming the field, its value and what is allowed), and
:func:`collect` its arguments and the ``.partial`` folders.

The collection env uses ``target_scale=0`` (the targets play no part in the data; this also keeps resets cheap).
"""

from __future__ import annotations

import inspect
import json
import re
import time
import zlib
from collections import Counter
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from mani_skill.envs.sapien_env import BaseEnv
from tqdm import tqdm

from control_plugins.gdoom.motion_data import MotionSequences
from dom_experiments.collection.episodes import EpisodeRecord, record_episode
from dom_experiments.collection.motions import check_motion
from dom_experiments.loop.clouds import SAMPLINGS
from dom_experiments.storage.files import read_json, write_text
from dom_tasks.common.checks import is_integer, is_positive, require, require_integer
from dom_tasks.common.plain import plain
from dom_tasks.envs import TASK_IDS
from dom_tasks.tasks.options import SpongeTaskOptions
from perception.common.dataset import CloudDataset

SET_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*")
"""What a set's name may look like: it names the set's files and its ``.partial`` folder."""
PARTIAL_CONFIG = "config.json"
"""The generating config of the episodes in a ``<set>.partial/`` folder."""
EPISODE_FILE = re.compile(r"episode_\d+\.npz")
"""The name of an episode file in a ``<set>.partial/`` folder."""
MANISKILL_OPTIONS = frozenset(inspect.signature(BaseEnv.__init__).parameters) - {"self", "args", "kwargs"}
"""ManiSkill's own ``gym.make`` keywords, which the env takes beside the task options."""


@dataclass(frozen=True)
class SetSpec:
    """One dataset of a task: ``episodes`` episodes of ``steps`` steps of ``motion`` (a ``make_motion`` config);
    ``sequences`` labels each episode as an evaluation sequence. ``name`` (:data:`SET_NAME`) names its files.
    Checked at construction: ValueError ``set '<name>': <field> must be ..., got ...``."""

    name: str
    episodes: int
    steps: int
    motion: dict[str, Any]
    sequences: bool = False

    def __post_init__(self) -> None:
        try:
            self._check()
        except ValueError as err:
            raise ValueError(f"set {self.name!r}: {err}") from None

    def _check(self) -> None:
        require("name", self.name, isinstance(self.name, str) and SET_NAME.fullmatch(self.name) is not None,
                "a plain name (letters, digits, '_', '-': it names the set's files)")
        for name in ("episodes", "steps"):
            value = getattr(self, name)
            require(name, value, is_integer(value) and value >= 1, "a positive integer")
        require("sequences", self.sequences, isinstance(self.sequences, bool), "true or false")
        try:
            check_motion(self.motion)
        except ValueError as err:
            raise ValueError(f"motion: {err}") from None


@dataclass(frozen=True)
class CollectionConfig:
    """What to collect for one task.

    Attributes:
        env_id: the task's gymnasium id; ``env_kwargs`` its options (``obs_mode`` is forced to ``"pointcloud"``).
        sets: the datasets to collect, in order.
        seed: seeds every episode's motion (with the set name and episode index).
        num_points: points per prepared cloud ``N``.
        voxel, radius, min_neighbours: voxel thinning (m) and radius outlier filter (m, count) of
            :func:`dom_experiments.loop.clouds.prepare_cloud`.
        max_restarts: FEM-failure restarts allowed per episode.
        subsets: extra network inputs ``K`` of each camera cloud (0: none), for a sampling-consistency loss.
        sampling: how the network inputs are made of a camera cloud: ``"farthest_point"`` (voxels, outliers,
            farthest points; extra subsets from random starts) or ``"fixed_pixels"`` (outliers, then the best-ranked
            pixels of fixed rankings, as the loop's ``cloud_sampling=fixed_pixels``; ``voxel`` plays no part).

    Every field is checked at construction (ValueError naming it, its value and what is allowed): ``env_id`` one
    of dom's tasks, ``env_kwargs`` its ``gym.make`` keywords: task options with valid values
    (:class:`~dom_tasks.tasks.options.SpongeTaskOptions`) or ManiSkill's (whose values the env checks), ``sets`` a
    non-empty tuple of :class:`SetSpec` of distinct names, ``seed``, ``max_restarts``, ``subsets`` integers
    >= 0, ``num_points``, ``min_neighbours`` positive integers, ``voxel``, ``radius`` positive finite numbers,
    ``sampling`` one of :data:`~dom_experiments.loop.clouds.SAMPLINGS`.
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
        require("env_id", self.env_id, self.env_id in TASK_IDS, f"one of {list(TASK_IDS)}")
        require("env_kwargs", self.env_kwargs, isinstance(self.env_kwargs, Mapping), "a mapping of gym.make keywords")
        _check_task_options(self.collection_env_kwargs())
        require("sets", self.sets, isinstance(self.sets, tuple) and len(self.sets) > 0
                and all(isinstance(spec, SetSpec) for spec in self.sets), "a non-empty tuple of SetSpec")
        for name, count in Counter(spec.name for spec in self.sets).items():
            if count > 1:
                raise ValueError(f"sets: the name {name!r} is used {'twice' if count == 2 else f'{count} times'}: "
                                 "each set needs one of its own (it names the set's files)")
        for name in ("seed", "max_restarts", "subsets"):
            value = getattr(self, name)
            require_integer(name, value, 0)
        for name in ("num_points", "min_neighbours"):
            value = getattr(self, name)
            require(name, value, is_integer(value) and value >= 1, "a positive integer")
        for name in ("voxel", "radius"):
            require(name, getattr(self, name), is_positive(getattr(self, name)), "a positive finite number (m)")
        require("sampling", self.sampling, self.sampling in SAMPLINGS, f"one of {SAMPLINGS}")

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
        """The env's ``gym.make`` keywords: ``env_kwargs`` with ``obs_mode="pointcloud"`` and ``target_scale=0``."""
        return {**self.env_kwargs, "obs_mode": "pointcloud", "target_scale": 0.0}


def _check_task_options(env_kwargs: Mapping[str, Any]) -> None:
    """ValueError ``env_kwargs: ...`` for a keyword that is neither a task option nor ManiSkill's, or an invalid
    task option (:meth:`SpongeTaskOptions.from_keywords <dom_tasks.tasks.options.SpongeTaskOptions.from_keywords>`,
    as the env checks its keywords)."""
    try:
        SpongeTaskOptions.from_keywords(env_kwargs, "env_kwargs", ("ManiSkill", MANISKILL_OPTIONS))
    except TypeError as err:  # an unknown keyword, already named "env_kwargs: ..."
        raise ValueError(str(err)) from None
    except ValueError as err:
        raise ValueError(f"env_kwargs: {err}") from None


def collect(config: CollectionConfig, out_dir: str | Path, episode_budget: int | None = None,
            progress: bool = True) -> dict[str, dict[str, Any]]:
    """Collect every set of ``config`` into ``out_dir``; returns per set its ``status`` (``"complete"``,
    ``"existing"`` or ``"partial"``), episodes done, FEM restarts, the wall time of the new frames and ``notes``
    (a ``.partial`` folder taken over from another config, or kept because it holds files not dom's).

    Args:
        episode_budget: record at most this many new episodes in this call (``None``: all); the remaining
            ones are recorded by a later call with the same arguments.

    Raises, before the env is built or anything written:
        ValueError: ``episode_budget`` not None or a positive integer, ``progress`` not a bool, or a
            ``<set>.partial/`` holding episodes of another config (naming it and what differs).
        FileExistsError: a finished set of another config.
    """
    require("episode_budget", episode_budget,
            episode_budget is None or (is_integer(episode_budget) and episode_budget >= 1), "a positive integer "
            "or None (all)")
    require("progress", progress, isinstance(progress, bool), "true or false")
    out_dir = Path(out_dir)
    pending = [spec for spec in config.sets if not _finished(out_dir, spec, config)]
    report = {spec.name: {"status": "existing"} for spec in config.sets if spec not in pending}
    if not pending:
        return report
    for spec in pending:
        _partial_differences(out_dir / f"{spec.name}.partial", plain(config.generating_config(spec)))
    env = gym.make(config.env_id, **config.collection_env_kwargs())
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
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


def _partial_episodes(partial: Path) -> list[Path]:
    """The episode files (:data:`EPISODE_FILE`) in ``partial`` (none if it is no folder)."""
    return sorted(path for path in partial.glob("episode_*.npz") if EPISODE_FILE.fullmatch(path.name))


def _partial_differences(partial: Path, generating: dict[str, Any]) -> list[str]:
    """What differs between the config of ``partial`` and ``generating`` (:func:`_differences`; none if it has no
    config): only where it holds no episode; ValueError if it holds episodes of another config or of none."""
    meta, episodes = partial / PARTIAL_CONFIG, _partial_episodes(partial)
    if episodes and not meta.exists():
        raise ValueError(f"{partial} holds {len(episodes)} episode(s) but no {PARTIAL_CONFIG}: they are not dom's "
                         "(it writes the config first); move them away, or collect into another directory")
    differences = _differences(read_json(meta), generating) if meta.exists() else []
    if episodes and differences:
        raise ValueError(f"{partial} holds {len(episodes)} episode(s) of another config ({'; '.join(differences)}): "
                         "rerun with that config to finish it, or collect into another directory")
    return differences


def _differences(there: Any, here: Any, key: str = "") -> list[str]:
    """``"<key>: <value there> there, <value here> here"`` for each entry in which two JSON configs differ, nested
    mappings compared entry by entry (dotted keys); an entry one of them lacks shows as ``nothing``."""
    if not (isinstance(there, dict) and isinstance(here, dict)):
        return [] if there == here else [f"{key or 'config'}: {there!r} there, {here!r} here"]
    lines = []
    for name in sorted(set(there) | set(here)):
        inner = f"{key}.{name}" if key else name
        if name in there and name in here:
            lines += _differences(there[name], here[name], inner)
        else:
            lines.append(f"{inner}: {_shown(there, name)} there, {_shown(here, name)} here")
    return lines


def _shown(config: dict[str, Any], name: str) -> str:
    return repr(config[name]) if name in config else "nothing"


def _start_partial(partial: Path, generating: dict[str, Any]) -> list[str]:
    """Make ``partial`` (if new) and write its config; returns the report's note if it held no episode of
    another config (ValueError if it holds episodes of one, see :func:`_partial_differences`)."""
    differences = _partial_differences(partial, generating)
    partial.mkdir(exist_ok=True)
    write_text(partial / PARTIAL_CONFIG, json.dumps(generating, indent=2, sort_keys=True))
    if not differences:
        return []
    return [f"{partial} held no episode, of another config ({'; '.join(differences)}): its {PARTIAL_CONFIG} was "
            "rewritten"]


def _clear_partial(partial: Path, episodes: list[Path]) -> list[str]:
    """Remove what dom wrote into ``partial`` (its config and ``episodes``), then the folder if it is empty;
    returns the report's note if it is kept (it holds files not dom's, named)."""
    for path in (partial / PARTIAL_CONFIG, *episodes):
        path.unlink(missing_ok=True)
    left = sorted(path.name for path in partial.iterdir())
    if left:
        return [f"{partial} kept: it holds {left}, not dom's (dom's {PARTIAL_CONFIG} and episodes there were "
                "removed)"]
    partial.rmdir()
    return []


def _collect_set(env, config: CollectionConfig, spec: SetSpec, out_dir: Path, episode_budget: int | None,
                 progress: bool) -> dict[str, Any]:
    partial = out_dir / f"{spec.name}.partial"
    generating = plain(config.generating_config(spec))
    notes = _start_partial(partial, generating)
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
                  new_seconds=elapsed, seconds_per_frame=elapsed / max(len(todo) * spec.steps, 1), notes=notes)
    if done == spec.episodes:
        _merge(env.unwrapped, [EpisodeRecord.load(path) for path in paths], spec, generating, out_dir)
        notes += _clear_partial(partial, paths)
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
    write_text(out_dir / f"{spec.name}_motions.json", json.dumps(meta, indent=2, sort_keys=True))
    sequence = np.repeat(np.arange(len(records)), spec.steps) if spec.sequences else None
    subsets = np.concatenate([r.subsets for r in records])
    dataset = CloudDataset(clouds=np.concatenate([r.clouds for r in records]),
                           material_points=np.concatenate([r.nodes for r in records]), config=meta,
                           subsets=subsets if subsets.shape[1] else None,
                           sequence=sequence, rest_material_points=task.mesh.vertices.astype(np.float32))
    dataset.save(out_dir / spec.name)
