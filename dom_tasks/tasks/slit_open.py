"""Task A, ``DOM-SlitOpen-v1``: open the sponge's slit until the ArUco marker on the table below is seen.

The slit (6 cm, through the thickness, from the front long edge at mid-length) opens when the clamps pull
the sponge's short ends apart. Success: the ROI features (6 material points around the slit) within
``success_threshold`` of the target, and OpenCV's ArUco detector finds the marker in the camera RGB frame.
"""

from __future__ import annotations

import numpy as np
import sapien
from mani_skill.utils.registration import register_env
from transforms3d.euler import euler2quat

from dom_tasks.scene.aruco import BORDER_FRACTION, detect_marker, marker_texture
from dom_tasks.scene.camera import CAMERA_UID
from dom_tasks.softbody import sponge_slit
from dom_tasks.tasks.spec import SpongeTaskSpec, StageSpec, TcpOffsetRange
from dom_tasks.tasks.sponge_env import ONLY_ENV, SpongeTaskEnv

MARKER_ID = 7
MARKER_SIDE = 0.024
"""m, the black square; the white quiet zone adds BORDER_FRACTION per side."""

SLIT_OPEN = SpongeTaskSpec(
    make_mesh=sponge_slit,
    left_grasp=((-1.0, -1.0, -1.0), (-0.06, 1.0, 1.0)),
    right_grasp=((0.06, -1.0, -1.0), (1.0, 1.0, 1.0)),
    roi_anchors=((0.0, -0.04, 0.04),),  # around the slit
    stages=(
        StageSpec("open", left=TcpOffsetRange((-0.035, -0.005, -0.005), (-0.028, 0.005, 0.005)),
                  right=TcpOffsetRange((0.028, -0.005, -0.005), (0.035, 0.005, 0.005))),
    ),
    success_threshold=0.013,
    max_episode_steps=400,
)


@register_env("DOM-SlitOpen-v1", max_episode_steps=SLIT_OPEN.max_episode_steps)
class SlitOpenEnv(SpongeTaskEnv):
    """Task A: slit sponge, one stage, ArUco marker under the slit.

    **Task Description:**
    Two UR3s face each other across the table; their clamps hold the two short ends of a 20 x 12 x 4 cm sponge
    (every node within 4 cm of each end, rest x <= -6 cm and x >= 6 cm), its mid-plane 10 cm above the
    table. A 6 cm slit runs through the thickness from the front long edge (-y) at mid-length. Pull the ends
    apart (joint velocities (12,) rad/s, clipped at ``joint_speed_clip``, 0.03 by default, at
    ``control_freq`` 10 Hz) so the slit opens until the top camera sees the ArUco marker (``DICT_4X4_50`` id
    7, a 2.4 cm black square) lying on the table under the slit, 1.8 cm in from the front edge. 400 control
    steps (40 s) per episode.

    **Randomizations:**
    - the start is fixed: both arms in the ``ready`` keyframe, the sponge at its equilibrium there.
    - the target (per seed): each TCP's offset from its start pose is drawn uniformly, the left in
      x [-3.5, -2.8] cm, y and z [-0.5, 0.5] cm, the right in x [2.8, 3.5] cm, y and z [-0.5, 0.5] cm, no
      rotation, all times ``target_scale``; a draw that inverse kinematics cannot reach, or where the FEM finds
      no equilibrium, is drawn again (up to 10 times). The target features are the sponge's equilibrium there.

    **Success Conditions:**
    - the ROI features (the 6 of the 32 material points nearest the slit's mouth, rest (0, -4, 4) cm) are
      within 1.3 cm of the target (norm of the 18-D error, m), and
    - OpenCV's ArUco detector finds marker 7 in the top camera's RGB frame (checked only when rendering:
      with ``render_backend="none"`` the features alone decide).
    """

    task_spec = SLIT_OPEN

    def _load_task_objects(self) -> None:
        material = sapien.render.RenderMaterial(roughness=0.9)
        material.base_color_texture = sapien.render.RenderTexture2D(
            marker_texture(MARKER_ID), "R8G8B8A8Unorm", filter_mode="nearest"
        )
        half = MARKER_SIDE * (1 + 2 * BORDER_FRACTION) / 2
        slit_mouth = self.marker_position()
        builder = self.scene.create_actor_builder()
        builder.add_plane_visual(sapien.Pose(q=euler2quat(0.0, -np.pi / 2, 0.0)), scale=[half, half, half],
                                 material=material)
        builder.initial_pose = sapien.Pose(p=slit_mouth)
        self.marker = builder.build_static(name="aruco_marker")

    def marker_position(self) -> np.ndarray:
        """(3,) world position of the marker's centre on the table, m: under the slit, near its mouth."""
        lo, hi = self.mesh.bounds()
        return np.array([0.0, lo[1] + 0.018, 0.0005])

    def task_success(self, stage_reached: bool) -> bool:
        if not (stage_reached and self.render_backend_enabled):
            return stage_reached
        if not self.sensors_show_scene:  # (after an observation of this scene, its render shows it)
            self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
            self.capture_sensor_data()
        camera = self.scene.sensors[CAMERA_UID]
        rgb = camera.get_obs(rgb=True, depth=False, position=False, segmentation=False)["rgb"][ONLY_ENV]
        rgb = rgb.cpu().numpy()
        return detect_marker(rgb, MARKER_ID)
