"""Record a video of a scripted episode per task (ManiSkill's RecordEpisode), from the overview camera.

    python tools/record.py [--tasks DOM-SlitOpen-v1 ...] [--seed 0] [--out videos/]

The scripted policy drives the joints straight to each stage's target (dom_tasks.tasks.scripted). Videos
go to ``<out>/<task>/<date_time>/``, so a new run never overwrites an older video.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium as gym
from mani_skill.utils.wrappers.record import RecordEpisode
from tqdm import tqdm

import dom_tasks.envs
from dom_tasks.tasks.scripted import joint_line_action


def record(task_id: str, seed: int, out: Path) -> Path:
    env = gym.make(task_id, obs_mode="state", sim_backend="physx_cpu", render_backend="sapien_cpu",
                   render_mode="rgb_array")
    directory = out / task_id / time.strftime("%Y-%m-%d_%H-%M-%S")
    env = RecordEpisode(env, str(directory), save_trajectory=False, save_video=True, video_fps=10,
                        info_on_video=False, max_steps_per_video=env.unwrapped.task_spec.max_episode_steps)
    env.reset(seed=seed)
    task = env.unwrapped
    held = 0
    for _ in tqdm(range(task.task_spec.max_episode_steps), desc=task_id):
        _, _, _, _, info = env.step(joint_line_action(task))
        held = held + 1 if bool(info["success"][0]) else 0
        if held >= 10:
            break
    env.close()
    return directory


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=list(dom_tasks.envs.TASK_IDS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("videos"))
    args = parser.parse_args()
    for task_id in args.tasks:
        print(f"{task_id}: {record(task_id, args.seed, args.out)}")


if __name__ == "__main__":
    main()
