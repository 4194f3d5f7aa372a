"""The typed schema of an experiment config (``configs/experiment.yaml``): every key a run takes, its type and its
default, in one place.

Stored in Hydra's ConfigStore as ``schema/experiment`` (with ``schema/task`` and ``schema/filter/<name>``) by
:func:`store_schemas`, which dom's SearchPathPlugin runs before every composition; ``experiment.yaml`` names it
first in its defaults list and holds only the groups it chooses and Hydra's settings. At composition a wrong type
(``trials=many``, ``calibration.samples=1.5``) or an unknown key (``+nope=1``, ``task.nope=1``,
``filter.weight=0.5`` with ``filter=kalman``) is refused naming the key, the value and the type. At the door
(:func:`~dom_experiments.loop.runner.check_settings`) the ranges (a seed >= 0, a duration > 0) and the keys Hydra
lets through (an append, ``+nope=1``: :func:`~dom_experiments.config.plugin_schema.refuse_unknown_keys`).

The plugin groups ``perception`` and ``controller`` are typed by their own schemas
(:mod:`dom_experiments.config.plugin_schema`); ``filter`` by :data:`FILTER_SCHEMAS`.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field
from typing import Any, Optional

from dom_experiments.config.plugin_schema import SCHEMA_GROUP
from dom_experiments.loop.filters.config import FILTERS, OPTIONS, FilterConfig


@dataclass
class TaskSchema:
    """A ``configs/task`` option.

    Attributes:
        name: the option's name (run directories and tables use it).
        env_id: the registered gymnasium id (``DOM-SlitOpen-v1``).
        env_kwargs: keyword arguments of ``gym.make`` (the task's options: ``SpongeTaskOptions``, checked at the
            door by the task class).
        duration_s: the task's longest trial, s.
        ppc_bounds: the paper's Table I column for this task (``task_a``), or bounds per axis.
    """

    name: str = "???"
    env_id: str = "???"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    duration_s: float = "???"  # type: ignore[assignment]  (Hydra's mandatory value)
    ppc_bounds: Any = "???"


@dataclass
class CalibrationSchema:
    """Random motions near the start, for controllers that need a Jacobian (and for ``filter=kalman``).

    Attributes:
        samples: motions (the paper: 100).
        hold_steps: control periods each random velocity is held: longer motions rise above keypoint jitter.
    """

    samples: int = 100
    hold_steps: int = 1


@dataclass
class ExperimentSchema:
    """``configs/experiment.yaml``: one option of each group, run over seeded trials.

    Attributes:
        task, perception, controller, filter: the groups (``configs/<group>/``); perception and controller are
            typed by their plugins' schemas, filter by :data:`FILTER_SCHEMAS`.
        preset: the preset this experiment is (``configs/experiment/<name>.yaml`` sets it): its label.
        seed: trial ``i`` uses ``seed + i``.
        trials: how many trials.
        duration_s: longest trial, s (the task's).
        hold_s: a trial ends once the task has succeeded, with the error settled, this long, s.
        calibration: :class:`CalibrationSchema`.
        cloud_sampling: network inputs of a camera cloud: None = as the perception checkpoint was trained (its
            input contract), else ``farthest_point`` (the paper's) or ``fixed_pixels`` (the points of fixed pixel
            rankings: smooth along a motion). A run records what it read.
        cloud_resamples: learned keypoints averaged over this many inputs of each camera cloud; None = the
            checkpoint's, else 1.
        target_resamples: the same for each stage's target cloud (read once: its noise would be a fixed bias).
        force_task_mismatch: run a perception checkpoint trained on another task's data anyway.
        force_contract: run cloud settings that contradict the perception checkpoint's input contract anyway.
        stage_switch: a stage ends on the perceived feature error (``perceived``, the paper's protocol) or on the
            ground truth (``ground_truth``).
        jacobian_every: control steps between scorings of the controller's Jacobian estimate against the FEM's exact
            one (:mod:`dom_experiments.loop.jacobian_score`; 0: never).
        resume: a run directory to resume: finished trials are kept, the others run.
        threads: torch CPU threads of ``tools/run.py``: with more, any other job on the machine stalls the loop
            (``tools/bench_loop.py``).
        real: None for the task's sim env; the real env's options (``env=real``: two UR3s and a RealSense, or
            their dry run), checked at the door by :meth:`dom_tasks.real.options.RealEnvOptions.from_mapping`.
    """

    task: TaskSchema = field(default_factory=TaskSchema)
    perception: Any = "???"
    controller: Any = "???"
    filter: Any = "???"
    preset: Optional[str] = None  # noqa: UP045  (OmegaConf reads typing.Optional)
    seed: int = 0
    trials: int = 5
    duration_s: float = "${task.duration_s}"  # type: ignore[assignment]  (an interpolation)
    hold_s: float = 2.0
    calibration: CalibrationSchema = field(default_factory=CalibrationSchema)
    cloud_sampling: Optional[str] = None  # noqa: UP045
    cloud_resamples: Optional[int] = None  # noqa: UP045
    target_resamples: int = 16
    force_task_mismatch: bool = False
    force_contract: bool = False
    stage_switch: str = "perceived"
    jacobian_every: int = 10
    resume: Optional[str] = None  # noqa: UP045
    threads: int = 1
    real: Optional[Any] = None  # noqa: UP045


def _filter_schema(name: str) -> type:
    """The schema of filter option ``name``: ``name`` and the keys :data:`OPTIONS` gives it, typed and defaulting
    as :class:`FilterConfig` declares them."""
    declared = {f.name: f for f in dataclasses.fields(FilterConfig)}
    types = typing.get_type_hints(FilterConfig)
    fields = [("name", str, field(default=name))]
    fields += [(key, types[key], field(default=declared[key].default)) for key in OPTIONS[name]]
    return dataclasses.make_dataclass(f"{name.capitalize()}FilterSchema", fields)


FILTER_SCHEMAS = {name: _filter_schema(name) for name in FILTERS}
"""Filter option -> its schema (``schema/filter/<name>``)."""


def store_schemas() -> None:
    """Store ``schema/experiment``, ``schema/task`` and ``schema/filter/<name>`` in Hydra's ConfigStore."""
    from hydra.core.config_store import ConfigStore

    store = ConfigStore.instance()
    store.store(group=SCHEMA_GROUP, name="experiment", node=ExperimentSchema, provider="dom")
    store.store(group=SCHEMA_GROUP, name="task", node=TaskSchema, provider="dom")
    for name, schema in FILTER_SCHEMAS.items():
        store.store(group=f"{SCHEMA_GROUP}/filter", name=name, node=schema, provider="dom")
