"""The oracle extractor: ground-truth material points, the upper bound for every learned extractor; optionally
with i.i.d. Gaussian reading noise, a stand-in for a learned extractor's per-frame jitter."""

from __future__ import annotations

import numpy as np
import torch

from dom_tasks.common.checks import is_finite, is_integer, require
from perception.common.extractor import KeypointExtractor
from perception.registry import register


@register("oracle")
class OracleExtractor(KeypointExtractor):
    """Returns the simulator's material points, ``(K, 3) -> (K, 3)``, metres: unchanged, or plus noise.

    Its input is the privileged observation entry ``material_points`` (positions of fixed FEM nodes), not
    the camera cloud; only configs that name ``perception=oracle`` use it.

    With ``noise_mm > 0`` every reading adds i.i.d. Gaussian noise of standard deviation ``noise_mm`` mm
    (``noise_mm / 1000`` m) to each coordinate of each keypoint, drawn afresh per call from the oracle's own
    generator (``perception=oracle perception.noise_mm=2.8``: the learned extractors' measured jitter, 2.3-4.1 mm
    a coordinate). The generator is seeded by :meth:`reseed`, which a trial calls with its seed before its first
    reading, so two trials with the same seed read the same noise and different seeds different noise. With
    ``noise_mm = 0`` (the default) the points come back bit for bit, and the generator is never drawn from.

    Args:
        num_keypoints: how many material points the task exposes (K).
        noise_mm: standard deviation of the reading noise per coordinate, mm (>= 0).
        noise_seed: ``None`` (the default): :meth:`reseed` seeds the noise with the seed it is given (a trial's
            seed); an integer: the noise is seeded with this instead, at construction and at every
            :meth:`reseed` (every trial then reads the same noise sequence).
    """

    input_key = "material_points"

    def __init__(self, num_keypoints: int = 32, noise_mm: float = 0.0, noise_seed: int | None = None):
        require("noise_mm", noise_mm, is_finite(noise_mm) and noise_mm >= 0, "a finite number >= 0 (mm)", "oracle")
        require("noise_seed", noise_seed, noise_seed is None or (is_integer(noise_seed) and noise_seed >= 0),
                "null or an integer >= 0", "oracle")
        self.num_keypoints = num_keypoints
        self.noise_m = float(noise_mm) * 1e-3
        self.noise_seed = noise_seed
        self.rng = np.random.default_rng(0 if noise_seed is None else noise_seed)

    def reseed(self, seed: int) -> None:
        """Restart the noise sequence from ``seed`` (or from ``noise_seed`` if one was given)."""
        self.rng = np.random.default_rng(seed if self.noise_seed is None else self.noise_seed)

    def extract_batch(self, cloud: torch.Tensor) -> torch.Tensor:
        if cloud.shape[1] != self.num_keypoints:
            raise ValueError(f"oracle expects {self.num_keypoints} material points, got {cloud.shape[1]}")
        if self.noise_m == 0:
            return cloud
        noise = self.rng.normal(0.0, self.noise_m, tuple(cloud.shape))  # float64, metres
        return (cloud.double() + torch.from_numpy(noise).to(cloud.device)).to(cloud.dtype)
