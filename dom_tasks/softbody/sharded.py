"""The envs of one soft body spread over processes: :class:`ShardedSoftBodySim`, what the batched env uses of
:class:`~dom_tasks.softbody.sim.SoftBodySim`, its envs split into ``workers`` contiguous shards, each a
``SoftBodySim`` in a Ray actor of its own (one CPU each).

Why processes: on the CPU a solve of E envs runs on one core. Warp's CPU kernels are single-threaded, and
CHOLMOD's factorisations and solves (scikit-sparse) hold the GIL, so threads would gain little. The shards'
solves run side by side, and this process waits for the slowest. The positions come back after every solve
into a mirror here (``positions_warp`` and ``positions_torch`` are views of it), about 270 kB a shard for 8
slit sponges. Each env's solve is its own: the shards' equilibria are those of one ``SoftBodySim`` of all the
envs, to the solver's tolerance. They are the same bit for bit where both split a motion into the same
sub-steps (a batch takes the most any of its envs needs).

Ray: the running one if ``ray.init`` was called (a cluster included), else a local one started here, sized for
this machine's cores (or the workers, if more). Each shard claims one Ray CPU; where the Ray has too few CPUs
for the workers, or its CPUs stay taken (by other actors, a study's workers) for :data:`SCHEDULE_TIMEOUT_S`, the
construction raises and says so: it never waits for ever.
"""

from __future__ import annotations

import os
import time
from dataclasses import replace

import numpy as np
import warp as wp

from dom_tasks.common.checks import is_integer, require
from dom_tasks.softbody.contact import Obstacle
from dom_tasks.softbody.material import NeoHookeanMaterial
from dom_tasks.softbody.mesh import TetMesh
from dom_tasks.softbody.settings import SolverSettings
from dom_tasks.softbody.sim import SoftBodySim
from dom_tasks.softbody.status import SolveStatus

SCHEDULE_TIMEOUT_S = 120.0
"""s: how long the shards may wait for Ray to start them (their first call) before the construction gives up."""


class ShardedSoftBodySim:
    """``num_envs`` copies of a soft body solved by ``workers`` processes (see the module docstring).

    Args: as :class:`~dom_tasks.softbody.sim.SoftBodySim`'s, and ``workers``: the shards, 1 <= workers <=
        num_envs (shard k holds envs ``bounds[k]`` to ``bounds[k + 1] - 1``, as even as the count allows).
        ``settings.time_budget`` is the whole solve's: each shard gets its envs' share.

    Attributes:
        mesh, device, num_envs, num_nodes, num_tets, settings: as given.
        bounds: (workers + 1,) int, the shards' first envs and ``num_envs``.
        shard_wall_times: (workers,) s, each shard's part of the last solve (its SolveStatus.wall_time): the
            solve waits for the slowest.
    """

    def __init__(self, mesh: TetMesh, material: NeoHookeanMaterial | None = None, device: str = "cpu",
                 num_envs: int = 1, gravity=(0.0, 0.0, -9.81), obstacles: tuple[Obstacle, ...] = (),
                 settings: SolverSettings | None = None, workers: int = 2):
        require("workers", workers, is_integer(workers) and 1 <= workers <= num_envs,
                f"an integer in [1, num_envs = {num_envs}]")
        import ray

        if not ray.is_initialized():
            ray.init(num_cpus=max(workers, os.cpu_count() or 1), include_dashboard=False, log_to_driver=True)
        cpus = ray.cluster_resources().get("CPU", 0)
        if cpus < workers:
            raise ValueError(f"workers={workers} needs a Ray CPU each; the running Ray has {cpus:g} (start it with "
                             f"ray.init(num_cpus={workers}) or more, or use fewer workers)")
        self.settings = settings = settings or SolverSettings()
        self.mesh, self.device, self.num_envs = mesh, device, num_envs
        self.num_nodes, self.num_tets = mesh.num_nodes, mesh.num_tets
        self.bounds = np.linspace(0, num_envs, workers + 1).round().astype(int)
        sizes = np.diff(self.bounds)
        shard = ray.remote(num_cpus=1)(_Shard)
        self._ray = ray
        self._shards = [shard.remote(mesh, material, device, int(size), gravity, obstacles,
                                     settings if settings.time_budget is None else
                                     _share(settings, size / num_envs)) for size in sizes]
        self.shard_wall_times = np.zeros(workers)
        self._positions = wp.zeros(num_envs * self.num_nodes, dtype=wp.vec3d, device=device)
        self._grasp_poses = np.zeros((num_envs, 0, 7))
        try:
            self._gather(ray.get([s.state.remote() for s in self._shards], timeout=SCHEDULE_TIMEOUT_S))
        except ray.exceptions.GetTimeoutError as error:
            for shard in self._shards:
                ray.kill(shard)
            free = ray.available_resources().get("CPU", 0)
            raise RuntimeError(f"Ray did not start the {workers} shards in {SCHEDULE_TIMEOUT_S:g} s: {free:g} of its "
                               f"{cpus:g} CPUs are free (other actors hold the rest)") from error

    @property
    def num_grasps(self) -> int:
        return self._grasp_poses.shape[1]

    @property
    def grasp_poses(self) -> np.ndarray:
        """(num_envs, G, 7) current grasp frame poses (copy)."""
        return self._grasp_poses.copy()

    def add_grasp(self, node_ids, frame_pose) -> int:
        """As :meth:`SoftBodySim.add_grasp <dom_tasks.softbody.sim.SoftBodySim.add_grasp>`, in every shard."""
        poses = self._per_env(frame_pose, 7)
        self._gather(self._ray.get([s.add_grasp.remote(node_ids, poses[lo:hi]) for s, lo, hi in self._slices()]))
        return self.num_grasps - 1

    def solve(self, grasp_poses) -> SolveStatus:
        """As :meth:`SoftBodySim.solve <dom_tasks.softbody.sim.SoftBodySim.solve>`, the shards side by side.
        The status: per env as each shard's; ``iterations``, ``linear_iterations``, ``substeps`` and ``tries``
        the most of a shard; ``factorizations`` their sum; ``wall_time`` the whole call's; ``message`` each
        shard's, naming its envs."""
        start = time.perf_counter()
        poses = np.asarray(grasp_poses, dtype=np.float64)
        if poses.shape[:1] != (self.num_envs,):
            raise ValueError(f"grasp poses must have shape ({self.num_envs}, {self.num_grasps}, 7), "
                             f"got {poses.shape}")
        results = self._ray.get([s.solve.remote(poses[lo:hi]) for s, lo, hi in self._slices()])
        statuses = [status for status, _ in results]
        self.shard_wall_times = np.array([status.wall_time for status in statuses])
        self._gather([state for _, state in results])
        message = "; ".join(f"envs {lo}-{hi - 1}: {status.message}" for status, (_, lo, hi)
                            in zip(statuses, self._slices(), strict=True) if status.message)
        return SolveStatus(converged=np.concatenate([s.converged for s in statuses]),
                           residual=np.concatenate([s.residual for s in statuses]),
                           min_volume_ratio=np.concatenate([s.min_volume_ratio for s in statuses]),
                           iterations=max(s.iterations for s in statuses),
                           linear_iterations=max(s.linear_iterations for s in statuses),
                           substeps=max(s.substeps for s in statuses), wall_time=time.perf_counter() - start,
                           message=message, tries=max(s.tries for s in statuses),
                           factorizations=sum(s.factorizations for s in statuses))

    def reset(self, env_ids=None, positions=None) -> None:
        """As :meth:`SoftBodySim.reset <dom_tasks.softbody.sim.SoftBodySim.reset>`, in the shards that hold
        ``env_ids``."""
        envs = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids, dtype=np.int64).reshape(-1)
        if positions is not None:
            positions = np.asarray(positions, dtype=np.float64)
            if positions.ndim == 2:
                positions = np.broadcast_to(positions, (len(envs), *positions.shape))
        calls = []
        for shard, lo, hi in self._slices():
            mine = (envs >= lo) & (envs < hi)
            if mine.any():
                calls.append(shard.reset.remote(envs[mine] - lo, None if positions is None else positions[mine]))
            else:
                calls.append(shard.state.remote())
        self._gather(self._ray.get(calls))

    @property
    def positions(self) -> np.ndarray:
        """(num_envs, N, 3) float64 node positions, metres (a numpy copy)."""
        return self._positions.numpy().reshape(self.num_envs, self.num_nodes, 3)

    @property
    def positions_warp(self) -> wp.array:
        """(num_envs, N) vec3d Warp view of the positions' mirror (live: updated by every call that moves them)."""
        return self._positions.reshape((self.num_envs, self.num_nodes))

    def positions_torch(self):
        """(num_envs, N, 3) float64 torch view of the positions' mirror (live, as :attr:`positions_warp`)."""
        return wp.to_torch(self._positions).view(self.num_envs, self.num_nodes, 3)

    def _slices(self):
        return [(shard, int(lo), int(hi)) for shard, lo, hi
                in zip(self._shards, self.bounds[:-1], self.bounds[1:], strict=True)]

    def _per_env(self, value, width: int) -> np.ndarray:
        array = np.asarray(value, dtype=np.float64)
        return np.broadcast_to(array, (self.num_envs, width)) if array.ndim == 1 else array

    def _gather(self, states: list[tuple[np.ndarray, np.ndarray]]) -> None:
        """The shards' (positions (n, N, 3), grasp poses (n, G, 7)) into the mirror."""
        self._positions.assign(np.concatenate([positions for positions, _ in states]).reshape(-1, 3))
        self._grasp_poses = np.concatenate([poses for _, poses in states])


class _Shard:
    """A :class:`~dom_tasks.softbody.sim.SoftBodySim` of a shard's envs, in its actor's process; each call returns
    what the mirror needs (positions, grasp poses)."""

    def __init__(self, mesh, material, device, num_envs, gravity, obstacles, settings):
        wp.config.quiet = True
        self.sim = SoftBodySim(mesh, material, device, num_envs, gravity, obstacles, settings)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.sim.positions, self.sim.grasp_poses

    def add_grasp(self, node_ids, frame_pose):
        self.sim.add_grasp(node_ids, frame_pose)
        return self.state()

    def solve(self, grasp_poses):
        return self.sim.solve(grasp_poses), self.state()

    def reset(self, env_ids, positions):
        self.sim.reset(env_ids, positions)
        return self.state()


def _share(settings: SolverSettings, fraction: float) -> SolverSettings:
    """``settings`` with ``fraction`` of their time budget."""
    return replace(settings, time_budget=settings.time_budget * fraction)
