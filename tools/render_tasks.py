"""Render each task's start and targets with the env's own cameras: the pictures of the README and docs/tasks.md.

    python tools/render_tasks.py [--tasks DOM-SlitOpen-v1 ...] [--seed 0] [--out docs/tasks]

Per task, after ``reset(seed)``, from the task's top camera (the one the perception reads, 320 x 240 by default):
``<out>/<task>_start.png`` and ``<out>/<task>_target_<stage>.png`` for each stage's target (the arms at the
target joints, the sponge at its recorded equilibrium there, as the env renders its target clouds). Also
``<out>/scene.png``: the first task's start from the env's overview camera (``render_mode="rgb_array"``), arms,
sponge and table. Nothing is simulated beyond the reset; on a CPU renderer (Mesa lavapipe) a task takes ~15 s.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
from PIL import Image

import dom_tasks.envs  # noqa: F401  (registers the tasks, configures the renderer)
from dom_tasks.scene.camera import CAMERA_UID, capture_object_cloud

TASKS = ("DOM-SlitOpen-v1", "DOM-SquareGrab-v1", "DOM-LetterShape-v1")


def as_image(pixels) -> Image.Image:
    """An RGB picture from a renderer's (H, W, 3|4) or (1, H, W, 3|4) array, uint8 or float in [0, 1]."""
    array = pixels.cpu().numpy() if hasattr(pixels, "cpu") else np.asarray(pixels)
    if array.ndim == 4:
        array = array[0]
    if array.dtype != np.uint8:
        array = (np.clip(array, 0.0, 1.0) * 255).round().astype(np.uint8)
    return Image.fromarray(array[..., :3])


def render_task(task_id: str, seed: int, out: Path, scene: bool = False) -> list[Path]:
    """Write the task's start and stage-target pictures (and, with ``scene``, the overview); return the paths."""
    env = gym.make(task_id, obs_mode="state", sim_backend="physx_cpu", render_backend="sapien_cpu",
                   render_mode="rgb_array")
    try:
        env.reset(seed=seed)
        task = env.unwrapped
        written = []
        if scene:
            written.append(out / "scene.png")
            as_image(env.render()).save(written[-1], optimize=True)
        task._update_render()
        _, _, start = capture_object_cloud(task.scene.sensors[CAMERA_UID], task.sponge_render.segmentation_id)
        written.append(out / f"{task_id}_start.png")
        as_image(start).save(written[-1], optimize=True)
        for target in task.targets:  # their top-camera RGB, rendered by the env at reset
            written.append(out / f"{task_id}_target_{target['name']}.png")
            as_image(target["rgb"]).save(written[-1], optimize=True)
        return written
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("docs/tasks"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for index, task_id in enumerate(args.tasks):
        for path in render_task(task_id, args.seed, args.out, scene=index == 0):
            print(path)


if __name__ == "__main__":
    main()
