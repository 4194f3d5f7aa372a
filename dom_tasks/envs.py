"""Importing this module registers dom's tasks with ManiSkill (and gymnasium), like ``mani_skill.envs``."""

import dom_tasks  # noqa: F401  (configures Vulkan before sapien is imported)
from dom_tasks.tasks import letter_shape, slit_open, square_grab  # noqa: F401

TASK_IDS = ("DOM-SlitOpen-v1", "DOM-SquareGrab-v1", "DOM-LetterShape-v1")
