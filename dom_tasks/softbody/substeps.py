"""How many sub-steps a grasp motion is split into, so that each keeps the Newton iterations near the
linearised predictor (see :class:`~dom_tasks.softbody.settings.SolverSettings`)."""

from __future__ import annotations

import numpy as np

from dom_tasks.softbody.model import SoftBodyModel
from dom_tasks.softbody.poses import rotation_angle
from dom_tasks.softbody.settings import SolverSettings


def count_substeps(model: SoftBodyModel, settings: SolverSettings, start: np.ndarray, target: np.ndarray,
                   before: np.ndarray, after: np.ndarray) -> int:
    """Sub-steps for the grasp motion ``start`` -> ``target`` (E, G, 7), which moves the grasped nodes from
    ``before`` to ``after`` (E, K, 3, m; :meth:`GraspSet.node_positions
    <dom_tasks.softbody.grasps.GraspSet.node_positions>` of the two): the motion of the grasped nodes is
    split into its best-fit rigid part (free for the linearised predictor except for its rotation) and the
    rest, which deforms the body; each sub-step keeps both small (``settings.max_substep_motion`` of the
    shortest edge, ``settings.max_substep_rotation``). With obstacles the whole motion counts, so that no
    sub-step moves a node through an obstacle."""
    if model.num_grasps == 0:
        return 1
    rotation, deforming = best_fit_rotation(before, after)
    if not model.contacts.empty:  # rigid motion too, or the predictor could tunnel through obstacles
        deforming = float(np.linalg.norm(after - before, axis=-1).max())
    angle = np.arccos(np.clip((np.trace(rotation, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)).max()
    angle = max(angle, rotation_angle(start[..., 3:], target[..., 3:]).max())
    by_motion = deforming / (settings.max_substep_motion * model.min_edge_length)
    return max(1, int(np.ceil(by_motion)), int(np.ceil(angle / settings.max_substep_rotation)))


def best_fit_rotation(before: np.ndarray, after: np.ndarray) -> tuple[np.ndarray, float]:
    """Per env, the rotation (E, 3, 3) of the rigid motion that best maps points ``before`` (E, K, 3) onto
    ``after`` (Kabsch), and the largest distance (m) of any point from that rigid prediction."""
    p = before - before.mean(axis=1, keepdims=True)
    q = after - after.mean(axis=1, keepdims=True)
    u, _, vt = np.linalg.svd(np.einsum("eki,ekj->eij", p, q))
    d = np.sign(np.linalg.det(np.einsum("eij,ejk->eik", u, vt)))
    vt[:, 2] *= d[:, None]
    rotation = np.einsum("eji,ekj->eik", vt, u)  # V U^T
    deforming = np.linalg.norm(q - np.einsum("eij,ekj->eki", rotation, p), axis=-1).max()
    return rotation, float(deforming)
