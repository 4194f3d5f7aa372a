"""Task C, ``DOM-LetterShape-v1``: bend an L-shaped sponge into two letter-like shapes in turn.

The clamps hold the ends of the L's two arms. Stage 1 ("V") turns both ends the same way by different
amounts and brings them closer, an asymmetric V; stage 2 ("S") turns them in opposite senses, an S-like
double bend. ROI: 6 material points spread over the free part of both arms and the corner (a corner-only
ROI can be matched without forming the letter).
"""

from __future__ import annotations

from mani_skill.utils.registration import register_env

from dom_tasks.softbody import sponge_l
from dom_tasks.tasks.spec import SpongeTaskSpec, StageSpec, TcpOffsetRange
from dom_tasks.tasks.sponge_env import SpongeTaskEnv

LETTER_SHAPE = SpongeTaskSpec(
    make_mesh=sponge_l,  # long arm along x (20 cm), short arm along y (12 cm), both 5 cm wide
    left_grasp=((-1.0, 0.02, -1.0), (1.0, 1.0, 1.0)),  # the short arm's end
    right_grasp=((0.06, -1.0, -1.0), (1.0, 1.0, 1.0)),  # the long arm's end
    # along the free part of both arms and the corner, so the 6 features pin down the letter shape
    roi_anchors=((-0.075, 0.0, 0.04), (-0.075, -0.035, 0.04), (-0.02, -0.035, 0.04), (0.03, -0.035, 0.04)),
    stages=(
        StageSpec("V", left=TcpOffsetRange((0.015, -0.004, -0.004), (0.025, 0.004, 0.004), 0.35, 0.45),
                  right=TcpOffsetRange((-0.025, -0.004, -0.004), (-0.015, 0.004, 0.004), 0.12, 0.2)),
        StageSpec("S", left=TcpOffsetRange((0.0, -0.004, -0.004), (0.008, 0.004, 0.004), -0.45, -0.35),
                  right=TcpOffsetRange((-0.008, -0.004, -0.004), (0.0, 0.004, 0.004), 0.35, 0.45)),
    ),
    success_threshold=0.015,
    max_episode_steps=1200,
    camera_height=0.3,
)


@register_env("DOM-LetterShape-v1", max_episode_steps=LETTER_SHAPE.max_episode_steps)
class LetterShapeEnv(SpongeTaskEnv):
    """Task C: L-shaped sponge, two stages (V, S).

    **Task Description:**
    Two UR3s face each other across the table; their clamps hold the ends of an L-shaped sponge, 4 cm thick,
    arms 5 cm wide: the left clamp the end of the 12 cm arm (rest y >= 2 cm), the right clamp the end of the
    20 cm arm (rest x >= 6 cm); the sponge is turned so the two grasped ends face each other along x, its
    mid-plane 10 cm above the table. Stage 1, "V": turn both ends the same way by different amounts and bring
    them closer, an asymmetric V. Stage 2, "S": turn them in opposite senses, an S-like double bend. Joint
    velocities (12,) rad/s, clipped at ``joint_speed_clip`` (0.03 by default), at ``control_freq`` 10 Hz;
    1200 control steps (120 s) per episode. ``info["stage"]`` is the current stage.

    **Randomizations:**
    - the start is fixed: both arms in the ``ready`` keyframe, the sponge at its equilibrium there.
    - the targets (per seed), each TCP's offset from its *start* pose and its turn about the world z axis
      drawn uniformly, all times ``target_scale``: "V", left x [1.5, 2.5] cm and yaw [0.35, 0.45] rad, right
      x [-2.5, -1.5] cm and yaw [0.12, 0.2] rad; "S", left x [0, 0.8] cm and yaw [-0.45, -0.35] rad, right
      x [-0.8, 0] cm and yaw [0.35, 0.45] rad; y and z always [-0.4, 0.4] cm. A draw that inverse kinematics
      cannot reach, or where the FEM finds no equilibrium, is drawn again (up to 10 times). Each stage's
      target features are the sponge's equilibrium there.

    **Success Conditions:**
    - in the last stage ("S"), the ROI features (6 of the 32 material points, those nearest the rest points
      (-7.5, 0, 4), (-7.5, -3.5, 4), (-2, -3.5, 4) and (3, -3.5, 4) cm: along both arms' free parts and the
      corner) are within 1.5 cm of the stage's target (norm of the 18-D error, m).
    - the stage moves on when its features are within 1.5 cm of its target: decided by the env on the ground
      truth (``stage_switch="ground_truth"``) or by the caller's ``advance_stage()`` (``"perceived"``).
    """

    task_spec = LETTER_SHAPE
