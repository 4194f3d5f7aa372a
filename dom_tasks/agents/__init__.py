"""The UR3 agent (registered with ManiSkill as ``"ur3"``) and the two-arm helpers the sponge tasks use.

Importing this package configures the renderer (:func:`dom_tasks.vulkan.configure_process`) and registers the agent.

- :mod:`dom_tasks.agents.ur3_model`: DH table, limits, masses, clamp, generated URDF.
- :mod:`dom_tasks.agents.ur3`: the ManiSkill agent (``pd_joint_vel`` clipped at 0.03 rad/s, ``pd_joint_pos``).
- :mod:`dom_tasks.agents.dual_arm`: two facing arms, ``reset_arms``, the flat 12-D action/state view, action
  checks (``check_action``) and saving / restoring the arms' state (``arms_state``, ``restore_arms``).
"""

from dom_tasks.vulkan import configure_process

configure_process()  # before sapien is imported
from dom_tasks.agents.dual_arm import (
    ARM_NAMES,
    ArmsState,
    CheckedAction,
    DualArmLayout,
    FlatDualArmAction,
    action_dict,
    arms_state,
    check_action,
    flat_qpos,
    flat_qvel,
    reset_arms,
    restore_arms,
    tcp_poses,
)
from dom_tasks.agents.ur3 import PAPER_JOINT_SPEED_CLIP, READY_QPOS, UR3
from dom_tasks.agents.ur3_model import CLAMP, JOINT_NAMES, UR3_DH

__all__ = [
    "ARM_NAMES",
    "CLAMP",
    "JOINT_NAMES",
    "PAPER_JOINT_SPEED_CLIP",
    "READY_QPOS",
    "UR3",
    "UR3_DH",
    "ArmsState",
    "CheckedAction",
    "DualArmLayout",
    "FlatDualArmAction",
    "action_dict",
    "arms_state",
    "check_action",
    "flat_qpos",
    "flat_qvel",
    "reset_arms",
    "restore_arms",
    "tcp_poses",
]
