"""One recorded episode of a sponge task: reset, ``steps`` commanded motions, the camera cloud after each.

An episode whose FEM fails to converge at some step is discarded and restarted with a fresh motion draw (its
attempt number enters the seed); :attr:`EpisodeRecord.restarts` counts the discarded attempts.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from dom_experiments.collection.motions import make_motion
from dom_experiments.loop.clouds import (
    SAMPLINGS,
    pixel_rankings,
    prepare_cloud,
    ranked_pixel_clouds,
    resampled_clouds,
)
from dom_tasks.common.atomic_files import write_atomically
from dom_tasks.common.npz import read_arrays

SUBSET_STREAM = 1  # appended to an attempt's seed for the random starts of its extra cloud subsets


@dataclass(frozen=True)
class EpisodeRecord:
    """``T`` control steps of one episode (``P`` FEM nodes, ``n`` ROI material points).

    Attributes:
        clouds: ``(T, N, 3)`` float32, m: the prepared sponge cloud after each step (farthest points, or the first
            pixel ranking's points, see :func:`record_episode`'s ``sampling``).
        subsets: ``(T, K, N, 3)`` float32, m: ``K`` more network inputs of the same camera cloud: farthest-point
            subsets from random starts (:func:`~dom_experiments.loop.clouds.resampled_clouds`) or the next
            ``K`` pixel rankings' points; ``K`` may be 0.
        nodes: ``(T, P, 3)`` float32, m: all FEM node positions after each step.
        q: ``(T + 1, 12)`` rad: joint positions at the start and after each step.
        q_dot: ``(T, 12)`` rad/s: the commanded joint velocities.
        p: ``(T + 1, 3n)`` m: the ROI material points (the oracle's features), like ``q``.
        restarts: attempts discarded because the FEM did not converge.
    """

    clouds: np.ndarray
    subsets: np.ndarray
    nodes: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    p: np.ndarray
    restarts: int

    def save(self, path: Path) -> None:
        """Write ``path`` (``.npz``) atomically: a killed write leaves no partial file under that name."""
        arrays = {f.name: getattr(self, f.name) for f in fields(self)}
        write_atomically(path, lambda file: np.savez(file, **arrays))

    @classmethod
    def load(cls, path: Path) -> EpisodeRecord:
        """Read a file written by :meth:`save`; ``ValueError`` naming it if it does not load as plain arrays
        (``allow_pickle=False``) or lacks one of the fields."""
        arrays = read_arrays(path, tuple(f.name for f in fields(cls)), "an episode written by EpisodeRecord.save")
        return cls(**{**arrays, "restarts": int(arrays["restarts"])})


def record_episode(env, motion: dict[str, Any], steps: int, seed: tuple[int, ...], cloud_options: dict[str, Any],
                   max_restarts: int = 5, on_step=None, subsets: int = 0,
                   sampling: str = "farthest_point") -> EpisodeRecord:
    """Run one episode of ``steps`` motions on ``env`` (a sponge task with ``obs_mode="pointcloud"``).

    Args:
        env: the task env; it is reset here (``seed[-1]`` seeds the reset).
        motion: config of :func:`dom_experiments.collection.motions.make_motion`.
        steps: control steps ``T``.
        seed: entropy of the episode's motion; the attempt number is appended to it.
        cloud_options: keyword arguments of :func:`dom_experiments.loop.clouds.prepare_cloud` (fixed
            pixels use its ``num_points``, ``radius`` and ``min_neighbours``).
        max_restarts: attempts beyond the first before giving up (``RuntimeError``).
        on_step: called after each recorded step (e.g. a progress bar's ``update``), and with ``-k`` when an
            attempt of ``k`` recorded steps is discarded.
        subsets: extra network inputs ``K`` of each camera cloud (farthest points: their random starts come from a
            stream of their own, so the motion is the same for every ``K``).
        sampling: ``"farthest_point"`` (the paper's preparation) or ``"fixed_pixels"``: the points of the best-ranked
            pixels in the fixed rankings of :func:`~dom_experiments.loop.clouds.pixel_rankings` (the first
            for ``clouds``, the next ``K`` for ``subsets``), as the loop's ``FeatureReader(sampling="fixed_pixels")``
            reads them.
    """
    task = env.unwrapped
    inputs = _network_inputs(task, cloud_options, subsets, sampling)
    speed, dt = task.task_options.joint_speed_clip, task.control_timestep
    for attempt in range(max_restarts + 1):
        rng = np.random.default_rng([*seed, attempt])
        subset_rng = np.random.default_rng([*seed, attempt, SUBSET_STREAM])
        obs, info = env.reset(seed=int(seed[-1]))
        q, p = _state(info)
        command = make_motion(motion, rng, q, dt, speed)
        qs, ps, commands, clouds, extra, nodes = [q], [p], [], [], [], []
        for step in range(steps):
            q_dot = command(step, q)
            obs, _, _, _, info = env.step(q_dot)
            if not bool(info["fem_converged"][0]):
                break
            q, p = _state(info)
            qs.append(q)
            ps.append(p)
            commands.append(q_dot)
            prepared, more = inputs(task.sponge_cloud(obs), task.sponge_pixels(obs), subset_rng)
            clouds.append(prepared)
            extra.append(more)
            nodes.append(task.sponge_sim.positions[0].astype(np.float32))
            if on_step is not None:
                on_step(1)
        else:
            return EpisodeRecord(clouds=np.stack(clouds), subsets=np.stack(extra), nodes=np.stack(nodes),
                                 q=np.stack(qs), q_dot=np.stack(commands), p=np.stack(ps), restarts=attempt)
        if on_step is not None:
            on_step(-len(commands))
    raise RuntimeError(f"the FEM did not converge in {max_restarts + 1} attempts of episode seed {seed}: "
                       f"{task.fem_status}")


def _network_inputs(task, cloud_options: dict[str, Any], subsets: int, sampling: str):
    """``inputs(cloud (M, 3), pixels (M,), rng) -> (cloud (N, 3), subsets (K, N, 3))``: one frame's network inputs."""
    if sampling == "fixed_pixels":
        rankings = pixel_rankings(1 + subsets, task.task_options.camera_pixels)
        pixel_options = {key: value for key, value in cloud_options.items() if key != "voxel"}

        def inputs(cloud, pixels, rng):
            ranked = ranked_pixel_clouds(cloud, pixels, rankings=rankings, **pixel_options)
            return ranked[0], ranked[1:]
    elif sampling == "farthest_point":
        def inputs(cloud, pixels, rng):
            prepared = prepare_cloud(cloud, **cloud_options)
            more = resampled_clouds(cloud, count=subsets, rng=rng, **cloud_options) if subsets else \
                np.empty((0, *prepared.shape), np.float32)
            return prepared, more
    else:
        raise ValueError(f"sampling must be one of {SAMPLINGS}, got {sampling!r}")
    return inputs


def _state(info: dict) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions (12,) rad and ROI features (3n,) m from an info dict."""
    return info["q"][0].numpy().astype(np.float64), info["features"][0].numpy().astype(np.float64)
