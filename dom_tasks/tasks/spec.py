"""What distinguishes the sponge tasks: the sponge, where it is grasped, its ROI, and its stages' targets."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dom_tasks.softbody import TetMesh

Box = tuple[tuple[float, float, float], tuple[float, float, float]]


@dataclass(frozen=True)
class TcpOffsetRange:
    """Range of one arm's target TCP motion from the start pose, world frame.

    Attributes:
        low, high: (3,) bounds of the position offset, m.
        yaw_low, yaw_high: bounds of the rotation about world z, rad.
    """

    low: tuple[float, float, float]
    high: tuple[float, float, float]
    yaw_low: float = 0.0
    yaw_high: float = 0.0

    def sample(self, rng: np.random.RandomState, scale: float) -> tuple[np.ndarray, float]:
        """A position offset (3,) m and a yaw rad, each drawn uniformly and multiplied by ``scale``."""
        offset = rng.uniform(self.low, self.high) * scale
        return offset, float(rng.uniform(self.yaw_low, self.yaw_high) * scale)


@dataclass(frozen=True)
class StageSpec:
    """One stage: its name and the target ranges of the left and right TCP (offsets from the start)."""

    name: str
    left: TcpOffsetRange
    right: TcpOffsetRange


@dataclass(frozen=True)
class SpongeTaskSpec:
    """A sponge task.

    Attributes:
        make_mesh: builds the sponge (rest frame: centred in x, y; z from 0 to the thickness).
        left_grasp, right_grasp: boxes (lo, hi) in the rest frame, m: the nodes each clamp holds.
        roi_anchors: rest-frame points (each (3,), m) that place the region of interest: the ROI is the
            ``roi_size`` material points nearest to any anchor (one anchor: a compact region; several spread
            along the sponge: a region that covers its shape).
        stages: the stages in order (one for Task A, two for B and C).
        success_threshold: feature error norm, m, under which a stage counts as reached.
        max_episode_steps: episode limit in control steps.
        camera_height: height of the top camera above the sponge's centre, m.
        obstacles: the task's static FEM contact obstacles besides the table, given the map of rest-frame
            points to the world (:attr:`TaskGeometry.rest_to_world
            <dom_tasks.tasks.placement.TaskGeometry.rest_to_world>`); None: the table only.
    """

    make_mesh: Callable[..., TetMesh]
    left_grasp: Box
    right_grasp: Box
    roi_anchors: tuple[tuple[float, float, float], ...]
    stages: tuple[StageSpec, ...]
    success_threshold: float = 0.015
    max_episode_steps: int = 400
    num_material_points: int = 32
    roi_size: int = 6
    camera_height: float = 0.25
    obstacles: Callable[[Callable[[np.ndarray], np.ndarray]], tuple] | None = None
