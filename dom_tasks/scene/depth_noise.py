"""A depth-noise model of a D435-class stereo depth camera, applied to a depth image before it becomes points.

:func:`add_depth_noise` turns a depth image ``(H, W)`` m (0: no return) into the camera's :class:`NoisyDepth`, in
this order: (1) holes: pixels that lose their depth (:attr:`~DepthNoiseOptions.hole_fraction` anywhere,
:attr:`~DepthNoiseOptions.edge_hole_fraction` at depth edges); (2) flying pixels: a depth-edge pixel (one whose
depth differs from a 4-neighbour's by more than :attr:`~DepthNoiseOptions.edge_threshold`) that is not a hole
takes, with probability :attr:`~DepthNoiseOptions.flying_probability`, a depth uniformly between its own and that
neighbour's (the one across the largest jump), as a stereo matching window straddling both sides does; (3) axial
noise: Gaussian along the optical axis with the standard deviation of Intel's depth RMS error model,
``sigma_z = z^2 * subpixel / (f_px * baseline)`` (f_px: the focal length in pixels at the image's resolution);
(4) quantisation: depth rounded to the nearest multiple of :attr:`~DepthNoiseOptions.depth_unit` and stored as the
z16 stream does (uint16 counts, 0 for no depth; counts past 65535 are no depth). :meth:`NoisyDepth.moved` moves
the camera's points along their rays to the noisy depth: how both cameras (:mod:`dom_tasks.scene.camera`'s
rendered one, :mod:`dom_tasks.scene.raycast_camera`'s ray cast) make noisy clouds.

The defaults (:class:`DepthNoiseOptions`) and their sources:

- ``baseline`` 50 mm: the D435's stereo baseline (Intel RealSense D400 Series Product Family Datasheet, document
  337029; the revision was not checked here).
- ``subpixel`` 0.08 px RMS and the z^2 model: A. Grunnet-Jepsen, J. N. Sweetser, J. Woodfill, "Best-Known-Methods
  for Tuning Intel RealSense D400 Depth Cameras for Best Performance" (Intel white paper), which gives the depth
  RMS error as distance^2 x subpixel / (focal length in px x baseline) and a subpixel RMS of about 0.08 as typical
  of a well-textured scene (it ranges from about 0.05 to 0.1 and more with scene and settings).
- ``depth_unit`` 1 mm: the D400's default depth units (1000 um) of its z16 stream (datasheet; ``depth_units`` in
  librealsense; the real env's camera checks it, ``configs/env/real.yaml``).
- ``edge_threshold`` 10 mm, ``flying_probability`` 0.5, ``hole_fraction`` 0.005, ``edge_hole_fraction`` 0.2:
  assumptions, not published figures: D400 depth is known to have flying pixels and more invalid pixels at depth
  discontinuities and on steep (grazing) surfaces, whose rate depends on the scene, the lighting and the
  post-processing; these values are a plausible start for a textured sponge at 0.2-0.3 m, to be swept
  (:attr:`DepthNoiseOptions.scale`). A steep surface is an edge here too: at 0.25 m under the top camera (f_px
  290) a pixel spans about 0.9 mm, so a surface steeper than about 85 degrees to the image plane jumps more than
  10 mm between neighbours.

Not modelled: the noise's spatial correlation (per pixel independent here), the D435's minimum depth, the
invalid band the left imager's occlusion leaves beside foreground objects, temporal filtering and the other
post-processing filters; the rendered camera's depth is already whole millimetres (ManiSkill's int16 positions),
the input here either way.

Each frame's noise comes from its own generator (:func:`depth_noise_rng`: of the episode's seed and the frame's
step), so a trial is reproducible and a frame's noise does not depend on how many frames came before it.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from dom_tasks.common.checks import is_finite, is_positive, require

Z16_MAX = 65535
"""The largest count of the z16 depth format (uint16; 0 is no depth)."""


@dataclass(frozen=True)
class DepthNoiseOptions:
    """The depth-noise model's parameters (see the module docstring for their sources); each invalid value raises a
    ValueError naming it, the value and what is allowed.

    Attributes:
        scale: >= 0, the noise level: multiplies the axial noise's standard deviation, the flying-pixel probability
            and both hole fractions (probabilities clipped at 1); 0 leaves only the quantisation.
        subpixel: px, > 0: the stereo matcher's subpixel RMS error (0.08 typical).
        baseline: m, > 0: the stereo baseline (the D435's 0.05).
        depth_unit: m, > 0: the depth quantum of the z16 stream (the D435's default 0.001).
        edge_threshold: m, > 0: a pixel is at a depth edge where its depth and a 4-neighbour's differ by more.
        flying_probability: in [0, 1]: the chance that an edge pixel (not a hole) takes a depth between the two
            sides.
        hole_fraction: in [0, 1]: the chance that a pixel away from edges loses its depth.
        edge_hole_fraction: in [0, 1]: the chance that an edge pixel loses its depth.
    """

    scale: float = 1.0
    subpixel: float = 0.08
    baseline: float = 0.05
    depth_unit: float = 0.001
    edge_threshold: float = 0.01
    flying_probability: float = 0.5
    hole_fraction: float = 0.005
    edge_hole_fraction: float = 0.2

    def __post_init__(self):
        owner = type(self).__name__
        require("scale", self.scale, is_finite(self.scale) and self.scale >= 0, "a finite number >= 0", owner)
        for name in ("subpixel", "baseline", "depth_unit", "edge_threshold"):
            require(name, getattr(self, name), is_positive(getattr(self, name)), "a finite number > 0", owner)
        for name in ("flying_probability", "hole_fraction", "edge_hole_fraction"):
            value = getattr(self, name)
            require(name, value, is_finite(value) and 0 <= value <= 1, "a probability in [0, 1]", owner)

    @classmethod
    def of(cls, value) -> DepthNoiseOptions | None:
        """``value`` as options: itself if options or None, a mapping of their fields (a config's; unknown keys
        refused, naming the allowed ones) as options; ValueError for anything else."""
        if value is None or isinstance(value, cls):
            return value
        names = [field.name for field in fields(cls)]
        require("depth_noise", value, hasattr(value, "keys") and set(value.keys()) <= set(names),
                f"None, {cls.__name__} or a mapping of its keys {names}")
        return cls(**{name: value[name] for name in value.keys()})

    def sigma(self, depth, focal_px: float):
        """m, the axial noise's standard deviation at ``depth`` (m, any shape) for a focal length of ``focal_px``
        px: ``scale * depth^2 * subpixel / (focal_px * baseline)``."""
        return self.scale * np.square(depth) * self.subpixel / (focal_px * self.baseline)


class NoisyDepth(NamedTuple):
    """A depth image as the camera gives it.

    Attributes:
        z16: ``(H, W)`` uint16, depth in counts of ``depth_unit``; 0: no depth (none there, or a hole).
        depth_unit: m per count.
        flying: ``(H, W)`` bool, the flying pixels (their depth taken between the two sides of an edge).
        holes: ``(H, W)`` bool, the pixels that had a depth and lost it (a flying pixel is never one).
    """

    z16: np.ndarray
    depth_unit: float
    flying: np.ndarray
    holes: np.ndarray

    @property
    def depth(self) -> np.ndarray:
        """``(H, W)`` float64 m, the depth (0: none)."""
        return self.z16 * self.depth_unit

    def moved(self, points: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """``points`` ``(H, W, 3)`` float64, one per pixel in the camera's frame (any axes, its origin at the
        optical centre, any unit), seen at ``depth`` ``(H, W)`` m (the image this came from), moved along their
        rays to this depth: each scaled by the noisy over the original depth; 0 where this has no depth."""
        seen = (self.z16 > 0) & (depth > 0)
        ratio = np.divide(self.depth, depth, out=np.zeros_like(self.depth), where=seen)
        return points * ratio[..., None]


def depth_noise_rng(seed: int, step: int, stage: int | None = None) -> np.random.Generator:
    """The generator of one frame's noise in the episode seeded ``seed`` (>= 0): its observation at episode step
    ``step``, or with ``stage`` its stage ``stage``'s target frame (``step`` 0). A stream of its own (NumPy's
    ``SeedSequence`` of the three), so the episode's other draws do not change when the noise is turned on."""
    return np.random.default_rng([int(seed), int(step), 0 if stage is None else 1 + int(stage)])


def add_depth_noise(depth: np.ndarray, focal_px: float, options: DepthNoiseOptions,
                    rng: np.random.Generator) -> NoisyDepth:
    """The camera's depth of the true ``depth`` ``(H, W)`` m along the optical axis (0: no return), with the noise
    of ``options`` drawn from ``rng`` (see the module docstring); ``focal_px``: px, the camera's focal length along
    its baseline (``fx``) at the image's resolution. The same ``rng`` state gives the same frame."""
    depth = np.asarray(depth, dtype=np.float64)
    require("depth", depth.shape, depth.ndim == 2 and np.isfinite(depth).all() and (depth >= 0).all(),
            "a finite (H, W) image of depths >= 0 m")
    require("focal_px", focal_px, is_positive(focal_px), "a finite focal length > 0 px")
    scale, seen = options.scale, depth > 0
    jump, other = _largest_jump(depth)
    edge = seen & (jump > options.edge_threshold)
    hole_chance = np.where(edge, min(1.0, scale * options.edge_hole_fraction), min(1.0, scale * options.hole_fraction))
    holes = seen & (rng.random(depth.shape) < hole_chance)
    flying = edge & ~holes & (rng.random(depth.shape) < min(1.0, scale * options.flying_probability))
    noisy = np.where(flying, depth + rng.random(depth.shape) * (other - depth), depth)
    noisy = noisy + options.sigma(noisy, focal_px) * rng.standard_normal(depth.shape)
    counts = np.rint(noisy / options.depth_unit)
    kept = seen & ~holes & (counts >= 1) & (counts <= Z16_MAX)
    return NoisyDepth(np.where(kept, counts, 0).astype(np.uint16), options.depth_unit, flying, holes)


def _largest_jump(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel of ``depth`` ``(H, W)``, the largest ``|depth - neighbour's|`` over its 4-neighbours that have a
    depth (0 if none does, or the pixel has none) and that neighbour's depth (the pixel's own where none)."""
    padded = np.pad(depth, 1)
    neighbours = np.stack([padded[:-2, 1:-1], padded[2:, 1:-1], padded[1:-1, :-2], padded[1:-1, 2:]])
    jumps = np.where((neighbours > 0) & (depth > 0), np.abs(neighbours - depth), 0.0)
    largest = np.argmax(jumps, axis=0)[None]
    jump = np.take_along_axis(jumps, largest, 0)[0]
    other = np.where(jump > 0, np.take_along_axis(neighbours, largest, 0)[0], depth)
    return jump, other
