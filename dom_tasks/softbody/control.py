"""The control of a soft-body solve: where the grasp frames are to go."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SoftBodyControl:
    """Targets of one :meth:`QuasiStaticSolver.solve <dom_tasks.softbody.solver.QuasiStaticSolver.solve>`.

    Attributes:
        grasp_poses: (num_envs, G, 7) target grasp frame poses: metres, then a quaternion (w, x, y, z); a
            numpy array, torch tensor or nested lists (the solve validates it and normalises the quaternions).
    """

    grasp_poses: object
