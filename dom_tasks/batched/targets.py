"""Per-episode targets of the batched env, drawn per seed exactly as the ManiSkill env draws them, and cached.

Public API: :class:`TargetSampler` (``sampler(seed) -> EpisodeTargets``), :class:`EpisodeTargets`,
:class:`StageTarget`.

A draw is :func:`~dom_tasks.tasks.targets.draw_stage_target` per stage, in order, with the seed's
``np.random.RandomState`` (ManiSkill's episode RNG), the task's ``target_scale`` and redraw limit: the TCP
offsets from the start pose, inverse kinematics (:meth:`DualArmKinematics.solve_ik
<dom_tasks.batched.kinematics.DualArmKinematics.solve_ik>`, the criterion of
:class:`~dom_tasks.tasks.targets.ArmIK`), and the sponge's equilibrium there, solved on a one-env FEM of
its own from the start equilibrium, each stage from the last (as in the ManiSkill env), with the reset solves'
time budget. A target depends on the seed only, so it is cached: a reset with a seed seen before costs a
dictionary look-up, a new seed one equilibrium solve per stage (0.2-2 s on one CPU core).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import sapien
import torch

from dom_tasks.batched.kinematics import DualArmKinematics
from dom_tasks.common.joints import ARM_DOF
from dom_tasks.softbody import SoftBodySim
from dom_tasks.tasks.material_points import MaterialPoints
from dom_tasks.tasks.spec import SpongeTaskSpec
from dom_tasks.tasks.targets import draw_stage_target, reach_offsets


@dataclass(frozen=True)
class StageTarget:
    """One stage's target: ``qpos`` (12,) rad, ``tcp_poses`` (2, 7), the ``material_points`` (M, 3) float32 m
    and the sponge's node ``positions`` (N, 3) float64 m at its equilibrium there."""

    name: str
    qpos: np.ndarray
    tcp_poses: np.ndarray
    material_points: np.ndarray
    positions: np.ndarray


@dataclass(frozen=True)
class EpisodeTargets:
    """An episode's targets, per stage, and how many draws were refused (``redraws``) before them."""

    seed: int
    stages: tuple[StageTarget, ...]
    redraws: int


class TargetSampler:
    """Draws (and caches) :class:`EpisodeTargets` per seed.

    Args:
        spec: the task.
        sim: a one-env FEM of the task's sponge, grasped at the start poses (used only here; its solver's
            time budget is the reset solves').
        start_positions: (N, 3) m, the start equilibrium.
        kinematics: the arms' kinematics (CPU).
        start_q: (12,) rad, the start joint positions.
        material_points: the task's material points in the sponge's mesh.
        target_scale, attempts: as the task's (``target_scale``, ``TARGET_ATTEMPTS``).
        cache_size: how many seeds' targets are kept (least recently used out first).
    """

    def __init__(self, spec: SpongeTaskSpec, sim: SoftBodySim, start_positions: np.ndarray,
                 kinematics: DualArmKinematics, start_q: np.ndarray, material_points: MaterialPoints,
                 target_scale: float, attempts: int, cache_size: int = 4096):
        self.spec, self.sim, self.start_positions = spec, sim, start_positions
        self.kinematics, self.material_points = kinematics, material_points
        self.target_scale, self.attempts, self.cache_size = target_scale, attempts, cache_size
        self.start_q = torch.as_tensor(start_q, dtype=torch.float64)[None]
        start_poses = kinematics.tcp_poses(self.start_q)[0].numpy()
        self.start_tcp = [sapien.Pose(pose[:3], pose[3:]) for pose in start_poses]
        self._cache: OrderedDict[int, EpisodeTargets] = OrderedDict()

    def __call__(self, seed: int) -> EpisodeTargets:
        """The targets of the episode of ``seed`` (drawn now, or from the cache)."""
        if seed in self._cache:
            self._cache.move_to_end(seed)
            return self._cache[seed]
        targets = self._draw(seed)
        self._cache[seed] = targets
        while len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return targets

    def _draw(self, seed: int) -> EpisodeTargets:
        rng, sim = np.random.RandomState(seed), self.sim
        sim.reset()
        sim.set_positions(self.start_positions[None])
        stages, redraws = [], 0
        for stage in self.spec.stages:
            qpos, poses, refused = draw_stage_target(
                stage, rng, self.target_scale, lambda samples: reach_offsets(samples, self.start_tcp, self._solve_ik),
                lambda qpos, poses: sim.solve(poses[None]), self.attempts)
            redraws += refused
            positions = sim.positions[0]
            points = self.material_points.positions(positions).astype(np.float32)
            stages.append(StageTarget(stage.name, qpos, poses, points, positions))
        return EpisodeTargets(seed, tuple(stages), redraws)

    def _solve_ik(self, targets: list[sapien.Pose]) -> np.ndarray:
        poses = torch.as_tensor(np.stack([np.concatenate([t.p, t.q]) for t in targets]), dtype=torch.float64)
        result = self.kinematics.solve_ik(poses[None], self.start_q)
        if not bool(result.reached.all()):
            arm = int(torch.nonzero(~result.reached[0])[0, 0])
            raise ValueError(f"TCP target {targets[arm]} is unreachable (IK error {float(result.error[0, arm]):.2e}, "
                             f"joints {result.q[0, arm * ARM_DOF:(arm + 1) * ARM_DOF].tolist()} rad)")
        return result.q[0].numpy()
