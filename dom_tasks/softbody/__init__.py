"""Warp soft-body engine: quasi-static tetrahedral FEM of sponges held by rigid grasps.

Typical use::

    mesh = sponge_slit()
    sim = SoftBodySim(mesh, NeoHookeanMaterial(), device="cpu", num_envs=1, obstacles=(TablePlane(0.0),))
    left = sim.add_grasp(mesh.end_nodes(axis=0, side=-1, width=0.02), pose_left)   # pose: (7,) xyz + wxyz
    right = sim.add_grasp(mesh.end_nodes(axis=0, side=+1, width=0.02), pose_right)
    status = sim.solve(poses)            # poses: (num_envs, 2, 7); status.converged, .residual, ...
    render_vertices = sim.surface_vertices()
"""

import warp as wp

from dom_tasks.softbody.contact import StaticBox, TablePlane
from dom_tasks.softbody.material import NeoHookeanMaterial
from dom_tasks.softbody.mesh import TetMesh
from dom_tasks.softbody.mesher import (
    RemoveBox,
    Slit,
    sponge_l,
    sponge_slit,
    sponge_square_hole,
    square_hole,
    voxel_sponge,
)
from dom_tasks.softbody.settings import SolverSettings
from dom_tasks.softbody.sim import EnergyTerms, SoftBodySim
from dom_tasks.softbody.status import SolveStatus

wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)  # no kernel-module load lines in every run

__all__ = [
    "EnergyTerms", "NeoHookeanMaterial", "RemoveBox", "Slit", "SoftBodySim", "SolveStatus", "SolverSettings",
    "StaticBox", "TablePlane", "TetMesh", "sponge_l", "sponge_slit", "sponge_square_hole", "square_hole",
    "voxel_sponge",
]
