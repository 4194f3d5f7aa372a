"""From observations to controller features: a perception plugin plus the task's region of interest.

A reading reports its phases (the camera cloud, its preparation, the network; see
:data:`~dom_experiments.loop.phases.READING_PHASES`) to the ``phase`` hook it is given, by default none."""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from dom_experiments.loop.clouds import (
    SAMPLINGS,
    pixel_rankings,
    prepare_cloud,
    ranked_pixel_clouds,
    resampled_clouds,
)
from dom_experiments.loop.input_contract import reading_of
from dom_experiments.loop.phases import PhaseHook, no_phase
from dom_tasks.common.checks import require, require_integer
from perception import KeypointExtractor


class FeatureReader:
    """Extracts keypoints with ``extractor`` and keeps the ``n`` of them in the task's ROI as features.

    The ROI is a region of the sponge fixed by the task: at the start of an episode, the ``n`` keypoints
    matched one-to-one (minimum total distance) to the ROI's material points are chosen and kept for the
    episode. For the oracle they are exactly the ROI's material points.

    Args:
        extractor: any perception plugin; its ``input_key`` says what it reads (the sponge's camera
            cloud ``"point_cloud"`` or the privileged ``"material_points"``).
        env: the task env (``env.unwrapped`` is a :class:`~dom_tasks.tasks.sponge_env.SpongeTaskEnv`).
        num_points: network inputs have this many points (the paper: 2048).
        sampling: ``"farthest_point"``: camera clouds are prepared as the training data were (voxel thinning,
            outlier removal, farthest point sampling from the first point,
            :func:`~dom_experiments.loop.clouds.prepare_cloud`); ``"fixed_pixels"``: the points of the
            best-ranked pixels in fixed rankings of the top camera's pixels
            (:func:`~dom_experiments.loop.clouds.ranked_pixel_clouds`; smoother along a motion than farthest
            points).
        resamples: with more than 1, the keypoints of a camera cloud are the mean over this many network inputs
            of it, one batch: farthest-point subsets from random starts
            (:func:`~dom_experiments.loop.clouds.resampled_clouds`), or the first ``resamples`` pixel
            rankings.
        target_resamples: the same for the target clouds, read once per episode: their reading noise is a
            bias that the closed loop cannot average out.
        seed: seeds the farthest-point subsets' starts (the pixel rankings are fixed: the same for every run).
    """

    def __init__(self, extractor: KeypointExtractor, env, num_points: int = 2048, resamples: int = 1,
                 target_resamples: int = 1, seed: int = 0, sampling: str = "farthest_point"):
        for name, value in (("resamples", resamples), ("target_resamples", target_resamples)):
            require_integer(name, value, 1)
        require("sampling", sampling, sampling in SAMPLINGS, f"one of {SAMPLINGS}")
        self.extractor = extractor
        self.task = env.unwrapped
        self.num_points = num_points
        self.resamples = resamples
        self.target_resamples = target_resamples
        self.sampling = sampling
        self.rng = np.random.default_rng(seed)
        self.roi: np.ndarray | None = None
        self.rankings = None
        if sampling == "fixed_pixels":
            self.num_pixels = self.task.task_options.camera_pixels
            self.rankings = pixel_rankings(max(resamples, target_resamples), self.num_pixels)

    @classmethod
    def from_config(cls, extractor: KeypointExtractor, env, cfg: Mapping[str, Any], seed: int) -> FeatureReader:
        """The reader of an experiment config (``cloud_sampling``, ``cloud_resamples``: null for the checkpoint's;
        ``target_resamples``), its inputs as ``extractor``'s checkpoint says they were made
        (:func:`~dom_experiments.loop.input_contract.reading_of`: a setting that contradicts it is refused unless
        ``force_contract``)."""
        reading = reading_of(cfg, extractor)
        return cls(extractor, env, num_points=reading.points, resamples=reading.resamples,
                   target_resamples=cfg["target_resamples"], seed=seed, sampling=reading.sampling)

    def keypoints(self, obs: Any, info: Mapping[str, Any], phase: PhaseHook = no_phase) -> np.ndarray:
        """All keypoints ``(K, 3)`` m of the current observation; its phases reported to ``phase``."""
        if self.extractor.input_key == "material_points":
            return self.reading(None, info["material_points"][0].numpy(), phase=phase)
        return self.reading(self._camera_cloud(obs, phase), None, self.camera_pixels(obs), phase=phase)

    def reading(self, cloud: np.ndarray | None, material_points: np.ndarray | None,
                pixels: np.ndarray | None = None, phase: PhaseHook = no_phase) -> np.ndarray:
        """All keypoints ``(K, 3)`` m of a recorded frame: its camera cloud ``(M, 3)`` m (and, for fixed-pixel
        inputs, the pixels ``(M,)`` that saw it, see :meth:`subset_keypoints`) or, for an extractor of material
        points, those ``(P, 3)`` m (only what the extractor reads is needed)."""
        if self.extractor.input_key == "material_points":
            with phase("network"):
                return self.extractor(material_points)
        if self.extractor.input_key != "point_cloud":
            raise ValueError(f"unknown extractor input_key {self.extractor.input_key!r}")
        return self.cloud_keypoints(cloud, pixels=pixels, phase=phase)

    def _camera_cloud(self, obs: Any, phase: PhaseHook = no_phase) -> np.ndarray:
        with phase("cloud"):
            cloud = self.task.sponge_cloud(obs)
        if len(cloud) == 0:
            raise ValueError("the camera sees no sponge point: empty point cloud")
        return cloud

    def camera_pixels(self, obs: Any) -> np.ndarray | None:
        """The pixels ``(M,)`` that saw the camera cloud where fixed-pixel inputs need them (else None)."""
        return self.task.sponge_pixels(obs) if self.sampling == "fixed_pixels" else None

    def cloud_keypoints(self, cloud: np.ndarray, resamples: int | None = None,
                        pixels: np.ndarray | None = None, phase: PhaseHook = no_phase) -> np.ndarray:
        """Keypoints ``(K, 3)`` m of a camera cloud ``(M, 3)`` m: of the one network input (farthest points: the
        prepared cloud), or the mean over ``resamples`` (default ``self.resamples``) inputs (``pixels``: see
        :meth:`subset_keypoints`)."""
        resamples = self.resamples if resamples is None else resamples
        if resamples == 1 and self.sampling == "farthest_point":
            prepared = prepare_cloud(cloud, self.num_points, phase=phase)
            with phase("network"):
                return self.extractor(prepared)
        return self.subset_keypoints(cloud, resamples, pixels, phase).mean(axis=0)

    def subset_keypoints(self, cloud: np.ndarray, count: int, pixels: np.ndarray | None = None,
                         phase: PhaseHook = no_phase) -> np.ndarray:
        """Keypoints ``(count, K, 3)`` m of ``count`` network inputs of a camera cloud ``(M, 3)`` m, one batch:
        farthest-point subsets from random starts, or the points of the first ``count`` pixel rankings, ``pixels
        (M,)`` being the pixels that saw the points (the env's ``sponge_pixels``; required for fixed pixels:
        ``ValueError`` without them)."""
        if self.sampling == "farthest_point":
            inputs = resampled_clouds(cloud, self.num_points, count, self.rng, phase=phase)
        elif pixels is None:
            raise ValueError("fixed-pixel inputs need the pixels that saw the cloud (the env's sponge_pixels(obs))")
        else:
            if count > len(self.rankings):
                self.rankings = pixel_rankings(count, self.num_pixels)
            inputs = ranked_pixel_clouds(cloud, pixels, self.num_points, self.rankings[:count], phase=phase)
        with phase("network"):
            return self.extractor(inputs)

    def select_roi(self, obs: Any, info: Mapping[str, Any]) -> np.ndarray:
        """Choose the ROI keypoints from a start observation; returns their indices ``(n,)``. A tracking
        extractor's sequence starts here (:meth:`~perception.KeypointExtractor.start_sequence`)."""
        cloud = self._camera_cloud(obs) if self.extractor.input_key == "point_cloud" else None
        pixels = self.camera_pixels(obs) if self.extractor.input_key == "point_cloud" else None
        return self.select_roi_of(cloud, info["material_points"][0].numpy(), info["features"][0].numpy(), pixels)

    def select_roi_of(self, cloud: np.ndarray | None, material_points: np.ndarray | None,
                      roi_material: np.ndarray, pixels: np.ndarray | None = None) -> np.ndarray:
        """:meth:`select_roi` for a recorded start frame (see :meth:`reading`) and its ROI material points
        ``(3n,)`` m."""
        if self.extractor.input_key == "point_cloud":
            self.extractor.start_sequence(prepare_cloud(cloud, self.num_points))
        keypoints = self.reading(cloud, material_points, pixels)
        roi_points = np.asarray(roi_material).reshape(-1, 3)
        if len(keypoints) < len(roi_points):
            raise ValueError(f"{len(keypoints)} keypoints cannot cover {len(roi_points)} ROI points")
        cost = np.linalg.norm(roi_points[:, None] - keypoints[None], axis=-1)
        _, self.roi = linear_sum_assignment(cost)
        return self.roi

    def features(self, obs: Any, info: Mapping[str, Any], phase: PhaseHook = no_phase) -> np.ndarray:
        """Current features ``p`` ``(3n,)`` m; the reading's phases are reported to ``phase``."""
        return self.roi_features(self.keypoints(obs, info, phase))

    def target_features(self, info: Mapping[str, Any], stage: int) -> np.ndarray:
        """Target features ``p*`` ``(3n,)`` m of ``stage``, extracted from the reset info's target data (for the
        oracle: the recorded target material points themselves, without the oracle's reading noise, if any)."""
        oracle = self.extractor.input_key == "material_points"
        key = "target_material_points" if oracle else "target_clouds"
        if key not in info:
            raise ValueError(f"the reset info has no {key!r}: {type(self.extractor).__name__} needs it "
                             "(target clouds need a rendering env with obs_mode='pointcloud')")
        if oracle:  # the recorded points, not a reading: the oracle's noise_mm is jitter of the scene in view
            return self.roi_features(np.asarray(info[key][0][stage].numpy(), dtype=np.float32))
        cloud = np.asarray(info[key][stage], dtype=np.float32)
        pixels = info["target_pixels"][stage] if self.sampling == "fixed_pixels" else None
        return self.roi_features(self.cloud_keypoints(cloud, self.target_resamples, pixels))

    def roi_features(self, keypoints: np.ndarray) -> np.ndarray:
        """The features ``(3n,)`` m of all keypoints ``(K, 3)`` m: the ROI ones, flattened."""
        if self.roi is None:
            raise RuntimeError("select_roi() must run at the episode start first")
        return keypoints[self.roi].reshape(-1).astype(np.float64)


def sampling_spread(reader: FeatureReader, cloud: np.ndarray, repeats: int = 8) -> tuple[float, float]:
    """How much ``reader``'s keypoints of one camera ``cloud (M, 3)`` m depend on the points chosen from it.

    Each of ``repeats`` readings gives :meth:`FeatureReader.cloud_keypoints` the cloud in a fresh random order,
    which changes the points that voxel thinning keeps and where farthest-point sampling starts (and, with
    ``reader.resamples > 1``, draws fresh subsets). Returns ``(spread_mm, wall_ms)``: the standard deviation
    across readings, mean over keypoints and axes, and the median wall time of one reading.
    """
    if repeats < 2:
        raise ValueError(f"repeats must be >= 2, got {repeats}")
    readings, times = [], []
    for _ in range(repeats):
        shuffled = cloud[reader.rng.permutation(len(cloud))]
        start = time.perf_counter()
        readings.append(reader.cloud_keypoints(shuffled))
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.std(readings, axis=0).mean()), 1e3 * float(np.median(times))
