"""Warp soft-body engine: quasi-static tetrahedral FEM of sponges held by rigid grasps.

The pieces, split as in NVIDIA Warp's Newton (model / state / control / solver):

- :class:`SoftBodyModel` (``model.py``): what stays constant over an episode: the rest mesh, material,
  gravity, obstacles, the grasps' node sets (:class:`~dom_tasks.softbody.grasps.GraspSet`), the Hessian's
  sparsity pattern, ``num_envs`` and the device.
- :class:`SoftBodyState` (``state.py``): node positions per env and grasp poses; ``copy()``,
  ``assign(other)``, ``reset(env_ids)``.
- :class:`SoftBodyControl` (``control.py``): the grasp pose targets of a solve.
- :class:`QuasiStaticSolver` (``solver.py``): ``solve(state, control) -> SolveStatus``, Newton's method on
  the total potential (:class:`~dom_tasks.softbody.potential.Potential`) with a line search
  (``line_search.py``), sub-steps (``substeps.py``) and a warm start (``warm_start.py``, second order along
  a steady motion). Each env's block of the Hessian has its own factorisation (``linear_solvers.py``:
  CHOLMOD where scikit-sparse is installed, else SuperLU), reused over Newton and control steps until the
  env's own convergence slows.
- :class:`SoftBodySim` (``sim.py``): the convenience facade holding one of each.

Per-step overhead is kept to what the arithmetic costs: kernel launches are recorded once and replayed
(``launcher.py``: :class:`~dom_tasks.softbody.launcher.Launcher`), per-env scalars live in preallocated
buffers, and a solve evaluates nothing twice. ``benchmark.py`` measures a solve against any older revision
(``tools/bench_softbody.py``; docs/softbody.md has the numbers).

Nothing silent: a solve that fails is retried with more sub-steps within :class:`SolverSettings`'
``max_substeps`` and ``time_budget``; envs that still fail keep their state exactly (positions and grasp
poses) and the :class:`SolveStatus` says so (``converged``, ``message``, ``tries``, ``substeps``,
``wall_time``), so the caller can refuse the step. ``SolverSettings(fail_after=N)`` or
``solver.inject_failure()`` make chosen solves fail, for tests of the layers above. Meshes, cuts, obstacles
and poses that are not finite or not in range are refused with a ValueError.

Typical use::

    mesh = sponge_slit()
    sim = SoftBodySim(mesh, NeoHookeanMaterial(), device="cpu", num_envs=1, obstacles=(TablePlane(0.0),))
    left = sim.add_grasp(mesh.end_nodes(axis=0, side=-1, width=0.02), pose_left)   # pose: (7,) xyz + wxyz
    right = sim.add_grasp(mesh.end_nodes(axis=0, side=+1, width=0.02), pose_right)
    status = sim.solve(poses)            # poses: (num_envs, 2, 7); status.converged, .residual, ...
    render_vertices = sim.surface_vertices()

or with the pieces (here to branch a state)::

    model = SoftBodyModel(mesh, num_envs=2)
    state, solver = model.state(), QuasiStaticSolver(model)
    model.add_grasp(ids, pose, state)
    branch = state.copy()
    status = solver.solve(state, SoftBodyControl(poses))
"""

import warp as wp

from dom_tasks.softbody.contact import StaticBox, TablePlane
from dom_tasks.softbody.control import SoftBodyControl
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
from dom_tasks.softbody.model import SoftBodyModel
from dom_tasks.softbody.potential import EnergyTerms
from dom_tasks.softbody.settings import SolverSettings
from dom_tasks.softbody.sim import SoftBodySim
from dom_tasks.softbody.solver import QuasiStaticSolver
from dom_tasks.softbody.state import SoftBodyState
from dom_tasks.softbody.status import SolveStatus

wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)  # no kernel-module load lines in every run

__all__ = [
    "EnergyTerms", "NeoHookeanMaterial", "QuasiStaticSolver", "RemoveBox", "Slit", "SoftBodyControl",
    "SoftBodyModel", "SoftBodySim", "SoftBodyState", "SolveStatus", "SolverSettings", "StaticBox", "TablePlane",
    "TetMesh", "sponge_l", "sponge_slit", "sponge_square_hole", "square_hole", "voxel_sponge",
]
