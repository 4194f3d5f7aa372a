"""Importing this module registers dom's tasks with ManiSkill (and gymnasium), like ``mani_skill.envs``."""

from mani_skill.utils.registration import REGISTERED_ENVS

from dom_tasks.tasks import letter_shape, slit_open, square_grab  # noqa: F401  (each registers its task)
from dom_tasks.tasks.sponge_env import SpongeTaskEnv

TASK_IDS = tuple(uid for uid, spec in REGISTERED_ENVS.items() if issubclass(spec.cls, SpongeTaskEnv))
"""The ids of dom's tasks, in registration order (read from ManiSkill's registry, not typed out)."""
