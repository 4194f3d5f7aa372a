"""A scripted demonstration policy: drive the joints straight to the current stage's target configuration.

Privileged (it reads the task's target joint positions), so it is for videos and checks, not a
controller plugin.
"""

from __future__ import annotations

import numpy as np

from dom_tasks.agents import flat_qpos


def joint_line_action(task, gain: float = 1.0) -> np.ndarray:
    """Joint velocities (12,) rad/s: ``gain * (q*_stage - q)``, scaled so no joint exceeds the speed limit.

    Args:
        task: the unwrapped :class:`~dom_tasks.tasks.sponge_env.SpongeTaskEnv`.
        gain: 1/s.
    """
    error = task.targets[task.stage]["qpos"] - flat_qpos(task.agent)[0].cpu().numpy()
    q_dot = gain * error
    limit = task.task_options.joint_speed_clip
    largest = np.abs(q_dot).max()
    return q_dot if largest <= limit else q_dot * (limit / largest)
