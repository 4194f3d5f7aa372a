"""The named phases of a trial's work, and the hook that reports them.

A phase is a named stretch of work: :func:`~dom_experiments.loop.trial.run_trial` reports its own to its callbacks
(:class:`~dom_experiments.loop.callbacks.TrialCallback`), and hands a :data:`PhaseHook` down to the feature
reading (:meth:`~dom_experiments.loop.features.FeatureReader.features` and the cloud preparation of
:mod:`dom_experiments.loop.clouds`), which report theirs through it. Inside the env step the env records
its own timings (``env.unwrapped.step_timings``: PhysX, FEM, the whole step), which are no phases.

(Not the task's *stages*: those are the targets a task moves through, ``ControlObservation.stage``.)
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext

TRIAL_PHASES = ("calibration", "features", "filter", "jacobian", "controller", "env_step")
"""The trial's phases: ``calibration`` (the calibration motions, once, before the loop; only for a controller or
filter that needs them); then, each loop step in this order, ``features`` (the perception's reading,
``reader.features``), ``filter`` (the feature filter), ``jacobian`` (the env's exact Jacobian, on the steps that
score the controller's estimate or for a controller that acts through it; empty on the others), ``controller``
(``controller.act``), ``env_step`` (``env.step``)."""

READING_PHASES = ("cloud", "voxel", "outliers", "fps", "network")
"""The phases of a reading, inside ``features``: ``cloud`` (the sponge's points taken from the camera cloud,
``SpongeTaskEnv.sponge_cloud``), ``voxel`` (voxel thinning), ``outliers`` (radius outlier removal), ``fps``
(farthest-point sampling), ``network`` (the perception plugin's call; the oracle's too). A reading of material
points has ``network`` only, one of fixed pixels no ``voxel`` nor ``fps``."""

PhaseHook = Callable[[str], AbstractContextManager[None]]
"""``hook(name)`` is a context manager around the phase ``name``."""


def no_phase(name: str) -> AbstractContextManager[None]:
    """The :data:`PhaseHook` that reports nothing."""
    return nullcontext()
