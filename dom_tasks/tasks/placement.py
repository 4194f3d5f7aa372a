"""Place a sponge between two facing clamps: its grasped node sets centred on the TCPs.

:func:`place_task_sponge` is a task's whole geometry (:class:`TaskGeometry`: the placed mesh, the grasped
nodes, where the arms stand, the material points and the ROI), a function of its
:class:`~dom_tasks.tasks.spec.SpongeTaskSpec` only; the ManiSkill env and the batched env both build it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from dom_tasks.agents.dual_arm import DualArmLayout
from dom_tasks.agents.ur3 import READY_TCP_POSITION
from dom_tasks.common.point_ops import farthest_point_sample, outermost_point
from dom_tasks.softbody import TetMesh
from dom_tasks.tasks.material_points import MaterialPoints
from dom_tasks.tasks.spec import SpongeTaskSpec

DEFAULT_MESH_PITCH = 0.01  # m: the task sponges' voxel pitch by default (the presets' own default)


@dataclass(frozen=True)
class TaskGeometry:
    """A task's sponge placed between the clamps at the ready TCP height.

    Attributes:
        mesh: the placed mesh (world rest positions, m: the material coordinates).
        rest_to_world: maps rest-frame points (..., 3) m to the world.
        grasp_ids: (left, right) node ids each clamp holds.
        layout: the arms' bases (their separation holds the grasped node sets' span).
        material_points: the task's :class:`~dom_tasks.tasks.material_points.MaterialPoints` in the mesh
            (on the default mesh each is a node; chosen there, so that every pitch has the same points).
        roi: (roi_size,) sorted indices into the material points: the region of interest.
    """

    mesh: TetMesh
    rest_to_world: Callable[[np.ndarray], np.ndarray]
    grasp_ids: tuple[np.ndarray, np.ndarray]
    layout: DualArmLayout
    material_points: MaterialPoints
    roi: np.ndarray


def place_task_sponge(spec: SpongeTaskSpec, mesh_pitch: float = DEFAULT_MESH_PITCH) -> TaskGeometry:
    """The task's sponge, meshed at voxel ``mesh_pitch`` m, between the clamps at the ready TCP height (see
    :class:`TaskGeometry`). Its material points and ROI are those of the default mesh (pitch
    :data:`DEFAULT_MESH_PITCH`), embedded in this one."""
    rest = spec.make_mesh(pitch=mesh_pitch)
    default = rest if mesh_pitch == DEFAULT_MESH_PITCH else spec.make_mesh(pitch=DEFAULT_MESH_PITCH)
    left_ids, right_ids = (rest.nodes_in_box(*box) for box in (spec.left_grasp, spec.right_grasp))
    # placed as the default mesh is (its grasped nodes' centroids), so that every pitch has the same world frame
    default_grasps = (default.nodes_in_box(*box) for box in (spec.left_grasp, spec.right_grasp))
    _, span, rest_to_world = place_between_clamps(default, *default_grasps, READY_TCP_POSITION[2])
    mesh = TetMesh(vertices=rest_to_world(rest.vertices).astype(np.float32), tets=rest.tets, surface=rest.surface)
    material_ids = material_point_ids(default, spec.num_material_points)
    points = (MaterialPoints.of_nodes(material_ids) if default is rest
              else MaterialPoints.embed(rest, default, material_ids))
    anchors = np.asarray(spec.roi_anchors, dtype=np.float64)
    roi_distance = np.linalg.norm(default.vertices[material_ids][:, None] - anchors[None], axis=2).min(axis=1)
    return TaskGeometry(mesh=mesh, rest_to_world=rest_to_world, grasp_ids=(left_ids, right_ids),
                        layout=DualArmLayout(separation=span + 2 * READY_TCP_POSITION[0]),
                        material_points=points, roi=np.sort(np.argsort(roi_distance)[: spec.roi_size]))


def material_point_ids(mesh: TetMesh, count: int) -> np.ndarray:
    """Ids ``(count,)`` of the material points: a farthest-point sample of the rest surface nodes, started
    at the node farthest from their centroid (deterministic)."""
    surface = mesh.surface_node_ids
    points = torch.from_numpy(mesh.vertices[surface].astype(np.float64))[None]
    return surface[farthest_point_sample(points, count, outermost_point(points))[0].numpy()]


def place_between_clamps(mesh: TetMesh, left_ids: np.ndarray, right_ids: np.ndarray,
                         height: float) -> tuple[TetMesh, float, Callable[[np.ndarray], np.ndarray]]:
    """Rigidly move ``mesh`` so the centroids of ``left_ids`` and ``right_ids`` lie on the world x axis
    at ``height`` m, symmetric about the origin, left at -x.

    Returns the placed mesh (its vertices are the material coordinates from now on), the distance between
    the two centroids, m (the TCP separation the arms must hold), and the map of rest-frame points
    ``(..., 3)`` to the world.
    """
    rest = mesh.vertices.astype(np.float64)
    left, right = rest[left_ids].mean(axis=0), rest[right_ids].mean(axis=0)
    span = right - left
    yaw = -np.arctan2(span[1], span[0])
    rotation = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    middle = rotation @ ((left + right) / 2)

    def to_world(points: np.ndarray) -> np.ndarray:
        return np.asarray(points, dtype=np.float64) @ rotation.T - middle + [0.0, 0.0, height]

    moved = TetMesh(vertices=to_world(rest).astype(np.float32), tets=mesh.tets, surface=mesh.surface)
    return moved, float(np.linalg.norm(span[:2])), to_world
