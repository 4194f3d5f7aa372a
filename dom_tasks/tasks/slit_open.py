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
from dom_tasks.tasks.sponge_env import SpongeTaskEnv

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
    """Task A: slit sponge, one stage, ArUco marker under the slit."""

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
        camera = self.scene.sensors[CAMERA_UID]
        self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        camera.capture()
        rgb = camera.get_obs(rgb=True, depth=False, position=False, segmentation=False)["rgb"][0].cpu().numpy()
        return detect_marker(rgb, MARKER_ID)
