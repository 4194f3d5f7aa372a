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
    """Task C: L-shaped sponge, two stages (V, S)."""

    task_spec = LETTER_SHAPE
