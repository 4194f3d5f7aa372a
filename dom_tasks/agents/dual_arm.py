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
- :func:`check_action`: an action as a step receives it (flat, batched or ManiSkill's dict) validated against
  the arms' action spaces: the flat float32 action and how many components lie beyond the bounds (which
  the controller clips); a wrong type, shape, key set, a non-finite value or one absurdly beyond the
  bounds is refused naming what was received and what is allowed.
- :func:`arms_state`, :func:`restore_arms`: the arms' joint positions, velocities, forces and drive
  targets, saved and put back (to undo a control step).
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
from typing import NamedTuple

import gymnasium as gym
import numpy as np
import sapien
import torch
from mani_skill.agents.multi_agent import MultiAgent

from dom_tasks.agents.ur3 import UR3
from dom_tasks.common.checks import is_real, require
from dom_tasks.common.joints import ARM_DOF, NUM_JOINTS

ARM_NAMES = ("left", "right")

ABSURD_ACTION_FACTOR = 1e6
""":func:`check_action` refuses an action component more than this many times its bound's magnitude (a unit or
scale bug, not a command to saturate); components beyond the bound by less are clipped by the controller."""


@dataclass(frozen=True)
class DualArmLayout:
    """Base placement: bases ``separation`` m apart on the world x axis at height ``base_height`` m."""

    separation: float = 0.9
    base_height: float = 0.0

    def __post_init__(self):
        require("separation", self.separation, is_real(self.separation) and self.separation > 0, "positive")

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


class CheckedAction(NamedTuple):
    """An action that :func:`check_action` accepted.

    Attributes:
        flat: (num_envs, 12) float32, left arm first, as received (the controller clips it to the bounds).
        beyond_bounds: how many of its components lie outside the action space's bounds (are clipped).
        beyond_per_env: (num_envs,) int64, the same count per env.
    """

    flat: torch.Tensor
    beyond_bounds: int
    beyond_per_env: torch.Tensor


def check_action(agent: MultiAgent, action, absurd_factor: float | None = ABSURD_ACTION_FACTOR) -> CheckedAction:
    """Validate a dual-arm action against the arms' action spaces (their current control mode's bounds).

    Accepted: a flat (12,) or (num_envs, 12) array (numpy, torch, or a nested sequence of numbers), or
    ManiSkill's dict ``{"ur3-0": (6,), "ur3-1": (6,)}`` (or (num_envs, 6) each). Refused, before anything is
    counted or sent: TypeError for a value that is not an array of real numbers (a string, None, bools) or a
    dict's value that is not; ValueError for another shape or key set (naming the shape received, the shapes
    allowed and the bounds), for a NaN or inf component ("non-finite"), and for a finite component more than
    ``absurd_factor`` times its bound's magnitude (None: no such check). A finite component beyond the
    bounds by less is accepted, counted in :attr:`CheckedAction.beyond_bounds`; the controller clips it.
    """
    members = arms(agent)
    low, high = action_bounds(agent)
    return check_flat_action(action, list(agent.agents_dict), members[0].robot.get_qpos().shape[0], low, high,
                             _action_unit(agent), absurd_factor)


def check_flat_action(action, keys: list[str], num_envs: int, low: np.ndarray, high: np.ndarray, unit: str,
                      absurd_factor: float | None = ABSURD_ACTION_FACTOR) -> CheckedAction:
    """:func:`check_action` for arms given by their action ``keys`` (left first), ``num_envs``, the (12,)
    float32 bounds ``low``, ``high`` and their ``unit``: what :func:`check_action` does, for any dual-arm env
    (the batched env's kinematic arms too). A (12,) action or dict of (6,) goes to every env."""
    allowed = _allowed_actions(keys, num_envs, low, high, unit)
    if isinstance(action, dict):
        if set(action) != set(keys):
            raise ValueError(f"action: expected {allowed}; got a dict with keys {sorted(map(str, action))}")
        parts = {key: _real_array(action[key], f"action[{key!r}]", allowed) for key in keys}
        shapes = {key: part.shape for key, part in parts.items()}
        if len(set(shapes.values())) != 1 or next(iter(shapes.values())) not in ((ARM_DOF,), (num_envs, ARM_DOF)):
            raise ValueError(f"action: expected {allowed}; got a dict of shapes "
                             f"{ {key: tuple(shape) for key, shape in shapes.items()} }")
        flat = np.concatenate([parts[key] for key in keys], axis=-1)
    else:
        flat = _real_array(action, "action", allowed)
        if flat.shape not in ((NUM_JOINTS,), (num_envs, NUM_JOINTS)):
            raise ValueError(f"action: expected {allowed}; got an array of shape {tuple(flat.shape)}")
    flat = np.broadcast_to(flat, (num_envs, NUM_JOINTS))
    bad = ~np.isfinite(flat)
    if bad.any():
        raise ValueError(f"action is non-finite (NaN or inf) at component(s) {_where(bad)}: "
                         f"{flat[bad].tolist()} (expected {allowed})")
    if absurd_factor is not None:
        magnitude = np.maximum(np.abs(low), np.abs(high)).astype(np.float64)
        absurd = np.isfinite(magnitude) & (np.abs(flat) > absurd_factor * magnitude)
        if absurd.any():
            raise ValueError(f"action component(s) {_where(absurd)} = {flat[absurd].tolist()} are more than "
                             f"{absurd_factor:g} times the bound ({_bounds_text(low, high, unit)}):"
                             " refused, not clipped (a unit or scale error?)")
    limit = np.finfo(np.float32).max
    flat32 = torch.from_numpy(np.clip(flat, -limit, limit).astype(np.float32))
    beyond = (flat32 < torch.from_numpy(low)) | (flat32 > torch.from_numpy(high))
    return CheckedAction(flat32, int(beyond.sum()), beyond.sum(dim=1))


def action_bounds(agent: MultiAgent) -> tuple[np.ndarray, np.ndarray]:
    """(12,) float32 lower and upper bounds of the arms' actions in their current control mode (rad/s in
    ``pd_joint_vel``), left arm first."""
    spaces = [arm.single_action_space for arm in arms(agent)]
    return (np.concatenate([space.low for space in spaces]).astype(np.float32),
            np.concatenate([space.high for space in spaces]).astype(np.float32))


def _action_unit(agent: MultiAgent) -> str:
    return "rad/s" if all(arm.control_mode == "pd_joint_vel" for arm in arms(agent)) else "rad"


def _bounds_text(low: np.ndarray, high: np.ndarray, unit: str) -> str:
    if np.all(low == low[0]) and np.all(high == high[0]):
        if low[0] == -high[0]:
            return f"+-{float(high[0]):g} {unit} per joint"
        return f"[{float(low[0]):g}, {float(high[0]):g}] {unit} per joint"
    return f"[{', '.join(f'{float(a):g}' for a in low)}] to [{', '.join(f'{float(b):g}' for b in high)}] {unit}"


def _allowed_actions(keys: list[str], num_envs: int, low: np.ndarray, high: np.ndarray, unit: str) -> str:
    arrays = f"({NUM_JOINTS},) or ({num_envs}, {NUM_JOINTS})"
    per_arm = ", ".join(f'"{key}": ({ARM_DOF},)' for key in keys)
    return (f"an array of shape {arrays} or the dict {{{per_arm}}} (or ({num_envs}, {ARM_DOF}) each), left arm "
            f"first, within {_bounds_text(low, high, unit)} (beyond: clipped and counted)")


def _where(mask: np.ndarray) -> list:
    """Indices of the True entries of a (num_envs, 12) mask: flat component indices for one env."""
    rows, cols = np.nonzero(mask)
    return cols.tolist() if mask.shape[0] == 1 else list(zip(rows.tolist(), cols.tolist(), strict=True))


def _real_array(values, what: str, allowed: str = "") -> np.ndarray:
    """``values`` as a float64 numpy array; TypeError naming ``what``, the type and ``allowed`` if it is not an
    array (or nested sequence) of real numbers."""
    expected = f"{what} must be an array of real numbers{f' ({allowed})' if allowed else ''}, got"
    if values is None or isinstance(values, (str, bytes, dict)):
        raise TypeError(f"{expected} {type(values).__name__} {values!r:.80}")
    if isinstance(values, torch.Tensor):
        values = values.detach().cpu().numpy()
    try:
        array = np.asarray(values)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{expected} {type(values).__name__}: {err}") from None
    if array.dtype.kind not in "iuf":
        raise TypeError(f"{expected} {type(values).__name__} of dtype {array.dtype}: {values!r:.80}")
    return array.astype(np.float64)


def flat_qpos(agent: MultiAgent) -> torch.Tensor:
    """(num_envs, 12) joint positions, rad, left arm then right."""
    return torch.cat([arm.robot.get_qpos() for arm in arms(agent)], dim=-1)


def flat_qvel(agent: MultiAgent) -> torch.Tensor:
    """(num_envs, 12) joint velocities, rad/s, left arm then right."""
    return torch.cat([arm.robot.get_qvel() for arm in arms(agent)], dim=-1)


def tcp_poses(agent: MultiAgent) -> torch.Tensor:
    """(num_envs, 2, 7) world TCP poses: position (m) and quaternion (w, x, y, z); left then right."""
    return torch.stack([arm.tcp_pose_wxyz for arm in arms(agent)], dim=-2)


@dataclass(frozen=True)
class ArmsState:
    """What :func:`restore_arms` puts back: per arm (left, right), joint positions (rad), velocities (rad/s),
    applied joint forces (N m), the drives' position and velocity targets (num_envs, 6) each, and its
    controller's own state (ManiSkill's ``get_controller_state``)."""

    qpos: tuple[torch.Tensor, torch.Tensor]
    qvel: tuple[torch.Tensor, torch.Tensor]
    qf: tuple[torch.Tensor, torch.Tensor]
    drive_targets: tuple[torch.Tensor, torch.Tensor]
    drive_velocities: tuple[torch.Tensor, torch.Tensor]
    controllers: tuple[dict, dict]


def arms_state(agent: MultiAgent) -> ArmsState:
    """The arms' joint state and drive targets now (copies), for :func:`restore_arms`."""
    members = arms(agent)

    def each(read) -> tuple:
        return tuple(read(arm).clone() for arm in members)

    return ArmsState(qpos=each(lambda arm: arm.robot.get_qpos()), qvel=each(lambda arm: arm.robot.get_qvel()),
                     qf=each(lambda arm: arm.robot.get_qf()),
                     drive_targets=each(lambda arm: arm.robot.get_drive_targets()),
                     drive_velocities=each(lambda arm: arm.robot.get_drive_velocities()),
                     controllers=tuple(arm.get_controller_state() for arm in members))


def restore_arms(agent: MultiAgent, state: ArmsState) -> None:
    """Put the arms back to ``state`` (from :func:`arms_state`): joint positions, velocities, forces, drive
    targets and controller state (the bases do not move). The links' poses (the TCPs) follow the joint
    positions at once."""
    members = arms(agent)
    for index, arm in enumerate(members):
        robot = arm.robot
        robot.set_qpos(state.qpos[index])
        robot.set_qvel(state.qvel[index])
        robot.set_qf(state.qf[index])
        joints = robot.get_active_joints()
        robot.set_joint_drive_targets(state.drive_targets[index], joints)
        robot.set_joint_drive_velocity_targets(state.drive_velocities[index], joints)
        arm.set_controller_state(state.controllers[index])
    if members[0].device.type == "cuda":  # as ManiSkill's BaseAgent.set_state: push to the GPU buffers
        scene = members[0].scene
        scene._gpu_apply_all()
        scene.px.gpu_update_articulation_kinematics()
        scene._gpu_fetch_all()


def arms_drive_state(agent: MultiAgent) -> dict[str, torch.Tensor]:
    """What ManiSkill's articulation state (root pose, joint positions and velocities) leaves out, copies of
    (num_envs, 12) each, left arm first: applied joint forces ``qf`` (N m) and the drives' position
    (``drive_targets``, rad) and velocity (``drive_velocities``, rad/s) targets."""
    members = arms(agent)
    return dict(qf=torch.cat([arm.robot.get_qf() for arm in members], dim=-1).clone(),
                drive_targets=torch.cat([arm.robot.get_drive_targets() for arm in members], dim=-1).clone(),
                drive_velocities=torch.cat([arm.robot.get_drive_velocities() for arm in members], dim=-1).clone())


def set_arms_drive_state(agent: MultiAgent, state: dict) -> None:
    """Put back an :func:`arms_drive_state` (numpy or torch leaves, (12,) or (num_envs, 12))."""
    for index, arm in enumerate(arms(agent)):
        robot, joints = arm.robot, arm.robot.get_active_joints()
        part = {key: torch.as_tensor(np.asarray(value), dtype=torch.float32).reshape(-1, 2 * ARM_DOF)
                [:, index * ARM_DOF: (index + 1) * ARM_DOF] for key, value in state.items()}
        robot.set_qf(part["qf"])
        robot.set_joint_drive_targets(part["drive_targets"], joints)
        robot.set_joint_drive_velocity_targets(part["drive_velocities"], joints)


class FlatDualArmAction(gym.ActionWrapper):
    """Lets a two-UR3 ManiSkill env take a flat 12-D action (left arm first) in the current control mode.

    The action space is the two arms' boxes concatenated: (12,) rad/s in ``pd_joint_vel``, bounded by the
    speed clip; it is also :attr:`single_action_space` (one env), which ManiSkill's wrappers read
    (``RecordEpisode`` samples it at reset). Non-finite (NaN, inf) actions raise ValueError; out-of-range values
    are clipped by the controller.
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
        self.single_action_space = self.action_space

    def action(self, action) -> dict[str, torch.Tensor]:
        return action_dict(self.env.unwrapped.agent, action)


def _checked_flat(values, what: str) -> torch.Tensor:
    array = _real_array(values, what)  # float64: a value beyond float32's range is still seen as finite
    if array.ndim not in (1, 2) or array.shape[-1] != NUM_JOINTS:
        raise ValueError(f"{what} must have shape (12,) or (num_envs, 12), got {tuple(array.shape)}")
    if not np.isfinite(array).all():
        raise ValueError(f"{what} is non-finite (NaN or inf): {array}")
    if np.abs(array).max(initial=0.0) > np.finfo(np.float32).max:
        raise ValueError(f"{what} is beyond float32's range: {array}")
    return torch.as_tensor(values, dtype=torch.float32) if isinstance(values, torch.Tensor) else \
        torch.from_numpy(array.astype(np.float32))
