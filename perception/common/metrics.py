"""How well keypoints stick to the material: consistency metrics against ground-truth material points.

For one sequence of ``T`` frames with keypoints ``kp (T, K, 3)``, material points ``m (T, P, 3)`` and their rest
positions ``rest (P, 3)`` (all metres), with ``c_k(t)`` the material point nearest to keypoint ``k`` at ``t``:

* :func:`distance_to_material` — ``|kp_k(t) - m_{c_k(t)}(t)|`` ``(T, K)``: does the keypoint lie on the object;
* :func:`material_space_drift` — ``mean_t |rest[c_k(t)] - rest[c_k(0)]|`` ``(K,)``: how far the keypoint
  wanders over the material (0 for a keypoint glued to a material point, whatever the deformation);
* :func:`pck` — fraction of ``(t, k)`` with ``|kp_k(t) - m_{c_k(0)}(t)|`` below each threshold: the keypoint
  stays with the material point it started on;
* :func:`jitter` — ``mean |Δkp_k(t) - Δm_{c_k(t)}(t)|`` over consecutive frames: keypoint motion beyond the
  true motion of the material under it;
* :func:`roughness` — ``sqrt(mean |kp_k(t+1) - 2 kp_k(t) + kp_k(t-1)|^2)``: how unevenly points move from frame
  to frame (0 for any motion at constant velocity; a smooth deformation's material points have ~0.06 mm);
  :func:`evaluate` gives it for the keypoints, for the material points they start on and for the clouds'
  centroids (the input's own roughness: which pixels see the sponge changes from frame to frame);
* :func:`inclusivity` — fraction of keypoints within a threshold of the cloud;
* :func:`coverage` — IoU of the keypoints' and the cloud's axis-aligned bounding boxes (areas for a flat cloud),
  averaged over frames.

:func:`evaluate` runs an extractor on every sequence of a :class:`CloudDataset` and averages;
:func:`inference_latency_ms` / :func:`inference_latency` time it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from perception.common.dataset import CloudDataset
from perception.common.extractor import KeypointExtractor

PCK_THRESHOLDS = (0.005, 0.01, 0.02)  # metres
INCLUSIVITY_THRESHOLD = 0.005  # metres
ROUGHNESS_KEYS = ("roughness_mm", "material_roughness_mm", "cloud_roughness_mm")


def nearest_material(keypoints: np.ndarray, material: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index ``(T, K)`` of each keypoint's nearest material point and the distance ``(T, K)`` to it."""
    _check_sequence(keypoints, material)
    found = [cKDTree(m).query(k) for k, m in zip(keypoints, material, strict=True)]
    return np.stack([i for _, i in found]), np.stack([d for d, _ in found])


def distance_to_material(keypoints: np.ndarray, material: np.ndarray) -> np.ndarray:
    """Each keypoint's distance ``(T, K)`` to its nearest material point, metres."""
    return nearest_material(keypoints, material)[1]


def material_space_drift(keypoints: np.ndarray, material: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """Per keypoint ``(K,)``: mean over frames of the rest-space distance from its frame-0 material point, metres."""
    index, _ = nearest_material(keypoints, material)
    anchored = rest[index]  # (T, K, 3)
    return np.linalg.norm(anchored - anchored[:1], axis=-1).mean(axis=0)


def pck(keypoints: np.ndarray, material: np.ndarray,
        thresholds: Sequence[float] = PCK_THRESHOLDS) -> dict[float, float]:
    """Fraction of keypoints within each threshold (metres) of the current position of their frame-0 material point."""
    index, _ = nearest_material(keypoints[:1], material[:1])
    tracked = material[:, index[0]]  # (T, K, 3)
    error = np.linalg.norm(keypoints - tracked, axis=-1)
    return {float(t): float((error < t).mean()) for t in thresholds}


def jitter(keypoints: np.ndarray, material: np.ndarray) -> float:
    """Mean norm of keypoint displacement minus the displacement of the material point under it, metres/frame."""
    if len(keypoints) < 2:
        raise ValueError("jitter needs at least 2 frames")
    index, _ = nearest_material(keypoints[:-1], material[:-1])
    frames = np.arange(len(keypoints) - 1)[:, None]
    material_motion = material[frames + 1, index] - material[frames, index]
    return float(np.linalg.norm(np.diff(keypoints, axis=0) - material_motion, axis=-1).mean())


def roughness(points: np.ndarray) -> float:
    """RMS norm of the second difference over frames of ``points (T, K, 3)`` (metres, ``T >= 3``), metres."""
    if len(points) < 3:
        raise ValueError("roughness needs at least 3 frames")
    second = points[2:] - 2 * points[1:-1] + points[:-2]
    return float(np.sqrt((np.linalg.norm(second, axis=-1) ** 2).mean()))


def inclusivity(keypoints: np.ndarray, clouds: np.ndarray, threshold: float = INCLUSIVITY_THRESHOLD) -> float:
    """Fraction of keypoints ``(T, K, 3)`` within ``threshold`` (metres) of their frame's cloud ``(T, N, 3)``."""
    _check_sequence(keypoints, clouds)
    distances = np.stack([cKDTree(c).query(k)[0] for k, c in zip(keypoints, clouds, strict=True)])
    return float((distances < threshold).mean())


def coverage(keypoints: np.ndarray, clouds: np.ndarray, flat: float = 0.05) -> float:
    """Mean over frames of the IoU of the keypoints' and the cloud's axis-aligned bounding boxes.

    Axes along which a frame's cloud extends less than ``flat`` times its largest extent are left out (a top
    camera sees a nearly planar sponge: its 3D box has almost no volume), so the IoU is of areas there."""
    _check_sequence(keypoints, clouds)
    k_low, k_high, c_low, c_high = keypoints.min(1), keypoints.max(1), clouds.min(1), clouds.max(1)
    extent = c_high - c_low  # (T, 3)
    used = extent >= flat * extent.max(-1, keepdims=True)
    overlap = np.where(used, np.clip(np.minimum(k_high, c_high) - np.maximum(k_low, c_low), 0.0, None), 1.0).prod(-1)
    union = np.where(used, k_high - k_low, 1.0).prod(-1) + np.where(used, extent, 1.0).prod(-1) - overlap
    return float((overlap / union).mean())


def evaluate(extractor: KeypointExtractor, dataset: CloudDataset, thresholds: Sequence[float] = PCK_THRESHOLDS,
             inclusivity_threshold: float = INCLUSIVITY_THRESHOLD) -> dict[str, float]:
    """All metrics, averaged over the dataset's sequences (drift, distance and jitter in millimetres)."""
    if dataset.rest_material_points is None:
        raise ValueError("evaluation needs rest_material_points in the dataset")
    if extractor.input_key != "point_cloud":
        raise ValueError(f"evaluate runs on camera clouds; {type(extractor).__name__} reads {extractor.input_key!r}")
    per_sequence = []
    for frames in dataset.sequences():
        clouds, material = dataset.clouds[frames], dataset.material_points[frames]
        extractor.start_sequence(clouds[0])
        keypoints = np.asarray(extractor(clouds), dtype=np.float64)
        scores = {
            "drift_mm": 1e3 * float(material_space_drift(keypoints, material, dataset.rest_material_points).mean()),
            "distance_to_material_mm": 1e3 * float(distance_to_material(keypoints, material).mean()),
            "jitter_mm": 1e3 * jitter(keypoints, material),
            **_roughness_scores(keypoints, material, clouds),
            "inclusivity": inclusivity(keypoints, clouds, inclusivity_threshold),
            "coverage": coverage(keypoints, clouds),
        }
        scores.update({f"pck@{1e3 * t:g}mm": v for t, v in pck(keypoints, material, thresholds).items()})
        per_sequence.append(scores)
    return {key: (_mean_of_finite if key in ROUGHNESS_KEYS else _mean)([s[key] for s in per_sequence])
            for key in per_sequence[0]}


def _roughness_scores(keypoints: np.ndarray, material: np.ndarray, clouds: np.ndarray) -> dict[str, float]:
    """:func:`roughness` in mm of the keypoints, of the material points they start on and of the clouds'
    centroids; NaN for a sequence of fewer than 3 frames."""
    if len(keypoints) < 3:
        return dict.fromkeys(ROUGHNESS_KEYS, float("nan"))
    start = nearest_material(keypoints[:1], material[:1])[0][0]
    return {"roughness_mm": 1e3 * roughness(keypoints), "material_roughness_mm": 1e3 * roughness(material[:, start]),
            "cloud_roughness_mm": 1e3 * roughness(clouds.mean(axis=1, keepdims=True))}


def _mean(values: list[float]) -> float:
    return float(np.mean(values))


def _mean_of_finite(values: list[float]) -> float:
    """The mean of the sequences long enough to have a roughness (NaN if none is)."""
    finite = [v for v in values if np.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")


def inference_latency_ms(extractor: KeypointExtractor, cloud: np.ndarray, repeats: int = 20, warmup: int = 3) -> float:
    """Median wall time (ms) of one unbatched call ``extractor(cloud (N, 3))``."""
    return inference_latency(extractor, cloud, repeats, warmup)[0]


def inference_latency(extractor: KeypointExtractor, cloud: np.ndarray, repeats: int = 20,
                      warmup: int = 3) -> tuple[float, float]:
    """Median (wall ms, process CPU ms) of one unbatched call ``extractor(cloud (N, 3))``; the CPU time is less
    affected by other work on a shared machine."""
    for _ in range(warmup):
        extractor(cloud)
    wall, cpu = [], []
    for _ in range(repeats):
        start_wall, start_cpu = time.perf_counter(), time.process_time()
        extractor(cloud)
        wall.append(time.perf_counter() - start_wall)
        cpu.append(time.process_time() - start_cpu)
    return 1e3 * float(np.median(wall)), 1e3 * float(np.median(cpu))


def _check_sequence(points: np.ndarray, reference: np.ndarray) -> None:
    if points.ndim != 3 or reference.ndim != 3 or len(points) != len(reference) or points.shape[-1] != 3:
        raise ValueError(f"expected (T, K, 3) and (T, P, 3) with the same T, got {points.shape}, {reference.shape}")
