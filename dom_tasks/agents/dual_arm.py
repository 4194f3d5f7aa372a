"""Two UR3s facing each other across the table, and the flat 12-D view controllers speak.

Layout (world frame: z up, table top at ``base_height``): the two bases sit on the x axis, ``separation``
apart, each ``base_link`` +x pointing at the other. The **left** arm is ManiSkill agent 0 (key ``"ur3-0"``)
at x = -separation/2; the **right** arm is agent 1 (``"ur3-1"``) at x = +separation/2, turned by pi about
z. "Left" is as seen from the front of the table (from -y, looking towards +y).

Flat order: everything 12-D is the left arm's six joints (shoulder_pan ... wrist_3) then the right arm's.

Public API:

- :class:`DualArmLayout`: base placement; ``base_poses()`` for ``BaseEnv._load_agent(options, poses)``.
- :func:`reset_arms`: set both arms' root poses, joint positions (12,) rad and zero velocities, and reset
  their controllers (mani-skill 3.0.1's ``MultiAgent.reset(init_qpos)`` indexes ``init_qpos`` wrongly).
- :func:`action_dict`: a flat (..., 12) action into ManiSkill's ``{"ur3-0": (..., 6), "ur3-1": ...}``.
- :func:`flat_qpos`, :func:`flat_qvel`: (num_envs, 12) rad, rad/s; :func:`tcp_poses`: (num_envs, 2, 7)
  world TCP position (m) + quaternion wxyz, left then right.
- :class:`FlatDualArmAction`: a gymnasium ``ActionWrapper`` taking the flat action.

In a task (``BaseEnv`` subclass)::

    layout = DualArmLayout()
    def __init__(self, *args, robot_uids=("ur3", "ur3"), **kwargs): ...
    def _load_agent(self, options):
        super()._load_agent(options, self.layout.base_poses())
    def _initialize_episode(self, env_idx, options):
        reset_arms(self.agent, np.concatenate([READY_QPOS, READY_QPOS]), self.layout)
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import sapien
import torch
from mani_skill.agents.multi_agent import MultiAgent

from dom_tasks.agents.ur3 import UR3
from dom_tasks.common.joints import ARM_DOF, NUM_JOINTS

ARM_NAMES = ("left", "right")


@dataclass(frozen=True)
class DualArmLayout:
    """Base placement: bases ``separation`` m apart on the world x axis at height ``base_height`` m."""

    separation: float = 0.9
    base_height: float = 0.0

    def __post_init__(self):
        if not self.separation > 0:
            raise ValueError(f"separation must be positive, got {self.separation}")

    def base_poses(self) -> list[sapien.Pose]:
        """World poses of the left and right ``base_link``, each facing the other (x towards the centre)."""
        half = self.separation / 2
        facing_minus_x = [0.0, 0.0, 0.0, 1.0]  # wxyz: pi about z
        return [
            sapien.Pose(p=[-half, 0.0, self.base_height]),
            sapien.Pose(p=[half, 0.0, self.base_height], q=facing_minus_x),
        ]


def arms(agent: MultiAgent) -> list[UR3]:
    """The two UR3 agents of ``agent``, left then right; ValueError if it is not two UR3s."""
    members = list(getattr(agent, "agents", []))
    if len(members) != 2 or not all(isinstance(member, UR3) for member in members):
        raise ValueError(f"expected a MultiAgent of two UR3s (robot_uids=('ur3', 'ur3')), got {agent!r}")
    return members


def reset_arms(agent: MultiAgent, qpos, layout: DualArmLayout) -> None:
    """Place both bases per ``layout`` and set joint positions ``qpos`` ((12,) or (num_envs, 12), rad).

    Velocities are zeroed and both controllers reset (position targets = ``qpos``, velocity targets = 0).
    """
    qpos = _checked_flat(qpos, "qpos")
    for index, (arm, pose) in enumerate(zip(arms(agent), layout.base_poses(), strict=True)):
        arm.robot.set_root_pose(pose)
        arm.reset(init_qpos=qpos[..., index * ARM_DOF : (index + 1) * ARM_DOF])
        arm.controller.reset()


def action_dict(agent: MultiAgent, action) -> dict[str, torch.Tensor]:
    """Split a flat (12,) or (num_envs, 12) action into ManiSkill's dict keyed ``"ur3-0"``, ``"ur3-1"``."""
    arms(agent)
    action = _checked_flat(action, "action")
    return {key: action[..., i * ARM_DOF : (i + 1) * ARM_DOF] for i, key in enumerate(agent.agents_dict)}


def flat_qpos(agent: MultiAgent) -> torch.Tensor:
    """(num_envs, 12) joint positions, rad, left arm then right."""
    return torch.cat([arm.robot.get_qpos() for arm in arms(agent)], dim=-1)


def flat_qvel(agent: MultiAgent) -> torch.Tensor:
    """(num_envs, 12) joint velocities, rad/s, left arm then right."""
    return torch.cat([arm.robot.get_qvel() for arm in arms(agent)], dim=-1)


def tcp_poses(agent: MultiAgent) -> torch.Tensor:
    """(num_envs, 2, 7) world TCP poses: position (m) and quaternion (w, x, y, z); left then right."""
    return torch.stack([arm.tcp_pose_wxyz for arm in arms(agent)], dim=-2)


class FlatDualArmAction(gym.ActionWrapper):
    """Lets a two-UR3 ManiSkill env take a flat 12-D action (left arm first) in the current control mode.

    The action space is the two arms' boxes concatenated: (12,) rad/s in ``pd_joint_vel``, bounded by the
    speed clip. NaN actions raise ValueError; out-of-range values are clipped by the controller.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        spaces = list(env.action_space.spaces.values())
        arms(env.unwrapped.agent)
        self.action_space = gym.spaces.Box(
            low=np.concatenate([s.low for s in spaces], axis=-1),
            high=np.concatenate([s.high for s in spaces], axis=-1),
            dtype=np.float32,
        )

    def action(self, action) -> dict[str, torch.Tensor]:
        return action_dict(self.env.unwrapped.agent, action)


def _checked_flat(values, what: str) -> torch.Tensor:
    values = torch.as_tensor(values, dtype=torch.float32)
    if values.ndim not in (1, 2) or values.shape[-1] != NUM_JOINTS:
        raise ValueError(f"{what} must have shape (12,) or (num_envs, 12), got {tuple(values.shape)}")
    if not torch.isfinite(values).all():
        raise ValueError(f"{what} contains NaN or inf: {values}")
    return values
