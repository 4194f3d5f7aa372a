"""Task B, ``DOM-SquareGrab-v1``: open the sponge's square hole, then lower and close it around a block.

Stage 1 ("open") pulls the short ends apart so the 5 cm hole widens; stage 2 ("grab") lowers the sponge so
the rigid 4 cm block standing on the table passes into the hole, and brings the ends back together so the
hole closes around it. The block is a static contact obstacle of the FEM. ``info["stage"]`` reports the
stage; the stage switches when the stage-1 features are within ``success_threshold`` of their target.
"""

from __future__ import annotations

import sapien
from mani_skill.utils.registration import register_env

from dom_tasks.softbody import StaticBox, sponge_square_hole
from dom_tasks.tasks.spec import SpongeTaskSpec, StageSpec, TcpOffsetRange
from dom_tasks.tasks.sponge_env import SpongeTaskEnv

BLOCK_HALF_SIZE = (0.02, 0.02, 0.035)
"""m: a 4 x 4 x 7 cm block standing on the table under the hole (its top 1 cm below the sponge)."""

HOLE_CENTRE = (0.005, 0.0, 0.0)
"""m, rest frame: the 5 cm hole snapped to the 1 cm voxels spans x in [-2, 3] cm."""



def block_centre(rest_to_world) -> tuple[float, float, float]:
    """World centre of the block, m: on the table under the hole's centre (``rest_to_world``: the placed
    sponge's map of rest-frame points to the world)."""
    hole = rest_to_world(HOLE_CENTRE)
    return (float(hole[0]), float(hole[1]), BLOCK_HALF_SIZE[2])


def block_obstacles(rest_to_world) -> tuple[StaticBox]:
    """The block as the FEM's contact obstacle."""
    return (StaticBox(center=block_centre(rest_to_world), half_extents=BLOCK_HALF_SIZE),)


SQUARE_GRAB = SpongeTaskSpec(
    make_mesh=sponge_square_hole,
    left_grasp=((-1.0, -1.0, -1.0), (-0.06, 1.0, 1.0)),
    right_grasp=((0.06, -1.0, -1.0), (1.0, 1.0, 1.0)),
    roi_anchors=((HOLE_CENTRE[0], HOLE_CENTRE[1], 0.04),),  # around the hole
    stages=(
        StageSpec("open", left=TcpOffsetRange((-0.022, -0.004, -0.004), (-0.016, 0.004, 0.004)),
                  right=TcpOffsetRange((0.016, -0.004, -0.004), (0.022, 0.004, 0.004))),
        StageSpec("grab", left=TcpOffsetRange((-0.006, -0.003, -0.036), (-0.002, 0.003, -0.030)),
                  right=TcpOffsetRange((0.002, -0.003, -0.036), (0.006, 0.003, -0.030))),
    ),
    success_threshold=0.015,
    max_episode_steps=1200,
    obstacles=block_obstacles,
)


@register_env("DOM-SquareGrab-v1", max_episode_steps=SQUARE_GRAB.max_episode_steps)
class SquareGrabEnv(SpongeTaskEnv):
    """Task B: square-hole sponge, a block on the table, two stages (open, grab).

    **Task Description:**
    Two UR3s face each other across the table; their clamps hold the two short ends of a 20 x 15 x 4 cm sponge
    (every node within 4 cm of each end, rest x <= -6 cm and x >= 6 cm), its mid-plane 10 cm above the
    table. A 5 cm square hole goes through it at the centre (x in [-2, 3] cm on the 1 cm voxel grid). A rigid
    4 x 4 x 7 cm block stands on the table under the hole, its top 1 cm below the sponge (a contact
    obstacle of the FEM). Stage 1, "open": pull the ends apart so the hole widens. Stage 2, "grab": lower the
    sponge onto the block so it passes into the hole, and bring the ends back together so the hole closes
    around it. Joint velocities (12,) rad/s, clipped at ``joint_speed_clip`` (0.03 by default), at
    ``control_freq`` 10 Hz; 1200 control steps (120 s) per episode. ``info["stage"]`` is the current stage.

    **Randomizations:**
    - the start is fixed: both arms in the ``ready`` keyframe, the sponge at its equilibrium there.
    - the targets (per seed), each TCP's offset from its *start* pose drawn uniformly, no rotation, all times
      ``target_scale``: "open", left x [-2.2, -1.6] cm, right x [1.6, 2.2] cm, both y and z [-0.4, 0.4] cm;
      "grab", left x [-0.6, -0.2] cm, right x [0.2, 0.6] cm, both y [-0.3, 0.3] cm and z [-3.6, -3.0] cm.
      A draw that inverse kinematics cannot reach, or where the FEM finds no equilibrium, is drawn again (up
      to 10 times). Each stage's target features are the sponge's equilibrium there.

    **Success Conditions:**
    - in the last stage ("grab"), the ROI features (the 6 of the 32 material points nearest the hole's
      centre on the top face, rest (0.5, 0, 4) cm: around its rim) are within 1.5 cm of the stage's target
      (norm of the 18-D error, m).
    - the stage moves on when its features are within 1.5 cm of its target: decided by the env on the ground
      truth (``stage_switch="ground_truth"``) or by the caller's ``advance_stage()`` (``"perceived"``).
    """

    task_spec = SQUARE_GRAB

    def block_centre(self) -> tuple[float, float, float]:
        """World centre of the block, m: on the table under the hole's centre."""
        return block_centre(self.rest_to_world)

    def _load_task_objects(self) -> None:
        builder = self.scene.create_actor_builder()
        material = sapien.render.RenderMaterial(base_color=[0.2, 0.35, 0.7, 1.0], roughness=0.6)
        builder.add_box_visual(half_size=BLOCK_HALF_SIZE, material=material)
        builder.add_box_collision(half_size=BLOCK_HALF_SIZE)
        builder.initial_pose = sapien.Pose(p=self.block_centre())
        self.block = builder.build_static(name="block")
