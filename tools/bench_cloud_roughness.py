"""Where a camera cloud's frame-to-frame roughness comes from: the centroid roughness after each stage of the
cloud preparation, along a smooth motion of the sponge.

``python tools/bench_cloud_roughness.py [--task slit_open] [--steps 40] [--seed 0] [--voxel 0.0015]
[--num-points 2048] [--resamples 8] [--perception NAME]``: drives the arms with the held-out sets' smooth sinusoids
(:class:`~dom_experiments.collection.motions.SmoothSinusoids`) and prints, for the raw camera points of the sponge,
the voxel-thinned cloud, the cleaned one (:func:`~dom_experiments.loop.clouds.clean_cloud`), its
farthest-point subset from the first point (:func:`~dom_experiments.loop.clouds.prepare_cloud`, the training
clouds), one from a random point (the loop's reading), the mean of ``--resamples`` of those and the fixed-pixel
input of ``cloud_sampling=fixed_pixels``, the RMS second difference of the cloud's centroid
(:func:`perception.common.metrics.roughness`, mm per frame) beside the FEM material's: a network that reads the
cloud cannot be smoother than what it is given.

With ``--perception NAME`` (a learned extractor of configs/perception, its task's weights) it also prints the
roughness of that extractor's keypoints (mm per frame) on each network input: the farthest-point subsets as above,
and the fixed-pixel inputs of ``cloud_sampling=fixed_pixels``
(:func:`~dom_experiments.loop.clouds.ranked_pixel_clouds`: no voxels, no farthest points), one ranking and
the mean over ``--resamples`` rankings.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch

import dom_tasks.envs  # noqa: F401  (registers the tasks)
import perception
from dom_experiments.collection.motions import make_motion
from dom_experiments.config import group_config, perception_config
from dom_experiments.loop.clouds import (
    clean_cloud,
    pixel_rankings,
    prepare_cloud,
    ranked_pixel_clouds,
    resampled_clouds,
    voxel_thin,
)
from dom_experiments.loop.features import FeatureReader
from perception.common.metrics import roughness


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="slit_open", help="a configs/task option")
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--voxel", type=float, default=0.0015, help="thinning cube, m (configs/collect.yaml)")
    parser.add_argument("--num-points", type=int, default=2048)
    parser.add_argument("--resamples", type=int, default=8)
    parser.add_argument("--perception", default=None, help="a learned configs/perception option: keypoint roughness")
    args = parser.parse_args()
    if args.steps < 3:
        raise SystemExit("--steps must be at least 3")
    torch.set_num_threads(1)
    task_cfg = group_config("task", args.task)
    env = gym.make(task_cfg["env_id"], **{**task_cfg["env_kwargs"], "obs_mode": "pointcloud", "target_scale": 0.0})
    task, rng = env.unwrapped, np.random.default_rng(args.seed)
    obs, info = env.reset(seed=args.seed)
    q = info["q"][0].numpy().astype(np.float64)
    motion = make_motion({"kind": "smooth"}, rng, q, task.control_timestep, task.task_options.joint_speed_clip)
    stages = ("raw camera points", f"voxel-thinned ({1e3 * args.voxel:g} mm)", "cleaned", "farthest-point, first",
              "farthest-point, random", f"mean of {args.resamples} farthest-point", "fixed pixels",
              "FEM material (all nodes)")
    ranking = pixel_rankings(1, task.task_options.camera_pixels)
    centroids = {name: [] for name in stages}
    extractor = None if args.perception is None else perception.make(
        perception_config(args.perception, [f"task={args.task}"]))
    inputs = ("farthest-point, first", "farthest-point, random", f"mean of {args.resamples} farthest-point",
              "fixed pixels", f"mean of {args.resamples} fixed-pixel rankings")
    keypoints = {name: [] for name in inputs}
    fixed_pixels = None if extractor is None else FeatureReader(extractor, env, sampling="fixed_pixels")
    for step in range(args.steps):
        obs, _, _, _, info = env.step(motion(step, q))
        q = info["q"][0].numpy().astype(np.float64)
        raw, pixels = task.sponge_cloud(obs), task.sponge_pixels(obs)
        subsets = resampled_clouds(raw, args.num_points, args.resamples, rng, voxel=args.voxel)
        if extractor is not None:
            first = extractor(prepare_cloud(raw, args.num_points, args.voxel))
            sampled = extractor(subsets)
            fixed = fixed_pixels.subset_keypoints(raw, args.resamples, pixels)
            for name, value in zip(inputs, (first, sampled[0], sampled.mean(axis=0), fixed[0], fixed.mean(axis=0)),
                                   strict=True):
                keypoints[name].append(value)
        prepared = (raw, voxel_thin(raw, args.voxel), clean_cloud(raw, args.num_points, args.voxel),
                    prepare_cloud(raw, args.num_points, args.voxel), subsets[0], subsets.reshape(-1, 3),
                    ranked_pixel_clouds(raw, pixels, args.num_points, ranking)[0],
                    task.sponge_sim.positions[0])
        for name, points in zip(stages, prepared, strict=True):
            centroids[name].append(np.asarray(points, dtype=np.float64).mean(axis=0))
    env.close()
    print(f"{args.task}, seed {args.seed}, {args.steps} steps of smooth motion, {len(raw)} camera points at the end")
    for name, values in centroids.items():
        print(f"{name:<32s} centroid roughness {1e3 * roughness(np.array(values)[:, None]):6.3f} mm")
    for name, values in keypoints.items() if extractor is not None else ():
        print(f"{args.perception} on {name:<36s} keypoint roughness {1e3 * roughness(np.array(values)):6.3f} mm")



if __name__ == "__main__":
    main()
