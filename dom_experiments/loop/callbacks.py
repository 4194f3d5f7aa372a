"""Callbacks of a trial (the shape of Stable-Baselines3's ``BaseCallback``): hooks that
:func:`~dom_experiments.loop.trial.run_trial` calls at defined points, to watch a trial without changing it.

In one trial the hooks come in this order::

    on_trial_start(env, config)
    [on_phase_start("calibration") ... on_phase_end("calibration")]   (a controller or filter that needs it)
    per loop step:
        on_step_start(step)
        on_phase_start("features")  [the reading's phases, nested]  on_phase_end("features")
        on_phase_start("filter") ... on_phase_end("filter")
        on_phase_start("controller") ... on_phase_end("controller")
        on_phase_start("env_step") ... on_phase_end("env_step")
        on_step_end(step)
    on_trial_end(log)

The phase names and what each covers are :mod:`dom_experiments.loop.phases`'. A phase's end is reported also when
its work raises; a trial that raises (e.g. :class:`~dom_experiments.loop.failures.FemFailure`) reports no
``on_step_end`` for its last step and no ``on_trial_end``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from dom_experiments.loop.trial import TrialConfig


class TrialCallback:
    """Base class: every hook does nothing; override those you need."""

    def on_trial_start(self, env, config: TrialConfig) -> None:
        """Before anything of the trial runs (the env's reset), with the env and the trial's config."""

    def on_step_start(self, step: int) -> None:
        """A loop step ``step`` (0-based) starts: before its reading."""

    def on_phase_start(self, name: str) -> None:
        """The phase ``name`` starts (:data:`~dom_experiments.loop.phases.TRIAL_PHASES`,
        :data:`~dom_experiments.loop.phases.READING_PHASES`)."""

    def on_phase_end(self, name: str) -> None:
        """The phase ``name`` ended (phases nest: the last started ends first)."""

    def on_step_end(self, step: int) -> None:
        """The loop step ``step`` is done: after its env step, the stage switch and the trial's end check."""

    def on_trial_end(self, log: Mapping[str, np.ndarray]) -> None:
        """The trial is done; ``log`` holds its :class:`~dom_experiments.loop.trial.TrialLog` arrays."""

    @contextmanager
    def phase(self, name: str) -> Iterator[None]:
        """The :data:`~dom_experiments.loop.phases.PhaseHook` of this callback: ``with callback.phase(name):`` calls
        :meth:`on_phase_start` and, also if the block raises, :meth:`on_phase_end`."""
        self.on_phase_start(name)
        try:
            yield
        finally:
            self.on_phase_end(name)


class CallbackList(TrialCallback):
    """Several callbacks as one: each hook calls theirs in order (the ends of phases and steps in reverse, so
    that every callback's phases nest inside those of the callbacks before it)."""

    def __init__(self, callbacks: Sequence[TrialCallback] = ()):
        for callback in callbacks:
            if not isinstance(callback, TrialCallback):
                raise TypeError(f"a trial callback must be a TrialCallback, got {type(callback).__name__}")
        self.callbacks = tuple(callbacks)

    def on_trial_start(self, env, config: TrialConfig) -> None:
        for callback in self.callbacks:
            callback.on_trial_start(env, config)

    def on_step_start(self, step: int) -> None:
        for callback in self.callbacks:
            callback.on_step_start(step)

    def on_phase_start(self, name: str) -> None:
        for callback in self.callbacks:
            callback.on_phase_start(name)

    def on_phase_end(self, name: str) -> None:
        for callback in reversed(self.callbacks):
            callback.on_phase_end(name)

    def on_step_end(self, step: int) -> None:
        for callback in reversed(self.callbacks):
            callback.on_step_end(step)

    def on_trial_end(self, log: Mapping[str, np.ndarray]) -> None:
        for callback in self.callbacks:
            callback.on_trial_end(log)
