"""The sponge's render mesh: a render-only SAPIEN entity whose triangle mesh follows the FEM surface.

On the CPU renderer, the mesh is replaced each control step (a new ``RenderBodyComponent`` holding a
``RenderShapeTriangleMesh``): measured at ~0.1 ms for 1.6k vertices, far below the render itself.
"""

from __future__ import annotations

import numpy as np
import sapien


class SpongeRenderMesh:
    """A deformable triangle mesh in one SAPIEN sub-scene.

    Args:
        scene: the ``sapien.Scene`` to add the entity to.
        triangles: ``(F, 3)`` vertex indices, counter-clockwise seen from outside.
        rgba: base colour.
        name: entity name.
    """

    def __init__(self, scene: sapien.Scene, triangles: np.ndarray, rgba=(0.95, 0.8, 0.25, 1.0), name="sponge"):
        self.triangles = np.ascontiguousarray(triangles, dtype=np.uint32)
        self.material = sapien.render.RenderMaterial(base_color=list(rgba), roughness=0.9)
        self.entity = sapien.Entity()
        self.entity.name = name
        self._component: sapien.render.RenderBodyComponent | None = None
        self._scene = scene
        self._added = False

    @property
    def segmentation_id(self) -> int:
        """The id this mesh has in camera segmentation images (``per_scene_id``)."""
        return self.entity.per_scene_id

    def update(self, vertices: np.ndarray) -> None:
        """Show the mesh at world positions ``vertices (V, 3)`` metres."""
        vertices = np.ascontiguousarray(vertices, dtype=np.float32)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.isfinite(vertices).all():
            raise ValueError(f"render vertices must be finite (V, 3), got {vertices.shape}")
        if self._component is not None:
            self.entity.remove_component(self._component)
        shape = sapien.render.RenderShapeTriangleMesh(
            vertices, self.triangles, vertex_normals(vertices, self.triangles), np.zeros((0, 2), np.float32),
            self.material,
        )
        self._component = sapien.render.RenderBodyComponent()
        self._component.attach(shape)
        self.entity.add_component(self._component)
        if not self._added:
            self._scene.add_entity(self.entity)
            self._added = True


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unit normals ``(V, 3)`` float32: the area-weighted sum of the incident triangles' normals."""
    corners = vertices[triangles]
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, triangles[:, k], face)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return (normals / np.maximum(length, 1e-12)).astype(np.float32)
