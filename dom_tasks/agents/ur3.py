"""The UR3 ManiSkill agent (uid ``"ur3"``): joint-velocity control in rad/s, clipped to a speed limit.

Public API:

- :class:`UR3`: registered with ManiSkill, so ``robot_uids="ur3"`` or ``("ur3", "ur3")`` loads it.
  Control modes ``pd_joint_vel`` (default; action (6,) rad/s clipped to ``joint_speed_clip``) and
  ``pd_joint_pos`` (action (6,) rad, absolute targets; for resets and scripted moves).
- :meth:`UR3.with_joint_speed_clip`: the same agent with another speed limit, to pass as a robot uid.
- Keyframes: ``ready`` (the task start pose: :data:`READY_TCP_POSITION`, tool pointing down, jaws towards
  +x of the base) and ``zero``.

Choosing the speed limit. ManiSkill builds agents from a class (``robot_uids`` holds names or classes), so
the limit is a class attribute, ``joint_speed_clip`` (rad/s, default 0.03 as in the paper). A task that
makes it configurable passes ``robot_uids=(UR3.with_joint_speed_clip(c),) * 2``; the subclass keeps
``uid = "ur3"``, so action/observation keys stay ``"ur3-0"``/``"ur3-1"``. It is cached per value.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import sapien
import torch
from mani_skill.agents.base_agent import BaseAgent, Keyframe
from mani_skill.agents.controllers.pd_joint_pos import PDJointPosControllerConfig
from mani_skill.agents.registration import register_agent
from mani_skill.utils.structs import Link, Pose

from dom_tasks.agents.joint_velocity import ClippedJointVelControllerConfig
from dom_tasks.agents.ur3_model import JOINT_NAMES, UR3_DH, ur3_urdf_path

PAPER_JOINT_SPEED_CLIP = 0.03
"""rad/s: the paper's joint speed limit for both UR3s."""

READY_TCP_POSITION = (0.37, 0.0, 0.10)
"""m, in ``base_link``: where the ``ready`` keyframe puts the TCP (with ``tcp`` z pointing down)."""

READY_QPOS = np.array([-0.326785, -1.176745, 1.950187, -2.344239, -1.570796, -1.897582])
"""rad: elbow-up solution of the UR3's inverse kinematics for :data:`READY_TCP_POSITION`, tool down."""


@register_agent()
class UR3(BaseAgent):
    """UR3 (CB3) with a rigid clamp; links ``base_link`` ... ``tool0``, ``clamp``, ``tcp``.

    Gravity is compensated (ManiSkill disables it on the robot's links), so joints hold still at zero
    command. Self-collisions are off: the links' primitive shapes overlap at the joints.
    """

    uid = "ur3"
    urdf_path = str(ur3_urdf_path())
    disable_self_collisions = True

    joint_speed_clip: float = PAPER_JOINT_SPEED_CLIP
    """rad/s, applied to every joint by ``pd_joint_vel``."""
    velocity_damping = 100.0
    """N m s/rad: gain of the velocity drive (torque = damping * speed error, capped at the effort limit)."""
    position_stiffness = 1000.0
    """N m/rad, ``pd_joint_pos``."""
    position_damping = 100.0
    """N m s/rad, ``pd_joint_pos``."""

    arm_joint_names = list(JOINT_NAMES)
    effort_limits = [j.effort_limit for j in UR3_DH]
    tcp_link_name = "tcp"
    flange_link_name = "tool0"

    keyframes = dict(
        ready=Keyframe(qpos=READY_QPOS, pose=sapien.Pose()),
        zero=Keyframe(qpos=np.zeros(6), pose=sapien.Pose()),
    )

    @classmethod
    def with_joint_speed_clip(cls, clip: float) -> type[UR3]:
        """A subclass of this agent whose ``pd_joint_vel`` clips at ``clip`` rad/s (same uid)."""
        return _with_joint_speed_clip(cls, _checked_speed_clip(clip))

    @property
    def _controller_configs(self):
        clip = _checked_speed_clip(self.joint_speed_clip)
        return dict(
            pd_joint_vel=ClippedJointVelControllerConfig(
                self.arm_joint_names,
                lower=-clip,
                upper=clip,
                damping=self.velocity_damping,
                force_limit=self.effort_limits,
            ),
            pd_joint_pos=PDJointPosControllerConfig(
                self.arm_joint_names,
                lower=None,
                upper=None,
                stiffness=self.position_stiffness,
                damping=self.position_damping,
                force_limit=self.effort_limits,
                normalize_action=False,
            ),
        )

    def _after_loading_articulation(self):
        # SAPIEN's URDF loader ignores <limit velocity>: give PhysX the UR3's joint speed limits (rad/s).
        for dh in UR3_DH:
            for joint in self.robot.joints_map[dh.name]._objs:
                joint.set_max_velocity(dh.velocity_limit)

    def _after_init(self):
        self.tcp: Link = self.robot.links_map[self.tcp_link_name]
        self.flange: Link = self.robot.links_map[self.flange_link_name]

    @property
    def tcp_pose(self) -> Pose:
        """World pose of the TCP (batched over envs)."""
        return self.tcp.pose

    @property
    def tcp_pose_wxyz(self) -> torch.Tensor:
        """(num_envs, 7): TCP position (m) and orientation quaternion (w, x, y, z), world frame."""
        return self.tcp.pose.raw_pose


def _checked_speed_clip(clip: float) -> float:
    fastest_allowed = min(j.velocity_limit for j in UR3_DH)
    if not 0.0 < clip <= fastest_allowed:
        raise ValueError(f"joint_speed_clip must be in (0, {fastest_allowed:.4f}] rad/s, got {clip}")
    return float(clip)


@cache
def _with_joint_speed_clip(cls: type[UR3], clip: float) -> type[UR3]:
    name = f"{cls.__name__}SpeedClip{clip:g}".replace(".", "p")
    return type(name, (cls,), {"joint_speed_clip": clip, "__module__": __name__})
