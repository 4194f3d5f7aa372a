"""The UR3 agent against references: ROS ur_description's default kinematics, an independent numpy DH
forward kinematics, the UR3 (CB3) data sheet (limits, masses) and the paper's 0.03 rad/s joint-speed clip."""


# isort: split
import gymnasium as gym
import numpy as np
import pytest
import torch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.utils.registration import register_env
from scipy.spatial.transform import Rotation

from dom_tasks.agents import (
    CLAMP,
    READY_QPOS,
    UR3,
    DualArmLayout,
    FlatDualArmAction,
    action_dict,
    arms_state,
    flat_qpos,
    flat_qvel,
    reset_arms,
    restore_arms,
    tcp_poses,
)
from dom_tasks.agents.ur3 import READY_TCP_POSITION
from dom_tasks.agents.ur3_model import ur3_urdf, ur3_urdf_path
from dom_tasks.agents.urdf_builder import Link, Shape, link_inertial

# UR3 (CB3) standard DH (Universal Robots' published table): d, a, alpha per joint.
DH_D = [0.1519, 0.0, 0.0, 0.11235, 0.08535, 0.0819]
DH_A = [0.0, -0.24365, -0.21325, 0.0, 0.0, 0.0]
DH_ALPHA = [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]
# ROS ur_description config/ur3/default_kinematics.yaml: joint origins x, y, z, roll, pitch, yaw.
ROS_JOINT_ORIGINS = {
    "shoulder_pan_joint": (0, 0, 0.1519, 0, 0, 0),
    "shoulder_lift_joint": (0, 0, 0, 1.570796327, 0, 0),
    "elbow_joint": (-0.24365, 0, 0, 0, 0, 0),
    "wrist_1_joint": (-0.21325, 0, 0.11235, 0, 0, 0),
    "wrist_2_joint": (0, -0.08535, -1.750557762378351e-11, 1.570796327, 0, 0),
    "wrist_3_joint": (0, 0.0819, -1.679797079540562e-11, 1.570796326589793, np.pi, np.pi),
}
JOINTS = list(ROS_JOINT_ORIGINS)
POSITION_LIMITS = [2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi]
VELOCITY_LIMITS = [np.pi, np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi]
EFFORT_LIMITS = [56, 56, 28, 12, 12, 12]
LINK_MASSES = {"base_link_inertia": 2.0, "shoulder_link": 2.0, "upper_arm_link": 3.42, "forearm_link": 1.26,
               "wrist_1_link": 0.8, "wrist_2_link": 0.8, "wrist_3_link": 0.35}  # fmt: skip
# Bases 0.9 m apart on the x axis, facing each other: left (agent 0) at -x, right (agent 1) at +x, yaw pi.
BASE_POSITIONS = [np.array([-0.45, 0.0, 0.0]), np.array([0.45, 0.0, 0.0])]
BASE_YAWS = [0.0, np.pi]
CONTROL_FREQ = 10


def transform(xyz, rotation) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = xyz
    return out


def dh_forward(q, base_xyz, base_yaw) -> tuple[np.ndarray, np.ndarray]:
    """World 4x4 poses of tool0 and tcp by standard DH; ROS base_link is the DH base turned by pi."""
    pose = transform(base_xyz, Rotation.from_euler("z", base_yaw + np.pi).as_matrix())
    for theta, d, a, alpha in zip(q, DH_D, DH_A, DH_ALPHA, strict=True):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        pose = pose @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                                [0, sa, ca, d], [0, 0, 0, 1]])  # fmt: skip
    return pose, pose @ transform(CLAMP.tcp_offset, np.eye(3))


def pose_matrix(raw_pose) -> np.ndarray:
    """(7,) position + wxyz quaternion -> 4x4."""
    raw = np.asarray(raw_pose, dtype=np.float64)
    return transform(raw[:3], Rotation.from_quat(raw[[4, 5, 6, 3]]).as_matrix())


def assert_pose_close(actual: np.ndarray, expected: np.ndarray, what: str) -> None:
    position_error = np.linalg.norm(actual[:3, 3] - expected[:3, 3])
    angle_error = Rotation.from_matrix(actual[:3, :3].T @ expected[:3, :3]).magnitude()
    assert position_error < 1e-5, f"{what}: position off by {position_error:.2e} m"
    assert angle_error < 2e-5, f"{what}: orientation off by {angle_error:.2e} rad"


@register_env("DomTestDualUR3-v0")
class DualUR3TestEnv(BaseEnv):
    """Two facing UR3s and nothing else, starting at the ready keyframe."""

    layout = DualArmLayout(separation=0.9)

    def __init__(self, *args, robot_uids=("ur3", "ur3"), **kwargs):
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    def _load_agent(self, options):
        super()._load_agent(options, self.layout.base_poses())

    def _load_scene(self, options):
        pass

    def _initialize_episode(self, env_idx, options):
        reset_arms(self.agent, np.concatenate([READY_QPOS, READY_QPOS]), self.layout)

    def evaluate(self):
        return {}

    def _get_obs_extra(self, info):
        return {}

    @property
    def _default_sensor_configs(self):
        return []

    @property
    def _default_human_render_camera_configs(self):
        return []


def make_env(robot_uids=("ur3", "ur3")) -> gym.Env:
    return gym.make("DomTestDualUR3-v0", robot_uids=robot_uids, obs_mode="state", reward_mode="none",
                    control_mode="pd_joint_vel", sim_config={"control_freq": CONTROL_FREQ}, sim_backend="physx_cpu",
                    render_backend="none")  # fmt: skip


@pytest.fixture(scope="module")
def env():
    env = FlatDualArmAction(make_env())
    env.reset(seed=0)
    yield env
    env.close()


def test_urdf_joint_origins_are_ros_default_kinematics():
    from xml.etree import ElementTree

    robot = ElementTree.fromstring(ur3_urdf())
    joints = {j.get("name"): j for j in robot.iter("joint")}

    def origin(name):
        element = joints[name].find("origin")
        xyz = [float(v) for v in element.get("xyz").split()]
        return transform(xyz, Rotation.from_euler("xyz", [float(v) for v in element.get("rpy").split()]).as_matrix())

    for name, (x, y, z, roll, pitch, yaw) in ROS_JOINT_ORIGINS.items():
        expected = transform([x, y, z], Rotation.from_euler("xyz", [roll, pitch, yaw]).as_matrix())
        np.testing.assert_allclose(origin(name), expected, atol=1e-9, err_msg=name)
    # ROS: base_link -> base_link_inertia turns by pi about z; wrist_3 -> flange -> tool0 composes to identity.
    np.testing.assert_allclose(origin("base_link-base_link_inertia"),
                               transform([0, 0, 0], Rotation.from_euler("z", np.pi).as_matrix()), atol=1e-9)
    flange = Rotation.from_euler("xyz", [0, -np.pi / 2, -np.pi / 2])
    tool0 = Rotation.from_euler("xyz", [np.pi / 2, 0, np.pi / 2])
    np.testing.assert_allclose(origin("wrist_3-tool0"), transform([0, 0, 0], (flange * tool0).as_matrix()), atol=1e-9)


def test_urdf_generation_is_reproducible():
    assert ur3_urdf() == ur3_urdf()
    assert ur3_urdf_path().read_text() == ur3_urdf()
    assert UR3.urdf_path == str(ur3_urdf_path())


def test_link_inertial_composes_shapes_by_parallel_axis():
    # A 0.2 x 0.1 x 0.05 box of 2 kg, built from its two halves along x, must have the box's own inertia.
    half = (0.1, 0.1, 0.05)
    halves = Link("halves", 2.0, (Shape("box", half, (0.05, 0, 0)), Shape("box", half, (0.15, 0, 0))))
    com, inertia = link_inertial(halves)
    x2, y2, z2 = 0.2**2, 0.1**2, 0.05**2
    np.testing.assert_allclose(com, [0.1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(inertia, 2.0 / 12 * np.diag([y2 + z2, x2 + z2, x2 + y2]), atol=1e-12)
    # A cylinder laid along x: axial moment m r^2 / 2 about x.
    rod = Link("rod", 1.0, (Shape("cylinder", (0.02, 0.3), rpy=(0, np.pi / 2, 0)),))
    _, inertia = link_inertial(rod)
    np.testing.assert_allclose(np.diag(inertia), [0.02**2 / 2, (3 * 0.02**2 + 0.09) / 12, (3 * 0.02**2 + 0.09) / 12],
                               atol=1e-12)  # fmt: skip


def test_loaded_limits_and_masses_match_the_spec(env):
    for arm in env.unwrapped.agent.agents:
        robot = arm.robot
        assert [j.name for j in robot.active_joints] == JOINTS
        for joint, limit, speed, effort in zip(robot.active_joints, POSITION_LIMITS, VELOCITY_LIMITS, EFFORT_LIMITS,
                                               strict=True):  # fmt: skip
            np.testing.assert_allclose(joint.limits.numpy().ravel(), [-limit, limit], rtol=1e-6)
            assert joint._objs[0].max_velocity == pytest.approx(speed, rel=1e-6)
            assert float(joint.force_limit[0]) == pytest.approx(effort)
        for name, mass in LINK_MASSES.items():
            assert float(robot.links_map[name].mass[0]) == pytest.approx(mass, rel=1e-6)


def test_tool0_and_tcp_match_dh_forward_kinematics(env):
    agent = env.unwrapped.agent
    rng = np.random.default_rng(7)
    limits = np.array(POSITION_LIMITS)
    for _ in range(6):
        qpos = rng.uniform(-limits, limits, size=(2, 6))
        reset_arms(agent, qpos.ravel(), DualUR3TestEnv.layout)
        for side, arm in enumerate(agent.agents):
            tool0, tcp = dh_forward(qpos[side], BASE_POSITIONS[side], BASE_YAWS[side])
            assert_pose_close(pose_matrix(arm.flange.pose.raw_pose[0]), tool0, f"arm {side} tool0")
            assert_pose_close(pose_matrix(tcp_poses(agent)[0, side]), tcp, f"arm {side} tcp")
        np.testing.assert_allclose(flat_qpos(agent)[0].numpy(), qpos.ravel(), atol=1e-5)


def test_ready_keyframe_points_the_tcps_down_at_each_other(env):
    agent = env.unwrapped.agent
    assert np.all(np.abs(READY_QPOS) < np.array(POSITION_LIMITS))
    _, tcp = dh_forward(READY_QPOS, np.zeros(3), 0.0)
    np.testing.assert_allclose(tcp[:3, 3], READY_TCP_POSITION, atol=1e-5)
    np.testing.assert_allclose(tcp[:3, 2], [0, 0, -1], atol=1e-5)  # tool axis down
    np.testing.assert_allclose(tcp[:3, 0], [1, 0, 0], atol=1e-5)  # jaws open away from the base
    env.reset(seed=0)
    poses = tcp_poses(agent)[0].numpy()
    left, right = pose_matrix(poses[0]), pose_matrix(poses[1])
    np.testing.assert_allclose(left[:3, 3], BASE_POSITIONS[0] + READY_TCP_POSITION, atol=1e-5)
    np.testing.assert_allclose(right[:3, 3], BASE_POSITIONS[1] - np.multiply(READY_TCP_POSITION, [1, 1, -1]),
                               atol=1e-5)  # fmt: skip
    np.testing.assert_allclose(left[:3, 0], [1, 0, 0], atol=1e-5)  # the clamps open towards each other
    np.testing.assert_allclose(right[:3, 0], [-1, 0, 0], atol=1e-5)


def test_flat_action_drives_the_right_joints(env):
    agent = env.unwrapped.agent
    assert env.action_space.shape == (12,)
    np.testing.assert_allclose(env.action_space.high, 0.03)
    env.reset(seed=0)
    speeds = 0.002 * np.arange(1, 13) * np.array([1, -1] * 6)  # distinct, all below the clip
    for _ in range(3):
        env.step(speeds)
    np.testing.assert_allclose(flat_qvel(agent)[0].numpy(), speeds, atol=1e-4)
    # Index 0 is the left arm's shoulder pan: the arm whose base sits at x < 0.
    left_base_x = float(agent.agents[0].robot.root.pose.p[0, 0])
    assert left_base_x == pytest.approx(-0.45)


def test_pd_joint_vel_clips_at_003_rad_per_s(env):
    agent = env.unwrapped.agent
    env.reset(seed=0)
    start = flat_qpos(agent)[0].numpy()
    command = np.array([1.0, -1.0] * 6)  # 1 rad/s, far above the clip
    steps = 10
    for _ in range(steps):
        env.step(command)
    qvel = flat_qvel(agent)[0].numpy()
    assert np.all(np.abs(qvel) <= 0.03 + 1e-6), qvel
    np.testing.assert_allclose(qvel, 0.03 * np.sign(command), atol=1e-4)
    travelled = flat_qpos(agent)[0].numpy() - start
    np.testing.assert_allclose(travelled, 0.03 * np.sign(command) * steps / CONTROL_FREQ, rtol=0.02)
    # A reset robot holds still: the velocity targets go back to zero, not to the last command.
    env.reset(seed=0)
    env.unwrapped.step(None)
    np.testing.assert_allclose(flat_qvel(agent)[0].numpy(), 0.0, atol=1e-6)


def test_pd_joint_pos_reaches_absolute_targets(env):
    agent = env.unwrapped.agent
    env.reset(seed=0)
    target = np.concatenate([READY_QPOS, READY_QPOS]) + 0.3 * np.array([1, -1] * 6)
    agent.set_control_mode(["pd_joint_pos", "pd_joint_pos"])
    try:
        for _ in range(10):  # 1 s
            env.unwrapped.step(action_dict(agent, target))
        np.testing.assert_allclose(flat_qpos(agent)[0].numpy(), target, atol=1e-3)
    finally:
        agent.set_control_mode(["pd_joint_vel", "pd_joint_vel"])


def test_speed_clip_is_configurable_per_env():
    fast = UR3.with_joint_speed_clip(0.1)
    assert fast is UR3.with_joint_speed_clip(0.1) and fast.uid == "ur3" and issubclass(fast, UR3)
    for bad in (0.0, -0.03, 4.0, float("nan")):
        with pytest.raises(ValueError, match="joint_speed_clip"):
            UR3.with_joint_speed_clip(bad)
    env = make_env(robot_uids=(fast, fast))
    try:
        env.reset(seed=0)
        assert set(env.action_space.spaces) == {"ur3-0", "ur3-1"}
        for space in env.action_space.spaces.values():
            np.testing.assert_allclose(space.high, 0.1)
    finally:
        env.close()


def test_bad_flat_input_raises(env):
    agent = env.unwrapped.agent
    with pytest.raises(ValueError, match="shape"):
        action_dict(agent, np.zeros(11))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(12, np.nan))
    with pytest.raises(ValueError, match=r"non-finite \(NaN or inf\)"):
        reset_arms(agent, np.full(12, np.nan), DualUR3TestEnv.layout)
    with pytest.raises(ValueError, match="beyond float32's range"):  # finite: not called NaN or inf
        action_dict(agent, np.r_[1e300, np.zeros(11)])
    with pytest.raises(TypeError, match="action must be an array of real numbers, got str"):
        action_dict(agent, "fast")
    with pytest.raises(TypeError, match="qpos must be an array of real numbers, got NoneType"):
        reset_arms(agent, None, DualUR3TestEnv.layout)
    with pytest.raises(ValueError, match="two UR3s"):
        flat_qpos(agent.agents[0])
    assert torch.is_tensor(action_dict(agent, np.zeros(12))["ur3-1"])


def test_restore_arms_undoes_control_steps(env):
    agent = env.unwrapped.agent
    env.reset(seed=0)
    env.step(np.full(12, 0.02))
    saved, q, q_dot, tcp = arms_state(agent), flat_qpos(agent).clone(), flat_qvel(agent).clone(), tcp_poses(agent)
    for _ in range(3):
        env.step(np.full(12, -0.03))
    assert (flat_qpos(agent) - q).abs().max() > 0.005
    restore_arms(agent, saved)
    torch.testing.assert_close(flat_qpos(agent), q, rtol=0, atol=0)
    torch.testing.assert_close(flat_qvel(agent), q_dot, rtol=0, atol=0)
    torch.testing.assert_close(tcp_poses(agent), tcp, rtol=0, atol=1e-6)  # the links follow the joints
    drives = torch.cat([arm.robot.get_drive_velocities() for arm in agent.agents], dim=-1)
    torch.testing.assert_close(drives, torch.full((1, 12), 0.02), rtol=0, atol=1e-7)  # the command before
