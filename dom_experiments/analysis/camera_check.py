"""Step a ManiSkill env that has a camera and keep its frames: proves simulation + rendering work here."""

from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from dom_experiments.storage.files import write_json
from dom_tasks.vulkan import configure_process


def step_with_camera(env_id: str, env_kwargs: Mapping[str, Any], steps: int, seed: int, out_dir: Path) -> dict:
    """Reset ``env_id``, take ``steps`` seeded random actions, save the first camera's first and last RGB frame.

    Returns a summary (also written to ``out_dir/camera_check.json``): camera name, frame shape, mean step
    time in ms, and the PNG paths.
    """
    configure_process()  # before sapien is imported
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401  (registers the stock envs)
    import matplotlib.pyplot as plt
    import numpy as np

    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    env = gym.make(env_id, **dict(env_kwargs))
    try:
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        camera = next(iter(obs["sensor_data"]))
        frames = [obs["sensor_data"][camera]["rgb"][0].cpu().numpy()]
        start = time.perf_counter()
        for _ in range(steps):
            obs, *_ = env.step(env.action_space.sample())
        step_ms = (time.perf_counter() - start) / steps * 1e3
        frames.append(obs["sensor_data"][camera]["rgb"][0].cpu().numpy())
    finally:
        env.close()
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for label, frame in zip(("first", "last"), frames, strict=True):
        path = out_dir / f"{camera}_{label}.png"
        plt.imsave(path, np.ascontiguousarray(frame))
        paths.append(str(path))
    summary = {
        "env_id": env_id,
        "camera": camera,
        "frame_shape": list(frames[-1].shape),
        "frame_mean_rgb": float(frames[-1].mean()),
        "steps": steps,
        "mean_step_ms": step_ms,
        "frames": paths,
    }
    write_json(out_dir / "camera_check.json", summary)
    return summary
