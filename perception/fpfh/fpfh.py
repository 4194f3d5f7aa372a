"""FPFH keypoints (learning-free): Fast Point Feature Histograms (Rusu et al., ICRA 2009) tracked by matching.

The paper's descriptor baseline. Per cloud ``(N, 3)`` m:

* normals: the smallest principal axis of each point's ``normal_neighbours`` nearest points, turned towards
  a viewpoint above the cloud (the top camera);
* SPFH: for each neighbour within ``radius`` (at most ``max_neighbours``), the Darboux-frame angles
  ``(theta, alpha, phi)`` of the pair (the source being the point whose normal is closer to the line joining
  them, as in Open3D; a tie keeps the order), in 11 bins each, every block normalised to 100: ``(N, 33)``;
* FPFH: ``SPFH(p) + sum_k w_k SPFH(p_k) / sum_k w_k`` over the same neighbours with ``w_k = 1 / |p - p_k|``.

Keypoints are *tracked*, not detected per frame: :meth:`FPFHExtractor.start_sequence` takes the sequence's
first cloud as the template, picks its ``K`` keypoints (the ``salient_fraction`` of points whose descriptor is
farthest from any other point's, i.e. the least ambiguous to match, spread out by farthest point sampling) and
keeps their descriptors; on every cloud, keypoint ``k`` is the point whose FPFH is nearest (Euclidean) to template
descriptor ``k``. Nothing ties a match to the material, so on a smooth sponge the paper's observation (no
spatial correspondence) is what the metrics should show. Without a template the first cloud seen is one.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

from dom_tasks.common.point_ops import farthest_point_sample, outermost_point
from perception.common.extractor import KeypointExtractor, Points
from perception.registry import register

BINS = 11
"""Histogram bins per angle (Open3D's and PCL's choice): 33 values per descriptor."""
ANGLE_TIE = 1e-9
"""rad: pairs whose normals make angles this close to the joining line count as ties (no swap)."""
VIEWPOINT_HEIGHT = 1.0
"""m above the cloud's centroid: where normals are turned to (the top camera)."""


@register("fpfh")
class FPFHExtractor(KeypointExtractor):
    """FPFH descriptors matched to a template's: ``(N, 3) -> (K, 3)`` m (points of the input cloud).

    Args:
        num_keypoints: K.
        normal_neighbours: points in each normal's principal-axis fit.
        radius: m, the neighbourhood of the histograms (Open3D's tutorial: 5 point spacings).
        max_neighbours: at most this many neighbours within ``radius``.
        salient_fraction: the share of template points, by descriptor distinctiveness (distance to the nearest
            other descriptor), the keypoints are chosen from.
    """

    def __init__(self, num_keypoints: int = 32, normal_neighbours: int = 16, radius: float = 0.015,
                 max_neighbours: int = 64, salient_fraction: float = 0.25):
        if not (num_keypoints >= 1 and normal_neighbours >= 3 and radius > 0 and max_neighbours >= 1
                and 0 < salient_fraction <= 1):
            raise ValueError(f"fpfh: need num_keypoints >= 1, normal_neighbours >= 3, radius > 0, "
                             f"max_neighbours >= 1, 0 < salient_fraction <= 1; got {num_keypoints}, "
                             f"{normal_neighbours}, {radius}, {max_neighbours}, {salient_fraction}")
        self.num_keypoints = num_keypoints
        self.normal_neighbours = normal_neighbours
        self.radius = radius
        self.max_neighbours = max_neighbours
        self.salient_fraction = salient_fraction
        self.template: np.ndarray | None = None
        """``(K, 33)`` descriptors of the template's keypoints (None until a sequence starts)."""

    @property
    def min_points(self) -> int:
        """Points per cloud: a normal's neighbourhood, and the ``K`` keypoints of a template (the first cloud of a
        sequence may become one)."""
        return max(self.num_keypoints, self.normal_neighbours)

    def start_sequence(self, cloud: Points) -> None:
        points = np.asarray(cloud, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < max(self.num_keypoints, self.normal_neighbours):
            raise ValueError(f"fpfh: a template needs (N, 3) points with N >= {self.num_keypoints} and "
                             f">= {self.normal_neighbours}, got {points.shape}")
        descriptors = self.descriptors(points)
        distinct = cKDTree(descriptors).query(descriptors, k=2)[0][:, 1]  # to the nearest other descriptor
        candidates = max(self.num_keypoints, int(round(self.salient_fraction * len(points))))
        salient = np.argsort(-distinct, kind="stable")[:candidates]
        spread = torch.from_numpy(points[salient])[None]
        chosen = salient[farthest_point_sample(spread, self.num_keypoints, outermost_point(spread))[0].numpy()]
        self.template = descriptors[chosen]

    def extract_batch(self, cloud: torch.Tensor) -> torch.Tensor:
        clouds = cloud.detach().cpu().numpy().astype(np.float64)
        if self.template is None:
            self.start_sequence(clouds[0])
        keypoints = []
        for points in clouds:
            descriptors = self.descriptors(points)
            match = cKDTree(descriptors).query(self.template)[1]
            keypoints.append(points[match])
        return torch.as_tensor(np.stack(keypoints), dtype=torch.float32, device=cloud.device)

    def descriptors(self, points: np.ndarray) -> np.ndarray:
        """FPFH ``(N, 33)`` of ``points (N, 3)`` m (blocks theta, alpha, phi; each block of an SPFH sums to 100)."""
        tree = cKDTree(points)
        normals = estimate_normals(points, tree, self.normal_neighbours)
        k = min(self.max_neighbours + 1, len(points))
        distance, index = tree.query(points, k=k, distance_upper_bound=self.radius)
        distance, index = distance[:, 1:], index[:, 1:]  # drop the point itself
        valid = np.isfinite(distance) & (distance > 0)
        index = np.where(valid, index, 0)
        spfh = simplified_histograms(points, normals, index, valid)
        weight = np.where(valid, 1.0 / np.where(valid, distance, 1.0), 0.0)
        total = weight.sum(axis=1, keepdims=True)
        neighbours = np.einsum("nk,nkd->nd", weight, spfh[index]) / np.where(total > 0, total, 1.0)
        return spfh + neighbours


def estimate_normals(points: np.ndarray, tree: cKDTree, neighbours: int) -> np.ndarray:
    """Unit normals ``(N, 3)``: the least-variance axis of each point's ``neighbours`` nearest points, turned
    towards :data:`VIEWPOINT_HEIGHT` above the cloud's centroid (the top camera), so the sign does not depend on
    the eigen solver (and is the same after a rotation about ``z`` or a shift)."""
    _, index = tree.query(points, k=min(neighbours, len(points)))
    local = points[index] - points[index].mean(axis=1, keepdims=True)
    _, vectors = np.linalg.eigh(np.einsum("nki,nkj->nij", local, local))
    normals = vectors[:, :, 0]
    viewpoint = points.mean(axis=0) + [0.0, 0.0, VIEWPOINT_HEIGHT]
    facing = np.sum(normals * (viewpoint - points), axis=1, keepdims=True)
    return np.where(facing < 0, -normals, normals)


def pair_features(p1: np.ndarray, n1: np.ndarray, p2: np.ndarray, n2: np.ndarray) -> np.ndarray:
    """``(..., 3)`` angles ``(theta, alpha, phi)`` of point pairs ``(..., 3)`` with unit normals, as Open3D's
    ``ComputePairFeatures``: theta in [-pi, pi], alpha and phi cosines in [-1, 1]; zeros for coincident points
    or a normal along the joining line."""
    line = p2 - p1
    length = np.linalg.norm(line, axis=-1, keepdims=True)
    safe = np.where(length > 0, length, 1.0)
    cos1, cos2 = (np.sum(n * line, axis=-1, keepdims=True) / safe for n in (n1, n2))
    # a tie (equal normals share a neighbourhood, hence a fit) keeps the order: rounding must not flip phi
    swap = np.arccos(np.clip(np.abs(cos1), 0, 1)) > np.arccos(np.clip(np.abs(cos2), 0, 1)) + ANGLE_TIE
    source, target = np.where(swap, n2, n1), np.where(swap, n1, n2)
    line = np.where(swap, -line, line)
    phi = np.where(swap, -cos2, cos1)
    v = np.cross(line, source)
    v_length = np.linalg.norm(v, axis=-1, keepdims=True)
    v = v / np.where(v_length > 0, v_length, 1.0)
    w = np.cross(source, v)
    alpha = np.sum(v * target, axis=-1, keepdims=True)
    theta = np.arctan2(np.sum(w * target, axis=-1, keepdims=True), np.sum(source * target, axis=-1, keepdims=True))
    features = np.concatenate([theta, alpha, phi], axis=-1)
    return np.where((length > 0) & (v_length > 0), features, 0.0)


def simplified_histograms(points: np.ndarray, normals: np.ndarray, index: np.ndarray,
                          valid: np.ndarray) -> np.ndarray:
    """SPFH ``(N, 33)`` of each point from its neighbours ``index (N, k)`` (those with ``valid (N, k)``)."""
    features = pair_features(points[:, None], normals[:, None], points[index], normals[index])  # (N, k, 3)
    low = np.array([-np.pi, -1.0, -1.0])
    bins = np.clip(np.floor(BINS * (features - low) / (-2 * low)).astype(int), 0, BINS - 1)  # (N, k, 3)
    flat = bins + BINS * np.arange(3) + 3 * BINS * np.arange(len(points))[:, None, None]  # (N, k, 3) in N x 33
    histogram = np.bincount(flat[valid].ravel(), minlength=3 * BINS * len(points)).reshape(len(points), 3 * BINS)
    count = valid.sum(axis=1, keepdims=True)
    return histogram * (100.0 / np.where(count > 0, count, 1))
